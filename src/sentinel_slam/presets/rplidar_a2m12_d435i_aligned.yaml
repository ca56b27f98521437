# rplidar_a2m12_d435i_aligned: RPLidar A2M12 + RealSense D435i depth aligned to colour (realsense-ros 4.55+, align_depth.enable:=true)
#
# Where the values come from:
# - LiDAR as the rplidar_a2m12 preset: /scan (sllidar_ros2 src/sllidar_node.cpp, RELIABLE
#   KeepLast(10)), frame "laser", angles -pi..+pi, no return = +inf, A2M12 datasheet 0.2-12 m.
# - Depth topics: realsense-ros README ("align_depth": "publish the depth image aligned to the
#   color image on the topic /camera/camera/aligned_depth_to_color/image_raw"), camera_info
#   /camera/camera/aligned_depth_to_color/camera_info. 16UC1 millimetres, 0 = no depth.
# - Frame: aligned depth is expressed in the colour camera's optical frame,
#   camera_color_optical_frame (realsense2_camera OPTICAL_FRAME_ID of the colour stream); the
#   driver publishes camera_link -> camera_color_optical_frame on /tf_static.
# - QoS: SYSTEM_DEFAULT (RELIABLE) like the other image streams; sentinel's best-effort
#   subscriber matches it.
# - Use the unaligned preset (rplidar_a2m12_d435i) when you do not need colour alignment:
#   alignment costs the camera node CPU and resamples depth (holes grow at edges).
sentinel:
  ros__parameters:
    profile: "deployment"
    topics:
      scan: "/scan"
      depth: "/camera/camera/aligned_depth_to_color/image_raw"
      camera_info: "/camera/camera/aligned_depth_to_color/camera_info"
    extrinsic:
      laser_frame: "laser"
      camera_frame: "camera_color_optical_frame"
    geometric:
      override_range_limits: true
      r_min: 0.2
      r_max: 12.0
