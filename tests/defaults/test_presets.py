"""Robot presets: each loads, validates, names its profile, round-trips, and cites its driver."""

from __future__ import annotations

import re
import sys
import types
from pathlib import Path

import pytest

from sentinel_slam.cli import main
from sentinel_slam.params import dump_params, params_from_yaml
from sentinel_slam.presets import (
    PRESETS,
    describe_presets,
    load_preset,
    preset_header,
    preset_path,
    preset_text,
    render_preset,
)

REPO = Path(__file__).resolve().parents[2]
TICKETS = re.compile(r"\bSPEC\b|\bissue [0-9]+|notes/sensors\.md|\.\./shared", re.IGNORECASE)

EXPECTED = {
    # name: (scan topic, depth topic ("" = LiDAR-only), laser frame)
    "rplidar_a1": ("/scan", "", "laser"),
    "rplidar_a2m12": ("/scan", "", "laser"),
    "rplidar_s2": ("/scan", "", "laser"),
    "ydlidar_x4": ("/scan", "", "laser_frame"),
    "rplidar_a2m12_d435i": ("/scan", "/camera/camera/depth/image_rect_raw", "laser"),
    "rplidar_a2m12_d435i_aligned": ("/scan", "/camera/camera/aligned_depth_to_color/image_raw",
                                    "laser"),
    "rplidar_a2m12_d435i_legacy": ("/scan", "/camera/depth/image_rect_raw", "laser"),
    "turtlebot4": ("/scan", "/oakd/stereo/image_raw", "laser"),
}


def test_the_stacks_are_covered():
    assert set(PRESETS) == set(EXPECTED)


@pytest.mark.parametrize("name", PRESETS)
def test_preset_loads_validates_and_names_its_profile(name):
    p = load_preset(name)
    assert p.profile == "deployment"
    assert p.calibration == ""
    scan, depth, frame = EXPECTED[name]
    assert (p.topics.scan, p.topics.depth, p.extrinsic.laser_frame) == (scan, depth, frame)
    if depth:
        # the camera_info lives beside the image
        assert p.topics.camera_info.rsplit("/", 1)[0] == depth.rsplit("/", 1)[0]
        assert p.extrinsic.camera_frame.endswith("_optical_frame")
    g = p.geometric
    if g.override_range_limits:
        assert 0.0 < g.r_min < g.r_max <= 40.0


@pytest.mark.parametrize("name", PRESETS)
def test_preset_round_trips_through_dump_and_load(name):
    p = load_preset(name)
    assert params_from_yaml(dump_params(p)) == p
    assert params_from_yaml(render_preset(name)) == p


@pytest.mark.parametrize("name", PRESETS)
def test_preset_cites_its_driver_not_a_ticket(name):
    head = preset_header(name)
    assert head[0].startswith(f"{name}: ")
    text = preset_text(name)
    assert "Where the values come from" in text
    assert not TICKETS.search(text), name
    # every source line names a driver file or a datasheet
    assert re.search(r"\.(cpp|py|yaml|xacro)\b|README|datasheet", text)


def test_cli_lists_presets_one_line_each(capsys):
    assert main(["params", "--presets"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in out] == list(PRESETS)
    for line, (name, what) in zip(out, describe_presets(), strict=True):
        assert what
        assert line.split(None, 1)[1].strip() == what, name


def test_cli_dump_preset(capsys):
    assert main(["params", "--dump", "--preset", "rplidar_a2m12_d435i"]) == 0
    out = capsys.readouterr().out
    assert params_from_yaml(out) == load_preset("rplidar_a2m12_d435i")
    assert "realsense-ros" in out  # the sources travel with the dump
    assert "profile: \"deployment\"" in out


def test_cli_unknown_preset(capsys):
    assert main(["params", "--dump", "--preset", "nope"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "unknown preset 'nope'" in err


def test_preset_file_is_shipped_as_package_data():
    for name in PRESETS:
        assert Path(preset_path(name)).is_file()
    pyproject = (REPO / "pyproject.toml").read_text()
    assert '"presets/*.yaml"' in pyproject
    assert '"profiles/*.yaml"' not in pyproject  # matched nothing


def test_score_with_a_preset(tmp_path, capsys):
    from tests.apps.fleet.conftest import write_scan_bag

    bag = write_scan_bag(tmp_path / "in", n=15)
    assert main(["score", str(bag), "--csv", str(tmp_path / "v.csv"), "--no-progress",
                 "--preset", "rplidar_a2m12"]) == 0
    err = capsys.readouterr().err
    assert "lidar-only" in err
    assert "profile deployment" in err


# --------------------------------------------------------------- the ROS 2 launch file


class _Config:
    def __init__(self, name, default=None):
        self.name = name

    def perform(self, context):
        return context[self.name]


def _fake_launch_modules(monkeypatch):
    """Just enough of launch / launch_ros / ament_index_python to evaluate the launch file."""
    made = {}

    def mod(name, **attrs):
        m = types.ModuleType(name)
        m.__dict__.update(attrs)
        monkeypatch.setitem(sys.modules, name, m)
        made[name] = m

    class _Rec:
        def __init__(self, *args, **kwargs):
            self.args, self.kwargs = args, kwargs

    mod("ament_index_python")
    mod("ament_index_python.packages", get_package_share_directory=lambda _p: "/share")
    mod("launch", LaunchDescription=_Rec)
    mod("launch.actions", DeclareLaunchArgument=_Rec, OpaqueFunction=_Rec)
    mod("launch.conditions", IfCondition=_Rec)
    mod("launch.substitutions", LaunchConfiguration=_Config, PythonExpression=_Rec)
    mod("launch_ros")
    mod("launch_ros.actions", Node=_Rec)


def test_launch_file_takes_a_preset(monkeypatch):
    _fake_launch_modules(monkeypatch)
    monkeypatch.syspath_prepend(str(REPO / "ros2"))  # the launch file's helper package
    code = (REPO / "ros2" / "launch" / "sentinel.launch.py").read_text()
    ns: dict = {}
    exec(compile(code, "sentinel.launch.py", "exec"), ns)
    desc = ns["generate_launch_description"]()
    actions = desc.args[0]
    declared = {a.args[0]: a.kwargs.get("default_value") for a in actions
                if type(a).__name__ == "_Rec" and a.args and isinstance(a.args[0], str)}
    assert declared["preset"] == ""
    # the node's opaque function (the other starts slam_toolbox as the distribution needs)
    (opaque,) = [a for a in actions if "function" in a.kwargs
                 and a.kwargs["function"].__name__ == "_sentinel_node"]
    ctx = {"preset": "turtlebot4", "params_file": "/share/config/params.yaml",
           "use_sim_time": "false", "map": ""}
    (node,) = opaque.kwargs["function"](ctx)
    assert node.kwargs["parameters"][0] == preset_path("turtlebot4")
    assert node.kwargs["name"] == "sentinel"
    ctx["preset"] = ""
    (node,) = opaque.kwargs["function"](ctx)
    assert node.kwargs["parameters"][0] == "/share/config/params.yaml"
