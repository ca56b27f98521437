"""The libraries behind the user-facing commands: score a bag, run live on a ROS 2
graph (Cyclone DDS or rclpy), replay a bag, build a map, calibrate, batch-score a
fleet.
"""
