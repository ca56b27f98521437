# A long straight corridor for localizability: 30 m x 2 m, painted walls, nothing else. Both ends
# open onto the rest of the building farther than the LiDAR's 12 m reaches (beams along the axis
# return nothing), so a scan fixes the pose across the corridor and in heading but not along it:
# the case scan matchers drift in. Frame `map`, x along the corridor. Units: metres, seconds.
name: corridor_long
description: "30 m x 2 m featureless corridor, ends out of range: degenerate along its axis"
materials: default
duration_s: 52.0
start_stamp_s: 1700000000.0

walls:
  - {name: left, from: [0.0000, 1.0000], to: [30.0000, 1.0000], height: 2.5, material: painted_wall}
  - {name: right, from: [30.0000, -1.0000], to: [0.0000, -1.0000], height: 2.5, material: painted_wall}

conditions:
  plain: {description: "painted walls"}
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
