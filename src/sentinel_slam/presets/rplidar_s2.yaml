# rplidar_s2: Slamtec RPLidar S2 (time of flight, 30 m) on sllidar_ros2, LiDAR only
#
# Where the values come from:
# - Topic /scan: sllidar_ros2 src/sllidar_node.cpp creates its LaserScan publisher on "scan"
#   with rclcpp::QoS(KeepLast(10)), i.e. RELIABLE; sentinel subscribes best-effort, which
#   matches both reliable and best-effort publishers.
# - Frame "laser": sllidar_ros2 launch/sllidar_s2_launch.py (frame_id 'laser', inverted false,
#   angle_compensate true, scan_mode DenseBoost, 1000000 baud).
# - Angles: with angle_compensate the driver publishes angle_min = -pi, angle_max = +pi
#   (src/sllidar_node.cpp publish_scan), counter-clockwise.
# - No return: +inf (publish_scan writes infinity for a zero distance), never valid here.
# - Range limits: the driver publishes range_min 0.05 m and range_max = the scan mode's
#   max_distance; the S2 datasheet gives 0.05-30 m (white target), used here for validity.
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
      r_min: 0.05
      r_max: 30.0
