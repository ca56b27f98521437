# rplidar_a2m12: Slamtec RPLidar A2M12 (the paper's LiDAR) on sllidar_ros2, LiDAR only
#
# Where the values come from:
# - Topic /scan: sllidar_ros2 src/sllidar_node.cpp creates its LaserScan publisher on "scan"
#   with rclcpp::QoS(KeepLast(10)), i.e. RELIABLE; sentinel subscribes best-effort, which
#   matches both reliable and best-effort publishers.
# - Frame "laser": sllidar_ros2 "launch/sllidar_a2m12_launch .py" (the file name has a space;
#   frame_id 'laser', inverted false, angle_compensate true, scan_mode Sensitivity, 256000 baud).
# - Angles: with angle_compensate the driver publishes angle_min = -pi, angle_max = +pi, about
#   1800 beams at 10 Hz (src/sllidar_node.cpp publish_scan), counter-clockwise.
# - No return: +inf (publish_scan writes infinity for a zero distance), never valid here.
# - Range limits: the driver publishes range_min 0.05 m and range_max = the scan mode's
#   max_distance; the A2M12 datasheet gives 0.2-12 m, used here for validity.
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
      r_min: 0.2
      r_max: 12.0
