# The corridor of corridor_long.yaml with doorways every 3 m on each side (staggered by 1.5 m):
# 0.9 m wide, the closed door set 0.25 m back in its frame, so every doorway shows two jamb faces
# across the corridor's axis. Jambs within a few metres constrain the pose along the corridor; the
# localizability flag clears where they are in range. Units: metres, seconds.
name: corridor_doors
description: "30 m x 2 m corridor, a doorway every 3 m on each side"
materials: default
duration_s: 52.0
start_stamp_s: 1700000000.0

walls:
  - {name: left_0, from: [0.0000, 1.0000], to: [1.5000, 1.0000], height: 2.5, material: painted_wall}
  - {name: left_jamb0a, from: [1.5000, 1.0000], to: [1.5000, 1.2500], height: 2.5, material: painted_wall}
  - {name: left_door0, from: [1.5000, 1.2500], to: [2.4000, 1.2500], height: 2.5, material: painted_wall}
  - {name: left_jamb0b, from: [2.4000, 1.2500], to: [2.4000, 1.0000], height: 2.5, material: painted_wall}
  - {name: left_1, from: [2.4000, 1.0000], to: [4.5000, 1.0000], height: 2.5, material: painted_wall}
  - {name: left_jamb1a, from: [4.5000, 1.0000], to: [4.5000, 1.2500], height: 2.5, material: painted_wall}
  - {name: left_door1, from: [4.5000, 1.2500], to: [5.4000, 1.2500], height: 2.5, material: painted_wall}
  - {name: left_jamb1b, from: [5.4000, 1.2500], to: [5.4000, 1.0000], height: 2.5, material: painted_wall}
  - {name: left_2, from: [5.4000, 1.0000], to: [7.5000, 1.0000], height: 2.5, material: painted_wall}
  - {name: left_jamb2a, from: [7.5000, 1.0000], to: [7.5000, 1.2500], height: 2.5, material: painted_wall}
  - {name: left_door2, from: [7.5000, 1.2500], to: [8.4000, 1.2500], height: 2.5, material: painted_wall}
  - {name: left_jamb2b, from: [8.4000, 1.2500], to: [8.4000, 1.0000], height: 2.5, material: painted_wall}
  - {name: left_3, from: [8.4000, 1.0000], to: [10.5000, 1.0000], height: 2.5, material: painted_wall}
  - {name: left_jamb3a, from: [10.5000, 1.0000], to: [10.5000, 1.2500], height: 2.5, material: painted_wall}
  - {name: left_door3, from: [10.5000, 1.2500], to: [11.4000, 1.2500], height: 2.5, material: painted_wall}
  - {name: left_jamb3b, from: [11.4000, 1.2500], to: [11.4000, 1.0000], height: 2.5, material: painted_wall}
  - {name: left_4, from: [11.4000, 1.0000], to: [13.5000, 1.0000], height: 2.5, material: painted_wall}
  - {name: left_jamb4a, from: [13.5000, 1.0000], to: [13.5000, 1.2500], height: 2.5, material: painted_wall}
  - {name: left_door4, from: [13.5000, 1.2500], to: [14.4000, 1.2500], height: 2.5, material: painted_wall}
  - {name: left_jamb4b, from: [14.4000, 1.2500], to: [14.4000, 1.0000], height: 2.5, material: painted_wall}
  - {name: left_5, from: [14.4000, 1.0000], to: [16.5000, 1.0000], height: 2.5, material: painted_wall}
  - {name: left_jamb5a, from: [16.5000, 1.0000], to: [16.5000, 1.2500], height: 2.5, material: painted_wall}
  - {name: left_door5, from: [16.5000, 1.2500], to: [17.4000, 1.2500], height: 2.5, material: painted_wall}
  - {name: left_jamb5b, from: [17.4000, 1.2500], to: [17.4000, 1.0000], height: 2.5, material: painted_wall}
  - {name: left_6, from: [17.4000, 1.0000], to: [19.5000, 1.0000], height: 2.5, material: painted_wall}
  - {name: left_jamb6a, from: [19.5000, 1.0000], to: [19.5000, 1.2500], height: 2.5, material: painted_wall}
  - {name: left_door6, from: [19.5000, 1.2500], to: [20.4000, 1.2500], height: 2.5, material: painted_wall}
  - {name: left_jamb6b, from: [20.4000, 1.2500], to: [20.4000, 1.0000], height: 2.5, material: painted_wall}
  - {name: left_7, from: [20.4000, 1.0000], to: [22.5000, 1.0000], height: 2.5, material: painted_wall}
  - {name: left_jamb7a, from: [22.5000, 1.0000], to: [22.5000, 1.2500], height: 2.5, material: painted_wall}
  - {name: left_door7, from: [22.5000, 1.2500], to: [23.4000, 1.2500], height: 2.5, material: painted_wall}
  - {name: left_jamb7b, from: [23.4000, 1.2500], to: [23.4000, 1.0000], height: 2.5, material: painted_wall}
  - {name: left_8, from: [23.4000, 1.0000], to: [25.5000, 1.0000], height: 2.5, material: painted_wall}
  - {name: left_jamb8a, from: [25.5000, 1.0000], to: [25.5000, 1.2500], height: 2.5, material: painted_wall}
  - {name: left_door8, from: [25.5000, 1.2500], to: [26.4000, 1.2500], height: 2.5, material: painted_wall}
  - {name: left_jamb8b, from: [26.4000, 1.2500], to: [26.4000, 1.0000], height: 2.5, material: painted_wall}
  - {name: left_9, from: [26.4000, 1.0000], to: [28.5000, 1.0000], height: 2.5, material: painted_wall}
  - {name: left_jamb9a, from: [28.5000, 1.0000], to: [28.5000, 1.2500], height: 2.5, material: painted_wall}
  - {name: left_door9, from: [28.5000, 1.2500], to: [29.4000, 1.2500], height: 2.5, material: painted_wall}
  - {name: left_jamb9b, from: [29.4000, 1.2500], to: [29.4000, 1.0000], height: 2.5, material: painted_wall}
  - {name: left_10, from: [29.4000, 1.0000], to: [30.0000, 1.0000], height: 2.5, material: painted_wall}
  - {name: right_0, from: [0.0000, -1.0000], to: [3.0000, -1.0000], height: 2.5, material: painted_wall}
  - {name: right_jamb0a, from: [3.0000, -1.0000], to: [3.0000, -1.2500], height: 2.5, material: painted_wall}
  - {name: right_door0, from: [3.0000, -1.2500], to: [3.9000, -1.2500], height: 2.5, material: painted_wall}
  - {name: right_jamb0b, from: [3.9000, -1.2500], to: [3.9000, -1.0000], height: 2.5, material: painted_wall}
  - {name: right_1, from: [3.9000, -1.0000], to: [6.0000, -1.0000], height: 2.5, material: painted_wall}
  - {name: right_jamb1a, from: [6.0000, -1.0000], to: [6.0000, -1.2500], height: 2.5, material: painted_wall}
  - {name: right_door1, from: [6.0000, -1.2500], to: [6.9000, -1.2500], height: 2.5, material: painted_wall}
  - {name: right_jamb1b, from: [6.9000, -1.2500], to: [6.9000, -1.0000], height: 2.5, material: painted_wall}
  - {name: right_2, from: [6.9000, -1.0000], to: [9.0000, -1.0000], height: 2.5, material: painted_wall}
  - {name: right_jamb2a, from: [9.0000, -1.0000], to: [9.0000, -1.2500], height: 2.5, material: painted_wall}
  - {name: right_door2, from: [9.0000, -1.2500], to: [9.9000, -1.2500], height: 2.5, material: painted_wall}
  - {name: right_jamb2b, from: [9.9000, -1.2500], to: [9.9000, -1.0000], height: 2.5, material: painted_wall}
  - {name: right_3, from: [9.9000, -1.0000], to: [12.0000, -1.0000], height: 2.5, material: painted_wall}
  - {name: right_jamb3a, from: [12.0000, -1.0000], to: [12.0000, -1.2500], height: 2.5, material: painted_wall}
  - {name: right_door3, from: [12.0000, -1.2500], to: [12.9000, -1.2500], height: 2.5, material: painted_wall}
  - {name: right_jamb3b, from: [12.9000, -1.2500], to: [12.9000, -1.0000], height: 2.5, material: painted_wall}
  - {name: right_4, from: [12.9000, -1.0000], to: [15.0000, -1.0000], height: 2.5, material: painted_wall}
  - {name: right_jamb4a, from: [15.0000, -1.0000], to: [15.0000, -1.2500], height: 2.5, material: painted_wall}
  - {name: right_door4, from: [15.0000, -1.2500], to: [15.9000, -1.2500], height: 2.5, material: painted_wall}
  - {name: right_jamb4b, from: [15.9000, -1.2500], to: [15.9000, -1.0000], height: 2.5, material: painted_wall}
  - {name: right_5, from: [15.9000, -1.0000], to: [18.0000, -1.0000], height: 2.5, material: painted_wall}
  - {name: right_jamb5a, from: [18.0000, -1.0000], to: [18.0000, -1.2500], height: 2.5, material: painted_wall}
  - {name: right_door5, from: [18.0000, -1.2500], to: [18.9000, -1.2500], height: 2.5, material: painted_wall}
  - {name: right_jamb5b, from: [18.9000, -1.2500], to: [18.9000, -1.0000], height: 2.5, material: painted_wall}
  - {name: right_6, from: [18.9000, -1.0000], to: [21.0000, -1.0000], height: 2.5, material: painted_wall}
  - {name: right_jamb6a, from: [21.0000, -1.0000], to: [21.0000, -1.2500], height: 2.5, material: painted_wall}
  - {name: right_door6, from: [21.0000, -1.2500], to: [21.9000, -1.2500], height: 2.5, material: painted_wall}
  - {name: right_jamb6b, from: [21.9000, -1.2500], to: [21.9000, -1.0000], height: 2.5, material: painted_wall}
  - {name: right_7, from: [21.9000, -1.0000], to: [24.0000, -1.0000], height: 2.5, material: painted_wall}
  - {name: right_jamb7a, from: [24.0000, -1.0000], to: [24.0000, -1.2500], height: 2.5, material: painted_wall}
  - {name: right_door7, from: [24.0000, -1.2500], to: [24.9000, -1.2500], height: 2.5, material: painted_wall}
  - {name: right_jamb7b, from: [24.9000, -1.2500], to: [24.9000, -1.0000], height: 2.5, material: painted_wall}
  - {name: right_8, from: [24.9000, -1.0000], to: [27.0000, -1.0000], height: 2.5, material: painted_wall}
  - {name: right_jamb8a, from: [27.0000, -1.0000], to: [27.0000, -1.2500], height: 2.5, material: painted_wall}
  - {name: right_door8, from: [27.0000, -1.2500], to: [27.9000, -1.2500], height: 2.5, material: painted_wall}
  - {name: right_jamb8b, from: [27.9000, -1.2500], to: [27.9000, -1.0000], height: 2.5, material: painted_wall}
  - {name: right_9, from: [27.9000, -1.0000], to: [30.0000, -1.0000], height: 2.5, material: painted_wall}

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
