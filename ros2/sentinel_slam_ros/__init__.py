"""ROS 2 wrapper package of sentinel-slam (the node logic is in `sentinel_slam.ros`)."""
