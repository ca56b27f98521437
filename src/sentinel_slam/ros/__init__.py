"""Bag and message I/O: rosbag2 reading and writing, ROS 2 message conversion, TF,
occupancy-grid maps and the detectors' map, pose and odometry inputs.
"""
