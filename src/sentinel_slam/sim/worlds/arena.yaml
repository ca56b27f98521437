# The paper's arena (paper Sec. 5.A). Units: metres, seconds, degrees.
#
# x along the 1.85 m side, y along the 2.45 m side, origin at the south-west corner (frame `map`).
# 3 columns x 4 rows of ~0.62 m cells; the 0.61 m obstacle sits at the centre and blocks the middle
# column's two central cells, leaving the 10-cell ring T1..T10 numbered counter-clockwise from the
# start box (T1, south middle) to T10 (south-west corner); T4..T8 (the northern half of the ring,
# around the obstacle's north face) are the paper's failure zone. Assumptions the paper leaves
# open are marked [E]: wall and obstacle heights, sensor mounts, which faces carry which material
# in 'mixed', the tile numbering's start cell.
name: arena
description: "SENTINEL paper arena: 1.85 x 2.45 m, white cardboard walls, 0.61 m central obstacle"
materials: default
duration_s: 60.0
start_stamp_s: 1700000000.0

walls:
  # Arena walls: opaque white cardboard [paper], 0.5 m high [E].
  - {name: south, from: [0.0, 0.0], to: [1.85, 0.0], height: 0.5, material: cardboard}
  - {name: east, from: [1.85, 0.0], to: [1.85, 2.45], height: 0.5, material: cardboard}
  - {name: north, from: [1.85, 2.45], to: [0.0, 2.45], height: 0.5, material: cardboard}
  - {name: west, from: [0.0, 2.45], to: [0.0, 0.0], height: 0.5, material: cardboard}
  # The lab room around the arena [E]: only the depth camera sees it, above the arena walls.
  - {name: room_s, from: [-2.0, -1.5], to: [3.85, -1.5], height: 2.6, material: painted_wall}
  - {name: room_e, from: [3.85, -1.5], to: [3.85, 3.95], height: 2.6, material: painted_wall}
  - {name: room_n, from: [3.85, 3.95], to: [-2.0, 3.95], height: 2.6, material: painted_wall}
  - {name: room_w, from: [-2.0, 3.95], to: [-2.0, -1.5], height: 2.6, material: painted_wall}

obstacles:
  - name: obstacle
    box: {center: [0.925, 1.225], size: [0.61, 0.61]}
    height: 0.5          # [E]
    faces: {all: cardboard}

# Conditions re-material the obstacle's faces (south, east, north, west). Paper Table II.
conditions:
  clean: {description: "opaque white"}
  glass: {description: "0.5 mm clear glass on every face", obstacles: {obstacle: glass}}
  mirror: {description: "glass mirror on every face", obstacles: {obstacle: mirror}}
  shining: {description: "metallic paper on every face", obstacles: {obstacle: foil}}
  mixed:
    description: "mirror on two faces, shining paper on the other two (which two: [E])"
    obstacles: {obstacle: {south: mirror, east: mirror, north: foil, west: foil}}
default_condition: clean

# Grid: columns x = [0, 0.6167, 1.2333, 1.85], rows y = [0, 0.6125, 1.225, 1.8375, 2.45].
tiles:
  - {name: T1, rect: [0.6167, 0.0, 1.2333, 0.6125]}
  - {name: T2, rect: [1.2333, 0.0, 1.85, 0.6125]}
  - {name: T3, rect: [1.2333, 0.6125, 1.85, 1.225]}
  - {name: T4, rect: [1.2333, 1.225, 1.85, 1.8375]}
  - {name: T5, rect: [1.2333, 1.8375, 1.85, 2.45]}
  - {name: T6, rect: [0.6167, 1.8375, 1.2333, 2.45]}
  - {name: T7, rect: [0.0, 1.8375, 0.6167, 2.45]}
  - {name: T8, rect: [0.0, 1.225, 0.6167, 1.8375]}
  - {name: T9, rect: [0.0, 0.6125, 0.6167, 1.225]}
  - {name: T10, rect: [0.0, 0.0, 0.6167, 0.6125]}
failure_zone: [T4, T5, T6, T7, T8]

# Nav2-style goals at the tile centres, T1 -> T10 counter-clockwise at 0.2 m/s [paper]. The robot
# stops at each goal, turns in place towards the next, and the pauses fill the 60 s run ("auto").
path:
  waypoints:
    - [0.925, 0.306]    # T1
    - [1.542, 0.306]    # T2
    - [1.542, 0.919]    # T3
    - [1.542, 1.531]    # T4
    - [1.542, 2.144]    # T5
    - [0.925, 2.144]    # T6
    - [0.308, 2.144]    # T7
    - [0.308, 1.531]    # T8
    - [0.308, 0.919]    # T9
    - [0.308, 0.306]    # T10
  speed_mps: 0.2
  accel_mps2: 0.5
  yaw_rate_deg_s: 45.0
  yaw_accel_deg_s2: 90.0
  stop_at_waypoints: true
  dwell_s: auto
  start_yaw_deg: 0.0
  # Trial-to-trial spread of the drive [E]: each trial's values are drawn once from its own seed
  # (the same draw in every condition, so conditions stay paired by trial), Gaussians truncated
  # at 3 sigma, then shrunk where needed so base_link keeps `clearance_m` from every wall and
  # obstacle face (the ring's corridors are ~0.62 m wide, so the robot has ~0.12 m each side).
  # `variability: off` drives the nominal path every trial. The paper gives none of these.
  variability:
    # Where the robot stops around each goal (per axis). Nav2's goal checker accepts anything
    # within xy_goal_tolerance (0.25 m by default): an upper bound, not a typical error; a
    # tuned robot in a 0.6 m cell stops within a few cm [E].
    goal_sigma_m: 0.03
    goal_tolerance_m: 0.25
    # Lateral tracking error along a leg (RMS; zero at the stops): DWB / Regulated Pure
    # Pursuit on a localised robot track a straight line to about 1-2 cm [E].
    lateral_sigma_m: 0.01
    # Cruise speed per leg and yaw rate per turn (relative), acceleration per trial: velocity
    # smoothing and wheel response differ a little from run to run [E].
    speed_sigma_frac: 0.05
    accel_sigma_frac: 0.10
    # Placing the robot by hand in the start box (per axis, heading), and sending the first
    # goal up to 1 s after the recording starts [E].
    start_sigma_m: 0.03
    start_yaw_sigma_deg: 3.0
    start_delay_max_s: 1.0
    corner_radius_sigma_frac: 0.2   # rounded-corner paths only (stop_at_waypoints: false)
    # Robot centre to any wall or face, at least [E]: half the ~0.2 m footprint plus margin.
    clearance_m: 0.18

sensors:
  lidar:
    preset: rplidar_a2m12
    mount: {xyz: [0.0, 0.0, 0.18], rpy_deg: [0, 0, 0]}   # [E] on top of the robot
    qos: best_effort     # the paper: the driver published best-effort (Sec. 2)
  depth:
    # The paper recorded 848x480 (compiled rendering keeps the 50-run experiment near its 60 s
    # budget on 2 cores); `--depth-preset d435i_424x240` halves the depth cost again.
    preset: d435i_848x480
    mount: {xyz: [0.09, 0.0, 0.14], rpy_deg: [0, 0, 0]}  # camera_link [E], level
    rate_hz: 5.0            # recorded rate (the camera runs at 30 fps)
    model: paper            # paper: D435i measures mirror/foil correctly; literature: ghosts, holes

robot:
  track_m: 0.17
  wheel_radius_m: 0.039          # calibrated (true)
  wheel_radius_nominal_m: 0.040  # what the odometry assumes
  ticks_per_rev: 1800
  skid_multiplier: 1.5           # odometry's wheel-separation multiplier (Jackal value) [S]
  yaw_slip: [0.10, 0.30]         # extra wheel rotation on turns per trial [E]
  wheel_noise: 0.01
  wheel_rate_hz: 20.0
  imu: {rate_hz: 68.0, bias_sigma_dps: 0.1, noise_density_dps_rthz: 0.014, resolution_dps: 0.0625}
  ekf_rate_hz: 50.0
  ground_truth_rate_hz: 50.0

faults:
  dropouts: []              # [[start_s, length_s], ...]
  stall_rate_per_min: 0.0   # random USB stalls (Poisson); the paper's arena runs had none
  stall_length_s: [0.1, 0.5]
