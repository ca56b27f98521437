# rplidar_a2m12_d435i_legacy: RPLidar A2M12 + RealSense D435i on realsense-ros 4.54 and earlier (/camera/depth/...)
#
# Where the values come from:
# - LiDAR as the rplidar_a2m12 preset: /scan (sllidar_ros2 src/sllidar_node.cpp, RELIABLE
#   KeepLast(10)), frame "laser", angles -pi..+pi, no return = +inf, A2M12 datasheet 0.2-12 m.
# - Depth topics: realsense-ros before 4.55 put the topics under the camera name only:
#   /camera/depth/image_rect_raw and /camera/depth/camera_info (4.55 added the namespace,
#   giving /camera/camera/...; see the rplidar_a2m12_d435i preset). 16UC1 millimetres.
# - Frame camera_depth_optical_frame, QoS and resolutions as in rplidar_a2m12_d435i.
sentinel:
  ros__parameters:
    profile: "deployment"
    topics:
      scan: "/scan"
      depth: "/camera/depth/image_rect_raw"
      camera_info: "/camera/depth/camera_info"
    extrinsic:
      laser_frame: "laser"
      camera_frame: "camera_depth_optical_frame"
    geometric:
      override_range_limits: true
      r_min: 0.2
      r_max: 12.0
