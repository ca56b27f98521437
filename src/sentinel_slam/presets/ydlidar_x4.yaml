# ydlidar_x4: YDLidar X4 on ydlidar_ros2_driver (params/X4.yaml), LiDAR only
#
# Where the values come from:
# - Topic /scan, QoS BEST_EFFORT: ydlidar_ros2_driver src/ydlidar_ros2_driver_node.cpp creates
#   its publisher on "scan" with rclcpp::SensorDataQoS(). A RELIABLE subscriber receives
#   nothing from it; sentinel subscribes best-effort.
# - Frame "laser_frame": params/X4.yaml (frame_id: laser_frame); launch/ydlidar_launch.py
#   publishes the static transform base_link -> laser_frame (z 0.02 m).
# - Angles: params/X4.yaml angle_min -180, angle_max 180 (degrees; the driver publishes
#   radians), reversion true, inverted true, 10 Hz, about 500 beams a turn.
# - No return: 0.0 (params/X4.yaml invalid_range_is_inf: false). 0 is below range_min, so it
#   counts as invalid, exactly like +inf.
# - Range limits: the driver publishes range_min 0.1 m and range_max 12.0 m from params/X4.yaml
#   and drops readings outside them itself; the message's limits are used (not overridden).
sentinel:
  ros__parameters:
    profile: "deployment"
    topics:
      scan: "/scan"
      depth: ""  # no depth camera: LiDAR-only, R = R_geo
    extrinsic:
      laser_frame: "laser_frame"
    geometric:
      override_range_limits: false
