# turtlebot4: TurtleBot 4 (standard and lite): RPLidar A1 on /scan + OAK-D stereo depth (depthai_ros_driver)
#
# Where the values come from:
# - LiDAR: turtlebot4_robot turtlebot4_bringup/launch/rplidar.launch.py starts rplidar_ros
#   (rplidar_composition) with frame_id 'laser', angle_compensate true, inverted false, on
#   /scan, and a static transform base_link -> laser (standard: x -0.048, z 0.14, yaw 90 deg;
#   lite: z 0.07, yaw 90 deg). No return = +inf. RPLidar A1M8 datasheet: 0.15-12 m.
# - Depth: turtlebot4_bringup/launch/oakd.launch.py runs depthai_ros_driver::Camera as the node
#   "oakd" with config/oakd_pro.yaml (or oakd_lite.yaml): i_pipeline_type RGBD. The stereo
#   node publishes depth on ~/stereo/image_raw and ~/stereo/camera_info
#   (depthai_ros_driver src/dai_nodes/sensors/stereo.cpp), i.e. /oakd/stereo/image_raw
#   (16UC1 millimetres) and /oakd/stereo/camera_info.
# - Frame: with depth aligned to the RGB sensor (the RGBD pipeline's default) the image frame is
#   oakd_rgb_camera_optical_frame (stereo.cpp: tf prefix of the aligned socket; the TurtleBot 4
#   URDF turtlebot4_description/urdf/sensors/oakd.urdf.xacro defines oakd_rgb_camera_optical_frame).
# - A namespaced robot (namespace:=/robot1) publishes /robot1/scan and /robot1/oakd/...: prefix
#   the topics below with the namespace; TF frame names are not namespaced.
# - QoS: rplidar_ros publishes RELIABLE and the camera through image_transport (RELIABLE);
#   sentinel's best-effort subscribers match both.
sentinel:
  ros__parameters:
    profile: "deployment"
    topics:
      scan: "/scan"
      depth: "/oakd/stereo/image_raw"
      camera_info: "/oakd/stereo/camera_info"
    extrinsic:
      laser_frame: "laser"
      camera_frame: "oakd_rgb_camera_optical_frame"
    geometric:
      override_range_limits: true
      r_min: 0.15
      r_max: 12.0
