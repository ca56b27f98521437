# The paper's corridor validation (Sec. 6.A, Table III): acrylic sheets brought around a standing
# robot, then removed. The paper gives no corridor geometry, so everything here is [E]: a 2.0 m
# wide painted corridor, closed 4 m ahead of the robot and open behind it (its far end beyond the
# LiDAR's 12 m, so those beams return nothing); four 0.8 m acrylic sheets held upright around the
# robot (0.1-0.9 m above the floor) from 10 s to 20 s. Units: metres, seconds, degrees.
name: corridor
description: "corridor with acrylic sheets held around the robot (10-20 s), then removed"
materials: default
duration_s: 30.0
start_stamp_s: 1700000000.0

walls:
  - {name: left, from: [-16.0, 1.0], to: [4.0, 1.0], height: 2.5, material: painted_wall}
  - {name: right, from: [4.0, -1.0], to: [-16.0, -1.0], height: 2.5, material: painted_wall}
  - {name: end, from: [4.0, 1.0], to: [4.0, -1.0], height: 2.5, material: painted_wall}
  - {name: far_end, from: [-16.0, -1.0], to: [-16.0, 1.0], height: 2.5, material: painted_wall}
  # Handheld acrylic sheets, a 0.8 m square around the robot, present from 10 s to 20 s.
  - {name: sheet_front, from: [0.4, -0.4], to: [0.4, 0.4], base: 0.1, height: 0.9,
     material: acrylic, active_s: [10.0, 20.0]}
  - {name: sheet_left, from: [0.4, 0.4], to: [-0.4, 0.4], base: 0.1, height: 0.9,
     material: acrylic, active_s: [10.0, 20.0]}
  - {name: sheet_back, from: [-0.4, 0.4], to: [-0.4, -0.4], base: 0.1, height: 0.9,
     material: acrylic, active_s: [10.0, 20.0]}
  - {name: sheet_right, from: [-0.4, -0.4], to: [0.4, -0.4], base: 0.1, height: 0.9,
     material: acrylic, active_s: [10.0, 20.0]}

conditions:
  corridor: {description: "normal -> acrylic on all sides -> removed"}
default_condition: corridor

phases:
  - {name: normal, start_s: 0.0, end_s: 10.0}
  - {name: acrylic, start_s: 10.0, end_s: 20.0}
  - {name: recovery, start_s: 20.0, end_s: 30.0}

tiles: []

path:
  waypoints: [[0.0, 0.0]]
  speed_mps: 0.0
  start_yaw_deg: 0.0
  # The robot stands still: only where it was placed differs per trial [E] (see arena.yaml).
  variability: {start_sigma_m: 0.03, start_yaw_sigma_deg: 3.0, clearance_m: 0.18}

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
