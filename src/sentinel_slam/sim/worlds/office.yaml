# An office floor for map-less detection: building scale, failure surfaces in view for part of
# the path only, so one run has corrupted and clean stretches. Everything here is [E] (a typical
# small office: 24 x 14 m, a 2 m corridor, 2.6 m ceilings); the materials are the library's, with
# nothing added. Units: metres, seconds, degrees. Frame `map`, origin at the south-west corner.
#
#   y=14 +--------------------------------------------------------------+
#        |          | meeting room |                                    |
#        |          |  (table)     |                                    |
#   y=8  +----------+~~~glass~~~~~~+--------+=mirror=+------------------+   corridor north wall
#        |  start ->  corridor  ->  ->  ->  ->  ->  ->  ->  ->  ->  v   |
#   y=6  +--+ door +------------------+glass|door+------------+ door +--+   corridor south wall
#        |   ^                                         [foil][foil]  v  |
#        |   <-  <-  <-  open office: desks  <-  <-  <-  <-  <-  <- <   |
#   y=0  +--------------------------------------------------------------+
#
# The robot drives the corridor east past the glass meeting-room wall (x 4-10), the glass door
# (x 11-12) and the wall mirror (x 15-16.5), turns south through the east doorway, drives the open
# office west past two metal cabinets wrapped in shiny foil (x 14.5-16.7), and returns north
# through the west doorway. The trial's draw varies where it turns, how far off the centre line it
# drives, its speeds and its start (see `variability`).
name: office
description: "office floor: corridor with a glass meeting-room wall, glass door and wall mirror; open office with foil-wrapped metal cabinets"
materials: default
duration_s: 85.0
start_stamp_s: 1700000000.0

walls:
  # Outer walls, painted plaster.
  - {name: outer_s, from: [0.0, 0.0], to: [24.0, 0.0], height: 2.6, material: painted_wall}
  - {name: outer_e, from: [24.0, 0.0], to: [24.0, 14.0], height: 2.6, material: painted_wall}
  - {name: outer_n, from: [24.0, 14.0], to: [0.0, 14.0], height: 2.6, material: painted_wall}
  - {name: outer_w, from: [0.0, 14.0], to: [0.0, 0.0], height: 2.6, material: painted_wall}
  # Corridor north wall (y = 8): the meeting room's glass wall, then a wall mirror.
  - {name: north_a, from: [0.0, 8.0], to: [4.0, 8.0], height: 2.6, material: painted_wall}
  - {name: meeting_glass, from: [4.0, 8.0], to: [10.0, 8.0], height: 2.6, material: glass}
  - {name: north_b, from: [10.0, 8.0], to: [15.0, 8.0], height: 2.6, material: painted_wall}
  - {name: wall_mirror, from: [15.0, 7.99], to: [16.5, 7.99], base: 0.05, height: 1.8,
     material: mirror}
  - {name: north_c, from: [15.0, 8.0], to: [24.0, 8.0], height: 2.6, material: painted_wall}
  # Meeting room side walls (x = 4 and x = 10).
  - {name: meeting_w, from: [4.0, 8.0], to: [4.0, 14.0], height: 2.6, material: painted_wall}
  - {name: meeting_e, from: [10.0, 8.0], to: [10.0, 14.0], height: 2.6, material: painted_wall}
  # Corridor south wall (y = 6): doorways at x 2-3.2 and 19-20.2, a closed glass door at x 11-12.
  - {name: south_a, from: [0.0, 6.0], to: [2.0, 6.0], height: 2.6, material: painted_wall}
  - {name: south_b, from: [3.2, 6.0], to: [11.0, 6.0], height: 2.6, material: painted_wall}
  - {name: glass_door, from: [11.0, 6.0], to: [12.0, 6.0], height: 2.1, material: glass}
  - {name: south_c, from: [12.0, 6.0], to: [19.0, 6.0], height: 2.6, material: painted_wall}
  - {name: south_d, from: [20.2, 6.0], to: [24.0, 6.0], height: 2.6, material: painted_wall}

obstacles:
  # Meeting-room table, seen through the glass wall.
  - {name: table, box: {center: [7.0, 11.0], size: [2.4, 1.2]}, height: 0.75,
     faces: {all: painted_wall}}
  # Open-office desks (solid side panels down to the floor).
  - {name: desk_1, box: {center: [5.0, 1.4], size: [1.6, 0.8]}, height: 0.75,
     faces: {all: painted_wall}}
  - {name: desk_2, box: {center: [9.0, 1.4], size: [1.6, 0.8]}, height: 0.75,
     faces: {all: painted_wall}}
  - {name: desk_3, box: {center: [12.5, 1.4], size: [1.6, 0.8]}, height: 0.75,
     faces: {all: painted_wall}}
  # Metal filing cabinets wrapped in shiny foil on every face.
  - {name: cabinet_1, box: {center: [15.0, 4.3], size: [1.0, 0.6]}, height: 1.3,
     faces: {all: foil}}
  - {name: cabinet_2, box: {center: [16.2, 4.3], size: [1.0, 0.6]}, height: 1.3,
     faces: {all: foil}}

conditions:
  office: {description: "glass meeting-room wall, glass door, wall mirror, foil cabinets"}
  clean:
    description: "the same floor with every failure surface opaque (the clean reference)"
    walls: {meeting_glass: painted_wall, glass_door: painted_wall, wall_mirror: painted_wall}
    obstacles: {cabinet_1: painted_wall, cabinet_2: painted_wall}
default_condition: office

tiles:
  - {name: corridor_w, rect: [0.0, 6.0, 4.0, 8.0]}
  - {name: glass_wall, rect: [4.0, 6.0, 10.0, 8.0]}
  - {name: glass_door, rect: [10.0, 6.0, 13.0, 8.0]}
  - {name: mirror, rect: [13.0, 6.0, 18.0, 8.0]}
  - {name: corridor_e, rect: [18.0, 6.0, 24.0, 8.0]}
  - {name: office_e, rect: [17.5, 0.0, 24.0, 6.0]}
  - {name: cabinets, rect: [13.0, 0.0, 17.5, 6.0]}
  - {name: office_w, rect: [0.0, 0.0, 13.0, 6.0]}
failure_zone: [glass_wall, glass_door, mirror, cabinets]

path:
  waypoints:
    - [1.0, 7.0]      # start, corridor west end
    - [19.6, 7.0]     # east doorway
    - [19.6, 3.0]     # open office
    - [2.6, 3.0]      # west doorway
    - [2.6, 7.0]      # back in the corridor
  speed_mps: 0.5      # [E] an office delivery robot's cruise speed
  accel_mps2: 0.5
  yaw_rate_deg_s: 45.0
  yaw_accel_deg_s2: 90.0
  stop_at_waypoints: false
  turn_radius_m: 0.4
  dwell_s: 0.0
  start_yaw_deg: 0.0
  # Trial-to-trial spread [E]: where the robot turns, how far off the corridor's centre line it
  # drives (a local planner keeps ~0.1 m), speed per leg, start placement (the format caps the
  # spreads at 0.1 m).
  variability:
    goal_sigma_m: 0.1
    goal_tolerance_m: 0.3
    lateral_sigma_m: 0.1
    speed_sigma_frac: 0.1
    accel_sigma_frac: 0.1
    start_sigma_m: 0.1
    start_yaw_sigma_deg: 3.0
    start_delay_max_s: 1.0
    corner_radius_sigma_frac: 0.2
    clearance_m: 0.3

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

robot:
  track_m: 0.17
  wheel_radius_m: 0.039
  wheel_radius_nominal_m: 0.040
  ticks_per_rev: 1800
  skid_multiplier: 1.5
  yaw_slip: [0.10, 0.30]
  wheel_noise: 0.01
  wheel_rate_hz: 20.0
  imu: {rate_hz: 68.0, bias_sigma_dps: 0.1, noise_density_dps_rthz: 0.014, resolution_dps: 0.0625}
  ekf_rate_hz: 50.0
  ground_truth_rate_hz: 50.0

faults:
  dropouts: []
  stall_rate_per_min: 0.0
  stall_length_s: [0.1, 0.5]
