# rplidar_a2m12_d435i: the paper's stack: RPLidar A2M12 (sllidar_ros2) + RealSense D435i depth (realsense-ros 4.55+)
#
# Where the values come from:
# - LiDAR as the rplidar_a2m12 preset: /scan (sllidar_ros2 src/sllidar_node.cpp, RELIABLE
#   KeepLast(10)), frame "laser", angles -pi..+pi, no return = +inf, A2M12 datasheet 0.2-12 m.
# - Depth topics: realsense-ros 4.55 and later, README "Published Topics", with the default
#   camera_namespace:=camera camera_name:=camera: /camera/camera/depth/image_rect_raw (16UC1,
#   millimetres, 0 = no depth) and /camera/camera/depth/camera_info. (4.54 and earlier publish
#   /camera/depth/...: use the rplidar_a2m12_d435i_legacy preset.)
# - Frame: the depth image's frame_id is <camera_name>_depth_optical_frame
#   (realsense2_camera include/base_realsense_node.h OPTICAL_FRAME_ID), here
#   camera_depth_optical_frame; the driver publishes camera_link -> optical frames on
#   /tf_static. Publish base_link -> laser and base_link -> camera_link yourself (the URDF), so
#   the laser -> camera chain exists.
# - QoS: depth and camera_info are SYSTEM_DEFAULT (RELIABLE) unless depth_qos:=SENSOR_DATA
#   (README, parameter <stream_type>_qos); sentinel's best-effort subscriber matches both.
# - Resolution: the intrinsics and image size are read from camera_info, so the same file
#   serves both of the D435i profiles this stack uses:
#     ros2 launch realsense2_camera rs_launch.py depth_module.depth_profile:=848x480x30
#       (the paper's resolution, Intel's recommended depth resolution for the D435)
#     ros2 launch realsense2_camera rs_launch.py depth_module.depth_profile:=424x240x30
#       (a quarter of the pixels: for a Raspberry Pi or Jetson-class CPU)
sentinel:
  ros__parameters:
    profile: "deployment"
    topics:
      scan: "/scan"
      depth: "/camera/camera/depth/image_rect_raw"
      camera_info: "/camera/camera/depth/camera_info"
    extrinsic:
      laser_frame: "laser"
      camera_frame: "camera_depth_optical_frame"
    geometric:
      override_range_limits: true
      r_min: 0.2
      r_max: 12.0
