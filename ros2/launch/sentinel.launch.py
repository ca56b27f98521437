"""Start SENTINEL between the LiDAR driver and slam_toolbox.

    ros2 launch sentinel_slam_ros sentinel.launch.py [preset:=NAME | params_file:=...]
        [slam:=true|false] [slam_params_file:=...] [use_sim_time:=false] [map:=/map|FILE]

preset:=NAME starts SENTINEL with a robot preset shipped in the sentinel_slam Python package
(`sentinel params --presets` lists them, e.g. rplidar_a2m12_d435i or turtlebot4); it takes
precedence over params_file. Without either, config/params.yaml (the shipping default profile).

SENTINEL reads /scan (best effort: works with ydlidar_ros2_driver and sllidar_ros2), the depth
camera and /tf_static, and publishes /scan_adapted; slam_toolbox is started with its scan topic
remapped to /scan_adapted, so rejected scans never reach the map. It is started as its own
launch files start it: a plain node on Humble and Iron, a lifecycle node configured and
activated by this launch on Jazzy and later (see sentinel_slam_ros/slam.py). map:= switches the map
detector on: an OccupancyGrid topic (/map from map_server or slam_toolbox, subscribed transient
local) or a map_server YAML file; the pose then comes from /tf, and /sentinel/beams shows the
masked beams.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from sentinel_slam_ros.slam import installed_version, is_lifecycle, slam_toolbox_actions

# slam_toolbox reads its scans from the gated topic (both spellings of its scan topic)
SLAM_REMAPPINGS = [("/scan", "/scan_adapted"), ("scan", "/scan_adapted")]


def _sentinel_node(context):
    preset = LaunchConfiguration("preset").perform(context)
    if preset:
        # The presets ship with the Python package; an unknown name fails the launch with the
        # list of known ones.
        from sentinel_slam.presets import preset_path

        params = preset_path(preset)
    else:
        params = LaunchConfiguration("params_file").perform(context)
    return [Node(
        package="sentinel_slam_ros",
        executable="sentinel",
        name="sentinel",  # the node name the parameter file is keyed by
        output="screen",
        parameters=[params, {"use_sim_time": LaunchConfiguration("use_sim_time"),
                             "map": LaunchConfiguration("map")}],
    )]


def _slam_toolbox(context):
    if LaunchConfiguration("slam").perform(context) != "true":
        return []
    params_file = LaunchConfiguration("slam_params_file").perform(context)
    params = [{"scan_topic": "/scan_adapted",
               "use_sim_time": LaunchConfiguration("use_sim_time").perform(context) == "true"}]
    lifecycle = is_lifecycle(installed_version(), os.environ.get("ROS_DISTRO"))
    return slam_toolbox_actions([params_file, *params] if params_file else params,
                                SLAM_REMAPPINGS, lifecycle)


def generate_launch_description():
    share = get_package_share_directory("sentinel_slam_ros")
    return LaunchDescription([
        DeclareLaunchArgument("preset", default_value="",
                              description="robot preset (sentinel params --presets); "
                              "overrides params_file"),
        DeclareLaunchArgument("params_file",
                              default_value=os.path.join(share, "config", "params.yaml"),
                              description="SENTINEL parameter file (sentinel params --dump)"),
        DeclareLaunchArgument("slam", default_value="true",
                              description="also start slam_toolbox on /scan_adapted"),
        DeclareLaunchArgument("slam_params_file", default_value="",
                              description="slam_toolbox parameter file (default: its defaults)"),
        DeclareLaunchArgument("use_sim_time", default_value="false"),
        DeclareLaunchArgument("map", default_value="",
                              description="reference map for the map detector: an "
                              "OccupancyGrid topic (/map) or a map_server YAML file"),
        OpaqueFunction(function=_sentinel_node),
        OpaqueFunction(function=_slam_toolbox),
    ])
