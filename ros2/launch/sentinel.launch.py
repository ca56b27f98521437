"""Start SENTINEL between the LiDAR driver and slam_toolbox.

    ros2 launch sentinel_slam_ros sentinel.launch.py [params_file:=...] [slam:=true|false]
        [slam_params_file:=...] [use_sim_time:=false]

SENTINEL reads /scan (best effort: works with ydlidar_ros2_driver and sllidar_ros2), the depth
camera and /tf_static, and publishes /scan_adapted; slam_toolbox is started with its scan topic
remapped to /scan_adapted, so rejected scans never reach the map.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node


def generate_launch_description():
    share = get_package_share_directory("sentinel_slam_ros")
    params_file = LaunchConfiguration("params_file")
    slam = LaunchConfiguration("slam")
    slam_params_file = LaunchConfiguration("slam_params_file")
    use_sim_time = LaunchConfiguration("use_sim_time")

    sentinel = Node(
        package="sentinel_slam_ros",
        executable="sentinel",
        name="sentinel",  # the node name the parameter file is keyed by
        output="screen",
        parameters=[params_file, {"use_sim_time": use_sim_time}],
    )
    slam_params = [{"scan_topic": "/scan_adapted", "use_sim_time": use_sim_time}]
    slam_toolbox = Node(
        package="slam_toolbox",
        executable="async_slam_toolbox_node",
        name="slam_toolbox",
        output="screen",
        parameters=[slam_params_file, *slam_params],
        remappings=[("/scan", "/scan_adapted"), ("scan", "/scan_adapted")],
        condition=IfCondition(PythonExpression(["'", slam, "' == 'true' and '",
                                                slam_params_file, "' != ''"])),
    )
    slam_toolbox_defaults = Node(
        package="slam_toolbox",
        executable="async_slam_toolbox_node",
        name="slam_toolbox",
        output="screen",
        parameters=slam_params,
        remappings=[("/scan", "/scan_adapted"), ("scan", "/scan_adapted")],
        condition=IfCondition(PythonExpression(["'", slam, "' == 'true' and '",
                                                slam_params_file, "' == ''"])),
    )
    return LaunchDescription([
        DeclareLaunchArgument("params_file",
                              default_value=os.path.join(share, "config", "params.yaml"),
                              description="SENTINEL parameter file (sentinel params --dump)"),
        DeclareLaunchArgument("slam", default_value="true",
                              description="also start slam_toolbox on /scan_adapted"),
        DeclareLaunchArgument("slam_params_file", default_value="",
                              description="slam_toolbox parameter file (default: its defaults)"),
        DeclareLaunchArgument("use_sim_time", default_value="false"),
        sentinel,
        slam_toolbox,
        slam_toolbox_defaults,
    ])
