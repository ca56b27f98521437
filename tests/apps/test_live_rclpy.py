"""The rclpy transport's testable parts (no ROS 2 here): parameters as rclpy holds them, and a
clean error when rclpy is missing."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest
import yaml

from sentinel_slam.apps.rclpy_node import params_from_ros
from sentinel_slam.errors import ParameterError
from sentinel_slam.params import dump_params, get_profile, params_from_yaml


def _flatten(d, prefix=""):
    """What rclpy's automatically_declare_parameters_from_overrides makes of a params file."""
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def test_ros_parameters_give_the_same_params_as_the_file():
    base = get_profile("paper").with_values({"gate.pass_above": 0.7, "topics.scan": "/lidar",
                                             "extrinsic.camera_in_laser_xyz": [0.1, 0.0, 0.2]})
    text = dump_params(base)
    flat = _flatten(yaml.safe_load(text)["sentinel"]["ros__parameters"])
    flat["use_sim_time"] = False  # declared by every rclpy node
    flat["qos_overrides./scan.subscription.reliability"] = "best_effort"
    assert params_from_ros(flat) == params_from_yaml(text) == base


def test_ros_parameters_are_validated():
    with pytest.raises(ParameterError, match=r"gate\.pass_above"):
        params_from_ros({"gate.pass_above": 2.0})
    with pytest.raises(ParameterError, match=r"unknown parameter 'gate\.nope'"):
        params_from_ros({"gate.nope": 1})


@pytest.mark.skipif(importlib.util.find_spec("rclpy") is not None, reason="rclpy installed")
def test_cli_without_rclpy_is_one_line_error(capsys):
    from sentinel_slam.cli import main

    assert main(["live", "--rclpy"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "rclpy is not importable" in err


ROS2 = Path(__file__).resolve().parents[2] / "ros2"


def test_colcon_package_files_are_consistent():
    import xml.etree.ElementTree as ET

    from sentinel_slam.params import DEFAULT_PROFILE, load_params

    assert load_params(ROS2 / "config" / "params.yaml").profile == DEFAULT_PROFILE
    pkg = ET.parse(ROS2 / "package.xml").getroot()
    assert pkg.findtext("name") == "sentinel_slam_ros"
    assert pkg.find("export/build_type").text == "ament_python"
    assert (ROS2 / "resource" / "sentinel_slam_ros").exists()
    launch = (ROS2 / "launch" / "sentinel.launch.py").read_text()
    compile(launch, "sentinel.launch.py", "exec")
    assert '("/scan", "/scan_adapted")' in launch  # slam_toolbox reads the gated scans
    assert 'name="sentinel"' in launch  # the key of the parameter file
    setup = (ROS2 / "setup.py").read_text()
    assert "sentinel = sentinel_slam_ros.node:main" in setup
    compile((ROS2 / "sentinel_slam_ros" / "node.py").read_text(), "node.py", "exec")
