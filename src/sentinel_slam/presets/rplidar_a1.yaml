# rplidar_a1: Slamtec RPLidar A1 (A1M8) on sllidar_ros2, LiDAR only
#
# Where the values come from:
# - Topic /scan: sllidar_ros2 src/sllidar_node.cpp creates its LaserScan publisher on "scan"
#   with rclcpp::QoS(KeepLast(10)), i.e. RELIABLE; sentinel subscribes best-effort, which
#   matches both reliable and best-effort publishers.
# - Frame "laser": sllidar_ros2 launch/sllidar_a1_launch.py (frame_id default 'laser';
#   inverted false, angle_compensate true, scan_mode Sensitivity, 115200 baud).
# - Angles: with angle_compensate the driver publishes angle_min = -pi, angle_max = +pi
#   (src/sllidar_node.cpp publish_scan: angle = pi - device angle), counter-clockwise.
# - No return: +inf (publish_scan writes infinity for a zero distance), never valid here.
# - Range limits: the driver publishes range_min 0.05 m whatever the model; the A1M8 datasheet
#   gives 0.15-12 m, so the datasheet's limits are used for validity.
# - Scan rate 5.5 Hz typical (datasheet): the deployment profile's watchdog (10 periods) and
#   gate time constants (0.5 s / 1.0 s) adapt to it; the paper's frame counts assume 10 Hz.
sentinel:
  ros__parameters:
    profile: "deployment"
    topics:
      scan: "/scan"
      depth: ""  # no depth camera: LiDAR-only, R = R_geo
    extrinsic:
      laser_frame: "laser"
    geometric:
      override_range_limits: true
      r_min: 0.15
      r_max: 12.0
