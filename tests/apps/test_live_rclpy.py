"""The rclpy transport's testable parts (no ROS 2 here): parameters as rclpy holds them, and a
clean error when rclpy is missing."""

from __future__ import annotations

import importlib.util
import typing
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
    # map:= reaches the node's `map` parameter (what SentinelRclpyNode reads under ros2 run)
    assert 'DeclareLaunchArgument("map"' in launch
    assert '"map": LaunchConfiguration("map")' in launch
    setup = (ROS2 / "setup.py").read_text()
    assert "sentinel = sentinel_slam_ros.node:main" in setup
    compile((ROS2 / "sentinel_slam_ros" / "node.py").read_text(), "node.py", "exec")


# --------------------------------------------------------------------------- the rclpy glue
#
# Where real rclpy cannot be had (no wheels for this Python or machine), stand-in modules record
# what SentinelRclpyNode asks of rclpy (publishers, raw subscriptions, QoS, timers) and hand its
# callbacks serialised bytes, as rclpy does for a raw subscription. With real rclpy installed,
# test_live_rclpy_real.py runs the same paths on it (the stand-in test of what it covers skips);
# the `map` ROS parameter is covered here only.


class _Enum:
    def __init__(self, *names):
        for n in names:
            setattr(self, n, n)


class _QoSProfile:
    def __init__(self, **kw):
        self.__dict__.update(kw)


class _Endpoint:
    def __init__(self, cls, topic, qos, callback=None, raw=False):
        self.cls, self.topic, self.qos, self.callback, self.raw = cls, topic, qos, callback, raw
        self.sent: list[bytes] = []

    def publish(self, data):
        self.sent.append(data)


class _Logger:
    def __init__(self, lines):
        self.info = lines.append


class _FakeNode:
    overrides: typing.ClassVar[dict] = {}

    def __init__(self, name, automatically_declare_parameters_from_overrides=False):
        self.name = name
        self.lines: list[str] = []
        self.pubs: dict[str, _Endpoint] = {}
        self.subs: dict[str, _Endpoint] = {}
        self.timers: list = []

    def get_logger(self):
        return _Logger(self.lines)

    def get_parameters_by_prefix(self, prefix):
        from types import SimpleNamespace

        return {k: SimpleNamespace(value=v) for k, v in self.overrides.items()}

    def create_publisher(self, cls, topic, qos, event_callbacks=None):
        self.pubs[topic] = _Endpoint(cls, topic, qos)
        return self.pubs[topic]

    def create_subscription(self, cls, topic, callback, qos, event_callbacks=None, raw=False):
        self.subs[topic] = _Endpoint(cls, topic, qos, callback, raw)
        return self.subs[topic]

    def create_timer(self, period_s, callback):
        self.timers.append((period_s, callback))

    def count_publishers(self, topic):
        return 1

    def destroy_node(self):
        pass


@pytest.fixture
def fake_rclpy(monkeypatch):
    import sys
    import types

    def module(name, **attrs):
        mod = types.ModuleType(name)
        mod.__dict__.update(attrs)
        monkeypatch.setitem(sys.modules, name, mod)
        return mod

    module("rclpy")
    module("rclpy.node", Node=_FakeNode)
    module("rclpy.qos", QoSProfile=_QoSProfile, HistoryPolicy=_Enum("KEEP_LAST"),
           ReliabilityPolicy=_Enum("RELIABLE", "BEST_EFFORT"),
           DurabilityPolicy=_Enum("TRANSIENT_LOCAL", "VOLATILE"))
    module("rclpy.event_handler", PublisherEventCallbacks=_QoSProfile,
           SubscriptionEventCallbacks=_QoSProfile)
    for pkg in ("sensor_msgs", "std_msgs", "diagnostic_msgs", "tf2_msgs", "nav_msgs"):
        msg = module(f"{pkg}.msg")
        msg.__getattr__ = lambda name, pkg=pkg: f"{pkg}/msg/{name}"  # the class rclpy imports
    _FakeNode.overrides = {}
    return _FakeNode


@pytest.mark.skipif(importlib.util.find_spec("rclpy") is not None,
                    reason="real rclpy installed: test_live_rclpy_real.py runs this on it")
def test_rclpy_node_subscribes_the_map_latched_and_publishes_beams(fake_rclpy):
    import numpy as np

    from sentinel_slam.apps.rclpy_node import SentinelRclpyNode
    from sentinel_slam.core.grid_map import GridMap
    from sentinel_slam.ros import messages as m

    from .test_live_map import (
        STALE_MAP_SEGMENTS,
        cabinet_beams,
        map_payload,
        scan_messages,
        static_tf,
    )

    params = get_profile("paper").with_values({"topics.depth": ""})
    node = SentinelRclpyNode(params, map_topic="/map")
    subs = node.node.subs
    assert sorted(subs) == ["/map", "/scan", "/tf", "/tf_static"]
    assert all(s.raw for s in subs.values())
    latched = subs["/map"]
    assert latched.cls == "nav_msgs/msg/OccupancyGrid"
    assert (latched.qos.reliability, latched.qos.durability, latched.qos.depth) == \
        ("RELIABLE", "TRANSIENT_LOCAL", 1)                   # as map_server publishes it
    assert subs["/scan"].qos.reliability == "BEST_EFFORT"
    assert "/sentinel/beams" in node.node.pubs

    subs["/tf_static"].callback(static_tf()[1])
    subs["/map"].callback(map_payload(GridMap.from_segments(STALE_MAP_SEGMENTS, 0.05)))
    assert node.core.maps.wait_idle(30)
    tick = next(cb for period, cb in node.node.timers if period == 0.05)
    tick()                                                   # the timer installs the map
    assert any("in use" in x for x in node.node.lines)
    from .test_live_map import WORLD_CABINET_GONE

    for key, payload in scan_messages(0, 3, WORLD_CABINET_GONE):
        subs["/" + key].callback(payload)
    beams = [m.deserialize(b, m.MSGTYPES["scan"]) for b in node.node.pubs["/sentinel/beams"].sent]
    assert len(beams) == 3
    assert np.all(np.array([b.intensities for b in beams])[:, cabinet_beams()] == 0.0)


def test_rclpy_node_takes_the_map_from_a_ros_parameter(fake_rclpy, tmp_path):
    from sentinel_slam.apps.rclpy_node import SentinelRclpyNode

    fake_rclpy.overrides = {"map": "/floor_map", "topics.depth": "", "use_sim_time": False}
    node = SentinelRclpyNode()
    assert node.core.topics["map"] == "/floor_map"
    assert "/floor_map" in node.node.subs
    fake_rclpy.overrides = {"topics.depth": "", "detection.sector.without_map": True,
                            "detection.beam_cross.without_map": True,
                            "detection.evidence.enabled": True}
    node = SentinelRclpyNode()                       # no map: /tf only for the odom pose
    assert sorted(node.node.subs) == ["/scan", "/tf", "/tf_static"]
    assert node.core.odom is not None
    assert "/sentinel/beams" in node.node.pubs       # the map-less masks, per beam
    fake_rclpy.overrides = {"topics.depth": "",
                            **{f"detection.{k}.enabled": False
                               for k in ("evidence", "mirror", "flicker", "scan_mirror",
                                         "scan_glass")}}
    node = SentinelRclpyNode()               # no camera, no detector: no TF at all, no beams
    assert sorted(node.node.subs) == ["/scan"]
    assert "/sentinel/beams" not in node.node.pubs


def test_cli_rclpy_with_a_bad_map_file_is_one_line(tmp_path, capsys):
    from sentinel_slam.cli import main

    assert main(["live", "--rclpy", "--map", str(tmp_path / "missing.yaml")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "cannot read map file" in err


def test_map_argument_is_a_topic_only_when_it_is_a_ros_name(tmp_path):
    from sentinel_slam.apps.live_map import resolve_map
    from sentinel_slam.errors import InputError, MapError

    assert resolve_map("/map") == (None, "/map")
    assert resolve_map("/robot1/map") == (None, "/robot1/map")
    assert resolve_map(None) == (None, None)
    with pytest.raises(MapError, match="cannot read map file"):
        resolve_map(str(tmp_path / "floor-2.yaml"))
    with pytest.raises(InputError, match="neither a map file nor a topic"):
        resolve_map("/")
