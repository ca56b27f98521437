"""slam_toolbox started as its own launch files start it, whichever ROS 2 it comes with.

slam_toolbox 2.8 (Jazzy and later) made its nodes lifecycle nodes: its launch files start a
``LifecycleNode`` and emit the configure transition, then activate once it is inactive; a
plain ``Node`` of it stays unconfigured and never subscribes the scan. Humble (2.6) and Iron
(2.7) start a plain ``Node``. Which one applies is read from the installed slam_toolbox's
version (its package.xml), else from ``ROS_DISTRO``.

The decision is plain Python (tested without ROS); :func:`slam_toolbox_actions` imports the
launch packages only when a launch file calls it.
"""

from __future__ import annotations

import os
import re
import xml.etree.ElementTree as ET

__all__ = ["LIFECYCLE_SINCE", "installed_version", "is_lifecycle", "slam_toolbox_actions"]

LIFECYCLE_SINCE = (2, 8)  # slam_toolbox's first Jazzy release line
# Distributions whose slam_toolbox starts as a plain node (its launch files: Node(...))
PLAIN_NODE_DISTROS = frozenset({"foxy", "galactic", "humble", "iron"})


def _version_tuple(text: str) -> tuple[int, ...]:
    return tuple(int(x) for x in re.findall(r"\d+", text)[:3])


def installed_version() -> str | None:
    """slam_toolbox's version from its package.xml in the ament index (None: not found)."""
    try:
        from ament_index_python.packages import get_package_share_directory

        share = get_package_share_directory("slam_toolbox")
        return ET.parse(os.path.join(share, "package.xml")).getroot().findtext("version")
    except Exception:  # not installed, no ament index: decide by the distribution
        return None


def is_lifecycle(version: str | None, distro: str | None) -> bool:
    """Whether slam_toolbox is a lifecycle node: by its version when known, else by the
    distribution's name; the newest convention when neither is known."""
    if version and _version_tuple(version):
        return _version_tuple(version) >= LIFECYCLE_SINCE
    if distro:
        return distro.strip().lower() not in PLAIN_NODE_DISTROS
    return True


def slam_toolbox_actions(parameters: list, remappings: list, lifecycle: bool) -> list:
    """The launch actions that start async_slam_toolbox_node (and, as a lifecycle node,
    configure and activate it as slam_toolbox's online_async_launch.py does)."""
    kwargs = {"package": "slam_toolbox", "executable": "async_slam_toolbox_node",
                  "name": "slam_toolbox", "output": "screen", "remappings": remappings}
    if not lifecycle:
        from launch_ros.actions import Node

        return [Node(parameters=parameters, **kwargs)]

    from launch.actions import EmitEvent, LogInfo, RegisterEventHandler
    from launch.events import matches_action
    from launch_ros.actions import LifecycleNode
    from launch_ros.event_handlers import OnStateTransition
    from launch_ros.events.lifecycle import ChangeState
    from lifecycle_msgs.msg import Transition

    # no bond with a lifecycle manager: these transitions are the manager
    node = LifecycleNode(parameters=[*parameters, {"use_lifecycle_manager": False}],
                         namespace="", **kwargs)
    configure = EmitEvent(event=ChangeState(lifecycle_node_matcher=matches_action(node),
                                            transition_id=Transition.TRANSITION_CONFIGURE))
    activate = RegisterEventHandler(OnStateTransition(
        target_lifecycle_node=node, start_state="configuring", goal_state="inactive",
        entities=[
            LogInfo(msg="slam_toolbox configured; activating it"),
            EmitEvent(event=ChangeState(lifecycle_node_matcher=matches_action(node),
                                        transition_id=Transition.TRANSITION_ACTIVATE)),
        ]))
    return [node, configure, activate]
