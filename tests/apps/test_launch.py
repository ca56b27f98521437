"""The launch file's node list per ROS 2 distribution.

slam_toolbox's own launch files (online_async_launch.py on each release branch) start a plain
Node on Humble (2.6) and Iron (2.7), and from Jazzy (2.8) a LifecycleNode with the configure
transition emitted and activate emitted once it is inactive. The launch packages (launch,
launch_ros) are not on PyPI, so the launch description is generated here with stand-ins for
exactly those modules, recording what the launch file asks of them; lifecycle_msgs and
ament_index_python are the real PyPI packages where installed. What `ros2 launch` then does
with that description (starting processes, the lifecycle service calls) is not run here.
"""

from __future__ import annotations

import importlib.util
import sys
import types
from pathlib import Path

import pytest

ROS2 = Path(__file__).resolve().parents[2] / "ros2"
LAUNCH_FILE = ROS2 / "launch" / "sentinel.launch.py"


@pytest.fixture
def slam_module(monkeypatch):
    monkeypatch.syspath_prepend(str(ROS2))
    sys.modules.pop("sentinel_slam_ros.slam", None)
    from sentinel_slam_ros import slam

    return slam


@pytest.mark.parametrize(("version", "distro", "lifecycle"), [
    ("2.6.8", None, False),     # Humble
    ("2.7.4", "iron", False),   # Iron: still a plain Node in its launch files
    ("2.8.1", "jazzy", True),
    ("2.9.0", "kilted", True),
    (None, "humble", False),    # slam_toolbox's version unknown: by the distribution
    (None, "iron", False),
    (None, "jazzy", True),
    (None, "rolling", True),
    ("2.8.0", "humble", True),  # the installed slam_toolbox decides
    (None, None, True),
])
def test_lifecycle_decision(slam_module, version, distro, lifecycle):
    assert slam_module.is_lifecycle(version, distro) is lifecycle


class _Recorded:
    """A launch entity stand-in: its class name and the arguments it was built with."""

    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


class _Config:
    def __init__(self, name, **kw):
        self.name = name

    def perform(self, context):
        return context[self.name]


def _stand_in_launch(monkeypatch) -> None:
    def module(name, **attrs):
        mod = types.ModuleType(name)
        mod.__dict__.update(attrs)
        monkeypatch.setitem(sys.modules, name, mod)

    def kinds(*names):
        return {n: type(n, (_Recorded,), {}) for n in names}

    module("launch", LaunchDescription=type("LaunchDescription", (_Recorded,), {}))
    module("launch.actions", **kinds("DeclareLaunchArgument", "OpaqueFunction", "EmitEvent",
                                     "LogInfo", "RegisterEventHandler"))
    module("launch.substitutions", LaunchConfiguration=_Config)
    module("launch.events", matches_action=lambda action: ("matches", action))
    module("launch_ros")
    module("launch_ros.actions", **kinds("Node", "LifecycleNode"))
    module("launch_ros.event_handlers", **kinds("OnStateTransition"))
    module("launch_ros.events")
    module("launch_ros.events.lifecycle", **kinds("ChangeState"))
    if importlib.util.find_spec("lifecycle_msgs") is None:
        module("lifecycle_msgs")
        module("lifecycle_msgs.msg", Transition=types.SimpleNamespace(
            TRANSITION_CONFIGURE=1, TRANSITION_ACTIVATE=3))


def _share(tmp_path: Path, monkeypatch) -> None:
    """An ament prefix holding sentinel_slam_ros (and no slam_toolbox), for the real
    ament_index_python; a stand-in where that is not installed."""
    if importlib.util.find_spec("ament_index_python") is None:
        mod = types.ModuleType("ament_index_python.packages")
        mod.get_package_share_directory = lambda pkg: str(tmp_path / "share" / pkg)
        monkeypatch.setitem(sys.modules, "ament_index_python", types.ModuleType("a"))
        monkeypatch.setitem(sys.modules, "ament_index_python.packages", mod)
        return
    index = tmp_path / "share" / "ament_index" / "resource_index" / "packages"
    index.mkdir(parents=True)
    (index / "sentinel_slam_ros").write_text("")
    (tmp_path / "share" / "sentinel_slam_ros").mkdir()
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(tmp_path))


def _entities(distro: str, tmp_path: Path, monkeypatch, **config) -> list:
    _stand_in_launch(monkeypatch)
    _share(tmp_path, monkeypatch)
    monkeypatch.syspath_prepend(str(ROS2))
    monkeypatch.setenv("ROS_DISTRO", distro)
    for name in ("sentinel_slam_ros.slam", "sentinel_slam_ros"):
        sys.modules.pop(name, None)
    spec = importlib.util.spec_from_file_location("sentinel_launch", LAUNCH_FILE)
    launch = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(launch)
    ld = launch.generate_launch_description()
    (entities,) = ld.args
    context = {"preset": "", "params_file": "params.yaml", "slam": "true",
               "slam_params_file": "", "use_sim_time": "false", "map": "", **config}
    out = []
    for e in entities:
        if type(e).__name__ == "OpaqueFunction":
            out.extend(e.kwargs["function"](context))
    return out


def _slam(entities: list) -> list:
    return [e for e in entities if e.kwargs.get("package") == "slam_toolbox"]


@pytest.mark.parametrize("distro", ["humble", "iron"])
def test_plain_node_where_slam_toolbox_is_no_lifecycle_node(distro, tmp_path, monkeypatch):
    entities = _entities(distro, tmp_path, monkeypatch)
    (node,) = _slam(entities)
    assert type(node).__name__ == "Node"
    assert node.kwargs["executable"] == "async_slam_toolbox_node"
    assert ("/scan", "/scan_adapted") in node.kwargs["remappings"]
    assert {"scan_topic": "/scan_adapted", "use_sim_time": False} in node.kwargs["parameters"]
    assert not [e for e in entities if type(e).__name__ in ("EmitEvent",
                                                            "RegisterEventHandler")]


@pytest.mark.parametrize("distro", ["jazzy", "kilted"])
def test_lifecycle_node_configured_then_activated(distro, tmp_path, monkeypatch):
    from lifecycle_msgs.msg import Transition

    entities = _entities(distro, tmp_path, monkeypatch, slam_params_file="mapper.yaml")
    (node,) = _slam(entities)
    assert type(node).__name__ == "LifecycleNode"
    assert node.kwargs["namespace"] == ""
    assert ("/scan", "/scan_adapted") in node.kwargs["remappings"]
    assert node.kwargs["parameters"][0] == "mapper.yaml"
    assert {"use_lifecycle_manager": False} in node.kwargs["parameters"]
    emits = [e for e in entities if type(e).__name__ == "EmitEvent"]
    (configure,) = emits
    change = configure.kwargs["event"]
    assert change.kwargs["transition_id"] == Transition.TRANSITION_CONFIGURE
    assert change.kwargs["lifecycle_node_matcher"] == ("matches", node)
    (handler,) = [e for e in entities if type(e).__name__ == "RegisterEventHandler"]
    (on_state,) = handler.args
    assert on_state.kwargs["target_lifecycle_node"] is node
    assert (on_state.kwargs["start_state"], on_state.kwargs["goal_state"]) == \
        ("configuring", "inactive")
    activate = [e for e in on_state.kwargs["entities"] if type(e).__name__ == "EmitEvent"]
    assert [a.kwargs["event"].kwargs["transition_id"] for a in activate] == \
        [Transition.TRANSITION_ACTIVATE]


def test_slam_false_starts_only_sentinel(tmp_path, monkeypatch):
    entities = _entities("jazzy", tmp_path, monkeypatch, slam="false")
    assert [e.kwargs["package"] for e in entities] == ["sentinel_slam_ros"]
    assert entities[0].kwargs["name"] == "sentinel"
