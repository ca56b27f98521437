# A round room for localizability: radius 3 m, painted wall (120 flat 16 cm panels, 1 mm off a
# true circle, below the LiDAR's noise). Every heading sees the same room, so a scan fixes the
# position but not the heading. The robot drives a 2 m square around the centre. Units: metres.
name: round_room
description: "round room, radius 3 m: degenerate in heading"
materials: default
duration_s: 40.0
start_stamp_s: 1700000000.0

walls:
  - {name: w000, from: [3.0000, 0.0000], to: [2.9959, 0.1570], height: 2.5, material: painted_wall}
  - {name: w001, from: [2.9959, 0.1570], to: [2.9836, 0.3136], height: 2.5, material: painted_wall}
  - {name: w002, from: [2.9836, 0.3136], to: [2.9631, 0.4693], height: 2.5, material: painted_wall}
  - {name: w003, from: [2.9631, 0.4693], to: [2.9344, 0.6237], height: 2.5, material: painted_wall}
  - {name: w004, from: [2.9344, 0.6237], to: [2.8978, 0.7765], height: 2.5, material: painted_wall}
  - {name: w005, from: [2.8978, 0.7765], to: [2.8532, 0.9271], height: 2.5, material: painted_wall}
  - {name: w006, from: [2.8532, 0.9271], to: [2.8007, 1.0751], height: 2.5, material: painted_wall}
  - {name: w007, from: [2.8007, 1.0751], to: [2.7406, 1.2202], height: 2.5, material: painted_wall}
  - {name: w008, from: [2.7406, 1.2202], to: [2.6730, 1.3620], height: 2.5, material: painted_wall}
  - {name: w009, from: [2.6730, 1.3620], to: [2.5981, 1.5000], height: 2.5, material: painted_wall}
  - {name: w010, from: [2.5981, 1.5000], to: [2.5160, 1.6339], height: 2.5, material: painted_wall}
  - {name: w011, from: [2.5160, 1.6339], to: [2.4271, 1.7634], height: 2.5, material: painted_wall}
  - {name: w012, from: [2.4271, 1.7634], to: [2.3314, 1.8880], height: 2.5, material: painted_wall}
  - {name: w013, from: [2.3314, 1.8880], to: [2.2294, 2.0074], height: 2.5, material: painted_wall}
  - {name: w014, from: [2.2294, 2.0074], to: [2.1213, 2.1213], height: 2.5, material: painted_wall}
  - {name: w015, from: [2.1213, 2.1213], to: [2.0074, 2.2294], height: 2.5, material: painted_wall}
  - {name: w016, from: [2.0074, 2.2294], to: [1.8880, 2.3314], height: 2.5, material: painted_wall}
  - {name: w017, from: [1.8880, 2.3314], to: [1.7634, 2.4271], height: 2.5, material: painted_wall}
  - {name: w018, from: [1.7634, 2.4271], to: [1.6339, 2.5160], height: 2.5, material: painted_wall}
  - {name: w019, from: [1.6339, 2.5160], to: [1.5000, 2.5981], height: 2.5, material: painted_wall}
  - {name: w020, from: [1.5000, 2.5981], to: [1.3620, 2.6730], height: 2.5, material: painted_wall}
  - {name: w021, from: [1.3620, 2.6730], to: [1.2202, 2.7406], height: 2.5, material: painted_wall}
  - {name: w022, from: [1.2202, 2.7406], to: [1.0751, 2.8007], height: 2.5, material: painted_wall}
  - {name: w023, from: [1.0751, 2.8007], to: [0.9271, 2.8532], height: 2.5, material: painted_wall}
  - {name: w024, from: [0.9271, 2.8532], to: [0.7765, 2.8978], height: 2.5, material: painted_wall}
  - {name: w025, from: [0.7765, 2.8978], to: [0.6237, 2.9344], height: 2.5, material: painted_wall}
  - {name: w026, from: [0.6237, 2.9344], to: [0.4693, 2.9631], height: 2.5, material: painted_wall}
  - {name: w027, from: [0.4693, 2.9631], to: [0.3136, 2.9836], height: 2.5, material: painted_wall}
  - {name: w028, from: [0.3136, 2.9836], to: [0.1570, 2.9959], height: 2.5, material: painted_wall}
  - {name: w029, from: [0.1570, 2.9959], to: [0.0000, 3.0000], height: 2.5, material: painted_wall}
  - {name: w030, from: [0.0000, 3.0000], to: [-0.1570, 2.9959], height: 2.5, material: painted_wall}
  - {name: w031, from: [-0.1570, 2.9959], to: [-0.3136, 2.9836], height: 2.5, material: painted_wall}
  - {name: w032, from: [-0.3136, 2.9836], to: [-0.4693, 2.9631], height: 2.5, material: painted_wall}
  - {name: w033, from: [-0.4693, 2.9631], to: [-0.6237, 2.9344], height: 2.5, material: painted_wall}
  - {name: w034, from: [-0.6237, 2.9344], to: [-0.7765, 2.8978], height: 2.5, material: painted_wall}
  - {name: w035, from: [-0.7765, 2.8978], to: [-0.9271, 2.8532], height: 2.5, material: painted_wall}
  - {name: w036, from: [-0.9271, 2.8532], to: [-1.0751, 2.8007], height: 2.5, material: painted_wall}
  - {name: w037, from: [-1.0751, 2.8007], to: [-1.2202, 2.7406], height: 2.5, material: painted_wall}
  - {name: w038, from: [-1.2202, 2.7406], to: [-1.3620, 2.6730], height: 2.5, material: painted_wall}
  - {name: w039, from: [-1.3620, 2.6730], to: [-1.5000, 2.5981], height: 2.5, material: painted_wall}
  - {name: w040, from: [-1.5000, 2.5981], to: [-1.6339, 2.5160], height: 2.5, material: painted_wall}
  - {name: w041, from: [-1.6339, 2.5160], to: [-1.7634, 2.4271], height: 2.5, material: painted_wall}
  - {name: w042, from: [-1.7634, 2.4271], to: [-1.8880, 2.3314], height: 2.5, material: painted_wall}
  - {name: w043, from: [-1.8880, 2.3314], to: [-2.0074, 2.2294], height: 2.5, material: painted_wall}
  - {name: w044, from: [-2.0074, 2.2294], to: [-2.1213, 2.1213], height: 2.5, material: painted_wall}
  - {name: w045, from: [-2.1213, 2.1213], to: [-2.2294, 2.0074], height: 2.5, material: painted_wall}
  - {name: w046, from: [-2.2294, 2.0074], to: [-2.3314, 1.8880], height: 2.5, material: painted_wall}
  - {name: w047, from: [-2.3314, 1.8880], to: [-2.4271, 1.7634], height: 2.5, material: painted_wall}
  - {name: w048, from: [-2.4271, 1.7634], to: [-2.5160, 1.6339], height: 2.5, material: painted_wall}
  - {name: w049, from: [-2.5160, 1.6339], to: [-2.5981, 1.5000], height: 2.5, material: painted_wall}
  - {name: w050, from: [-2.5981, 1.5000], to: [-2.6730, 1.3620], height: 2.5, material: painted_wall}
  - {name: w051, from: [-2.6730, 1.3620], to: [-2.7406, 1.2202], height: 2.5, material: painted_wall}
  - {name: w052, from: [-2.7406, 1.2202], to: [-2.8007, 1.0751], height: 2.5, material: painted_wall}
  - {name: w053, from: [-2.8007, 1.0751], to: [-2.8532, 0.9271], height: 2.5, material: painted_wall}
  - {name: w054, from: [-2.8532, 0.9271], to: [-2.8978, 0.7765], height: 2.5, material: painted_wall}
  - {name: w055, from: [-2.8978, 0.7765], to: [-2.9344, 0.6237], height: 2.5, material: painted_wall}
  - {name: w056, from: [-2.9344, 0.6237], to: [-2.9631, 0.4693], height: 2.5, material: painted_wall}
  - {name: w057, from: [-2.9631, 0.4693], to: [-2.9836, 0.3136], height: 2.5, material: painted_wall}
  - {name: w058, from: [-2.9836, 0.3136], to: [-2.9959, 0.1570], height: 2.5, material: painted_wall}
  - {name: w059, from: [-2.9959, 0.1570], to: [-3.0000, 0.0000], height: 2.5, material: painted_wall}
  - {name: w060, from: [-3.0000, 0.0000], to: [-2.9959, -0.1570], height: 2.5, material: painted_wall}
  - {name: w061, from: [-2.9959, -0.1570], to: [-2.9836, -0.3136], height: 2.5, material: painted_wall}
  - {name: w062, from: [-2.9836, -0.3136], to: [-2.9631, -0.4693], height: 2.5, material: painted_wall}
  - {name: w063, from: [-2.9631, -0.4693], to: [-2.9344, -0.6237], height: 2.5, material: painted_wall}
  - {name: w064, from: [-2.9344, -0.6237], to: [-2.8978, -0.7765], height: 2.5, material: painted_wall}
  - {name: w065, from: [-2.8978, -0.7765], to: [-2.8532, -0.9271], height: 2.5, material: painted_wall}
  - {name: w066, from: [-2.8532, -0.9271], to: [-2.8007, -1.0751], height: 2.5, material: painted_wall}
  - {name: w067, from: [-2.8007, -1.0751], to: [-2.7406, -1.2202], height: 2.5, material: painted_wall}
  - {name: w068, from: [-2.7406, -1.2202], to: [-2.6730, -1.3620], height: 2.5, material: painted_wall}
  - {name: w069, from: [-2.6730, -1.3620], to: [-2.5981, -1.5000], height: 2.5, material: painted_wall}
  - {name: w070, from: [-2.5981, -1.5000], to: [-2.5160, -1.6339], height: 2.5, material: painted_wall}
  - {name: w071, from: [-2.5160, -1.6339], to: [-2.4271, -1.7634], height: 2.5, material: painted_wall}
  - {name: w072, from: [-2.4271, -1.7634], to: [-2.3314, -1.8880], height: 2.5, material: painted_wall}
  - {name: w073, from: [-2.3314, -1.8880], to: [-2.2294, -2.0074], height: 2.5, material: painted_wall}
  - {name: w074, from: [-2.2294, -2.0074], to: [-2.1213, -2.1213], height: 2.5, material: painted_wall}
  - {name: w075, from: [-2.1213, -2.1213], to: [-2.0074, -2.2294], height: 2.5, material: painted_wall}
  - {name: w076, from: [-2.0074, -2.2294], to: [-1.8880, -2.3314], height: 2.5, material: painted_wall}
  - {name: w077, from: [-1.8880, -2.3314], to: [-1.7634, -2.4271], height: 2.5, material: painted_wall}
  - {name: w078, from: [-1.7634, -2.4271], to: [-1.6339, -2.5160], height: 2.5, material: painted_wall}
  - {name: w079, from: [-1.6339, -2.5160], to: [-1.5000, -2.5981], height: 2.5, material: painted_wall}
  - {name: w080, from: [-1.5000, -2.5981], to: [-1.3620, -2.6730], height: 2.5, material: painted_wall}
  - {name: w081, from: [-1.3620, -2.6730], to: [-1.2202, -2.7406], height: 2.5, material: painted_wall}
  - {name: w082, from: [-1.2202, -2.7406], to: [-1.0751, -2.8007], height: 2.5, material: painted_wall}
  - {name: w083, from: [-1.0751, -2.8007], to: [-0.9271, -2.8532], height: 2.5, material: painted_wall}
  - {name: w084, from: [-0.9271, -2.8532], to: [-0.7765, -2.8978], height: 2.5, material: painted_wall}
  - {name: w085, from: [-0.7765, -2.8978], to: [-0.6237, -2.9344], height: 2.5, material: painted_wall}
  - {name: w086, from: [-0.6237, -2.9344], to: [-0.4693, -2.9631], height: 2.5, material: painted_wall}
  - {name: w087, from: [-0.4693, -2.9631], to: [-0.3136, -2.9836], height: 2.5, material: painted_wall}
  - {name: w088, from: [-0.3136, -2.9836], to: [-0.1570, -2.9959], height: 2.5, material: painted_wall}
  - {name: w089, from: [-0.1570, -2.9959], to: [-0.0000, -3.0000], height: 2.5, material: painted_wall}
  - {name: w090, from: [-0.0000, -3.0000], to: [0.1570, -2.9959], height: 2.5, material: painted_wall}
  - {name: w091, from: [0.1570, -2.9959], to: [0.3136, -2.9836], height: 2.5, material: painted_wall}
  - {name: w092, from: [0.3136, -2.9836], to: [0.4693, -2.9631], height: 2.5, material: painted_wall}
  - {name: w093, from: [0.4693, -2.9631], to: [0.6237, -2.9344], height: 2.5, material: painted_wall}
  - {name: w094, from: [0.6237, -2.9344], to: [0.7765, -2.8978], height: 2.5, material: painted_wall}
  - {name: w095, from: [0.7765, -2.8978], to: [0.9271, -2.8532], height: 2.5, material: painted_wall}
  - {name: w096, from: [0.9271, -2.8532], to: [1.0751, -2.8007], height: 2.5, material: painted_wall}
  - {name: w097, from: [1.0751, -2.8007], to: [1.2202, -2.7406], height: 2.5, material: painted_wall}
  - {name: w098, from: [1.2202, -2.7406], to: [1.3620, -2.6730], height: 2.5, material: painted_wall}
  - {name: w099, from: [1.3620, -2.6730], to: [1.5000, -2.5981], height: 2.5, material: painted_wall}
  - {name: w100, from: [1.5000, -2.5981], to: [1.6339, -2.5160], height: 2.5, material: painted_wall}
  - {name: w101, from: [1.6339, -2.5160], to: [1.7634, -2.4271], height: 2.5, material: painted_wall}
  - {name: w102, from: [1.7634, -2.4271], to: [1.8880, -2.3314], height: 2.5, material: painted_wall}
  - {name: w103, from: [1.8880, -2.3314], to: [2.0074, -2.2294], height: 2.5, material: painted_wall}
  - {name: w104, from: [2.0074, -2.2294], to: [2.1213, -2.1213], height: 2.5, material: painted_wall}
  - {name: w105, from: [2.1213, -2.1213], to: [2.2294, -2.0074], height: 2.5, material: painted_wall}
  - {name: w106, from: [2.2294, -2.0074], to: [2.3314, -1.8880], height: 2.5, material: painted_wall}
  - {name: w107, from: [2.3314, -1.8880], to: [2.4271, -1.7634], height: 2.5, material: painted_wall}
  - {name: w108, from: [2.4271, -1.7634], to: [2.5160, -1.6339], height: 2.5, material: painted_wall}
  - {name: w109, from: [2.5160, -1.6339], to: [2.5981, -1.5000], height: 2.5, material: painted_wall}
  - {name: w110, from: [2.5981, -1.5000], to: [2.6730, -1.3620], height: 2.5, material: painted_wall}
  - {name: w111, from: [2.6730, -1.3620], to: [2.7406, -1.2202], height: 2.5, material: painted_wall}
  - {name: w112, from: [2.7406, -1.2202], to: [2.8007, -1.0751], height: 2.5, material: painted_wall}
  - {name: w113, from: [2.8007, -1.0751], to: [2.8532, -0.9271], height: 2.5, material: painted_wall}
  - {name: w114, from: [2.8532, -0.9271], to: [2.8978, -0.7765], height: 2.5, material: painted_wall}
  - {name: w115, from: [2.8978, -0.7765], to: [2.9344, -0.6237], height: 2.5, material: painted_wall}
  - {name: w116, from: [2.9344, -0.6237], to: [2.9631, -0.4693], height: 2.5, material: painted_wall}
  - {name: w117, from: [2.9631, -0.4693], to: [2.9836, -0.3136], height: 2.5, material: painted_wall}
  - {name: w118, from: [2.9836, -0.3136], to: [2.9959, -0.1570], height: 2.5, material: painted_wall}
  - {name: w119, from: [2.9959, -0.1570], to: [3.0000, -0.0000], height: 2.5, material: painted_wall}

conditions:
  plain: {description: "painted wall"}
default_condition: plain
tiles: []

path:
  waypoints: [[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0]]
  speed_mps: 0.3
  start_yaw_deg: 0.0
  variability: {start_sigma_m: 0.03, start_yaw_sigma_deg: 3.0, clearance_m: 0.3}

sensors:
  lidar:
    preset: rplidar_a2m12
    mount: {xyz: [0.0, 0.0, 0.18], rpy_deg: [0, 0, 0]}
    qos: best_effort
  depth:
    preset: d435i_424x240
    mount: {xyz: [0.09, 0.0, 0.14], rpy_deg: [0, 0, 0]}
    rate_hz: 5.0
    model: paper
    enabled: false    # geometry only: the localizability worlds need no camera
