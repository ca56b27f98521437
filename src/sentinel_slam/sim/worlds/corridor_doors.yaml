# The corridor of corridor_long.yaml whose second half (x >= 15 m) has a doorway every 3 m on
# each side (staggered by 1.5 m): 0.9 m wide, the closed door set 0.25 m back in its frame, so
# every doorway shows two jamb faces across the corridor's axis. Jambs within a few metres
# constrain the pose along the corridor: driving from the plain half into the doored half, the
# localizability flag clears once doorways come into range. Units: metres, seconds.
name: corridor_doors
description: "30 m x 2 m corridor, plain first half, a doorway every 3 m on each side after"
materials: default
duration_s: 52.0
start_stamp_s: 1700000000.0

walls:
  - {name: left_0, from: [0.0000, 1.0000], to: [15.0000, 1.0000], height: 2.5, material: painted_wall}
  - {name: left_jamb0a, from: [15.0000, 1.0000], to: [15.0000, 1.2500], height: 2.5, material: painted_wall}
  - {name: left_door0, from: [15.0000, 1.2500], to: [15.9000, 1.2500], height: 2.5, material: painted_wall}
  - {name: left_jamb0b, from: [15.9000, 1.2500], to: [15.9000, 1.0000], height: 2.5, material: painted_wall}
  - {name: left_1, from: [15.9000, 1.0000], to: [18.0000, 1.0000], height: 2.5, material: painted_wall}
  - {name: left_jamb1a, from: [18.0000, 1.0000], to: [18.0000, 1.2500], height: 2.5, material: painted_wall}
  - {name: left_door1, from: [18.0000, 1.2500], to: [18.9000, 1.2500], height: 2.5, material: painted_wall}
  - {name: left_jamb1b, from: [18.9000, 1.2500], to: [18.9000, 1.0000], height: 2.5, material: painted_wall}
  - {name: left_2, from: [18.9000, 1.0000], to: [21.0000, 1.0000], height: 2.5, material: painted_wall}
  - {name: left_jamb2a, from: [21.0000, 1.0000], to: [21.0000, 1.2500], height: 2.5, material: painted_wall}
  - {name: left_door2, from: [21.0000, 1.2500], to: [21.9000, 1.2500], height: 2.5, material: painted_wall}
  - {name: left_jamb2b, from: [21.9000, 1.2500], to: [21.9000, 1.0000], height: 2.5, material: painted_wall}
  - {name: left_3, from: [21.9000, 1.0000], to: [24.0000, 1.0000], height: 2.5, material: painted_wall}
  - {name: left_jamb3a, from: [24.0000, 1.0000], to: [24.0000, 1.2500], height: 2.5, material: painted_wall}
  - {name: left_door3, from: [24.0000, 1.2500], to: [24.9000, 1.2500], height: 2.5, material: painted_wall}
  - {name: left_jamb3b, from: [24.9000, 1.2500], to: [24.9000, 1.0000], height: 2.5, material: painted_wall}
  - {name: left_4, from: [24.9000, 1.0000], to: [27.0000, 1.0000], height: 2.5, material: painted_wall}
  - {name: left_jamb4a, from: [27.0000, 1.0000], to: [27.0000, 1.2500], height: 2.5, material: painted_wall}
  - {name: left_door4, from: [27.0000, 1.2500], to: [27.9000, 1.2500], height: 2.5, material: painted_wall}
  - {name: left_jamb4b, from: [27.9000, 1.2500], to: [27.9000, 1.0000], height: 2.5, material: painted_wall}
  - {name: left_5, from: [27.9000, 1.0000], to: [30.0000, 1.0000], height: 2.5, material: painted_wall}
  - {name: right_0, from: [0.0000, -1.0000], to: [16.5000, -1.0000], height: 2.5, material: painted_wall}
  - {name: right_jamb0a, from: [16.5000, -1.0000], to: [16.5000, -1.2500], height: 2.5, material: painted_wall}
  - {name: right_door0, from: [16.5000, -1.2500], to: [17.4000, -1.2500], height: 2.5, material: painted_wall}
  - {name: right_jamb0b, from: [17.4000, -1.2500], to: [17.4000, -1.0000], height: 2.5, material: painted_wall}
  - {name: right_1, from: [17.4000, -1.0000], to: [19.5000, -1.0000], height: 2.5, material: painted_wall}
  - {name: right_jamb1a, from: [19.5000, -1.0000], to: [19.5000, -1.2500], height: 2.5, material: painted_wall}
  - {name: right_door1, from: [19.5000, -1.2500], to: [20.4000, -1.2500], height: 2.5, material: painted_wall}
  - {name: right_jamb1b, from: [20.4000, -1.2500], to: [20.4000, -1.0000], height: 2.5, material: painted_wall}
  - {name: right_2, from: [20.4000, -1.0000], to: [22.5000, -1.0000], height: 2.5, material: painted_wall}
  - {name: right_jamb2a, from: [22.5000, -1.0000], to: [22.5000, -1.2500], height: 2.5, material: painted_wall}
  - {name: right_door2, from: [22.5000, -1.2500], to: [23.4000, -1.2500], height: 2.5, material: painted_wall}
  - {name: right_jamb2b, from: [23.4000, -1.2500], to: [23.4000, -1.0000], height: 2.5, material: painted_wall}
  - {name: right_3, from: [23.4000, -1.0000], to: [25.5000, -1.0000], height: 2.5, material: painted_wall}
  - {name: right_jamb3a, from: [25.5000, -1.0000], to: [25.5000, -1.2500], height: 2.5, material: painted_wall}
  - {name: right_door3, from: [25.5000, -1.2500], to: [26.4000, -1.2500], height: 2.5, material: painted_wall}
  - {name: right_jamb3b, from: [26.4000, -1.2500], to: [26.4000, -1.0000], height: 2.5, material: painted_wall}
  - {name: right_4, from: [26.4000, -1.0000], to: [28.5000, -1.0000], height: 2.5, material: painted_wall}
  - {name: right_jamb4a, from: [28.5000, -1.0000], to: [28.5000, -1.2500], height: 2.5, material: painted_wall}
  - {name: right_door4, from: [28.5000, -1.2500], to: [29.4000, -1.2500], height: 2.5, material: painted_wall}
  - {name: right_jamb4b, from: [29.4000, -1.2500], to: [29.4000, -1.0000], height: 2.5, material: painted_wall}
  - {name: right_5, from: [29.4000, -1.0000], to: [30.0000, -1.0000], height: 2.5, material: painted_wall}

conditions:
  plain: {description: "painted walls and doors"}
default_condition: plain
tiles: []

path:
  # Along the corridor's centre line, 24 m at 0.5 m/s, ending 3 m before each open end.
  waypoints: [[3.0, 0.0], [27.0, 0.0]]
  speed_mps: 0.5
  start_yaw_deg: 0.0
  variability: {start_sigma_m: 0.03, start_yaw_sigma_deg: 3.0, lateral_sigma_m: 0.03, clearance_m: 0.3}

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
