"""The same node on rclpy, for machines with a ROS 2 installation (imported lazily).

A thin transport over :class:`~sentinel_slam.apps.live.NodeCore`: raw (serialised) subscriptions
feed it the very CDR bytes the DDS node gets, and it publishes the bytes NodeCore produces, so
both transports make identical decisions with identical code. Parameters come from the node's
ROS parameters (``ros2 run ... --ros-args --params-file params.yaml`` or a launch file, the same
file ``sentinel live --params`` reads), or from a ``params_file`` parameter naming such a file.
The reference map is ``--map`` on the command line, or a ``map`` parameter under ``ros2 run``
(a map_server YAML file, or an OccupancyGrid topic subscribed transient local); which inputs
are subscribed, with which QoS, is decided by the same functions as for the DDS node.

Every message package the node needs is loaded before anything starts; a missing one (tf2_msgs
is not on PyPI, a minimal ROS install may lack another) is one line naming it and how to get
it. /tf_static and /tf (tf2_msgs) are subscribed only when something reads them.

Time. ``use_sim_time`` (the ROS parameter every node has) sets ``live.use_sim_time``: the
watchdog follows /clock, and a clock jump resets the node as on the DDS transport.

The tests run this node on real rclpy (ROS 2 Jazzy from PyPI, rmw_fastrtps_cpp) against real
rclpy publishers and subscribers; stand-in modules cover the glue where rclpy cannot be
installed.
"""

from __future__ import annotations

import importlib
import sys
from typing import Any

from ..errors import ParameterError, TransportError
from ..params import NODE_NAME, Params, load_params, params_from_dict
from ..transport import qos as Q
from .live import NodeCore
from .live_endpoints import INPUTS, input_qos, node_outputs, output_qos, subscribed_inputs
from .live_map import resolve_map

__all__ = ["SentinelRclpyNode", "main", "params_from_ros", "run"]

_IGNORED = {"use_sim_time", "params_file", "map", "start_type_description_service"}


def params_from_ros(flat: dict[str, Any]) -> Params:
    """Params from ROS parameters as rclpy holds them (dotted names, e.g. ``topics.scan``)."""
    nested: dict[str, Any] = {}
    for name, value in flat.items():
        if name in _IGNORED or name.startswith("qos_overrides."):
            continue
        node = nested
        parts = name.split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ParameterError(f"parameter '{name}' conflicts with a scalar parameter")
        node[parts[-1]] = list(value) if isinstance(value, tuple) else value
    return params_from_dict(nested)


def _msg_class(msgtype: str) -> Any:
    """The rclpy message class of `msgtype`, its type support loaded; a missing package is a
    TransportError naming it (what the CLI prints as one line, exit 2)."""
    pkg, _kind, name = msgtype.split("/")
    try:
        cls = getattr(importlib.import_module(f"{pkg}.msg"), name)
        load = getattr(type(cls), "__import_type_support__", None)
        if load is not None:
            load()  # raises when the package's libraries are not on the library path
    except Exception as exc:  # ImportError, rclpy's UnsupportedTypeSupport
        if isinstance(exc, ImportError) or type(exc).__name__ == "UnsupportedTypeSupport":
            raise TransportError(_missing_package(pkg, exc)) from None
        raise
    return cls


def _missing_package(pkg: str, exc: Exception) -> str:
    why = "not installed" if isinstance(exc, ImportError) else "found without its libraries"
    deb = pkg.replace("_", "-")
    return (f"ROS 2 message package {pkg} {why} ({type(exc).__name__}): install it with the "
            f"ROS 2 it belongs to (apt install ros-$ROS_DISTRO-{deb}, then source "
            f"/opt/ros/$ROS_DISTRO/setup.bash); PyPI's ROS wheels lack {pkg}, see "
            f"docs/live.md for building it from the rosidl wheels")


def _rclpy_qos(profile: Q.QosProfile) -> Any:
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=profile.depth,
        reliability=ReliabilityPolicy.RELIABLE if profile.reliability == Q.RELIABLE
        else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if profile.durability == Q.TRANSIENT_LOCAL
        else DurabilityPolicy.VOLATILE,
    )


def _event_module() -> Any:
    try:  # Iron and later
        return importlib.import_module("rclpy.event_handler")
    except ImportError:  # Humble
        return importlib.import_module("rclpy.qos_event")


class SentinelRclpyNode:
    """NodeCore behind rclpy publishers and raw subscriptions."""

    def __init__(self, params: Params | None = None, ref_map: Any = None,
                 map_topic: str | None = None) -> None:
        from rclpy.node import Node

        self.node = Node(NODE_NAME, automatically_declare_parameters_from_overrides=True)
        log = self.node.get_logger()
        flat = {n: p.value for n, p in self.node.get_parameters_by_prefix("").items()}
        if params is None:
            path = flat.get("params_file")
            params = load_params(path) if path else params_from_ros(flat)
            if ref_map is None and map_topic is None:
                ref_map, map_topic = resolve_map(str(flat.get("map") or ""))
        if flat.get("use_sim_time"):
            params = params.with_values({"live.use_sim_time": True})
        self.params = params
        self.core = NodeCore(params, self._publish, log=log.info, ref_map=ref_map,
                             map_topic=map_topic)
        ev = _event_module()
        self.publishers = {}
        outputs = node_outputs(self.core)
        inputs = subscribed_inputs(self.core)
        # every package first: a missing one stops the node before any endpoint exists
        for msgtype in {*(t for _topic, t in outputs.values()), *(INPUTS[k] for k in inputs)}:
            _msg_class(msgtype)
        for key, (topic, msgtype) in outputs.items():
            cb = ev.PublisherEventCallbacks(incompatible_qos=self._incompatible(topic, "writer"))
            self.publishers[key] = self.node.create_publisher(
                _msg_class(msgtype), topic, _rclpy_qos(output_qos(key)), event_callbacks=cb)
        self.subscriptions = {}
        for key in inputs:
            topic = self.core.topics[key]
            cb = ev.SubscriptionEventCallbacks(
                incompatible_qos=self._incompatible(topic, "reader"))
            self.subscriptions[key] = self.node.create_subscription(
                _msg_class(INPUTS[key]), topic, self._handler(key), _rclpy_qos(input_qos(key)),
                event_callbacks=cb, raw=True)
        self._counts = dict.fromkeys(self.subscriptions, 0)
        self._window = self.core.window_snapshot()
        self.node.create_timer(0.05, self._tick)
        self.node.create_timer(params.live.status_period_s, self._status)

    def _handler(self, key: str):
        return lambda data: self.core.handle(key, data)

    def _incompatible(self, topic: str, role: str):
        def cb(info: Any) -> None:
            kind = getattr(info, "last_policy_kind", None)
            name = getattr(kind, "name", str(kind)).lower()
            self.core.on_problem(f"qos {role} {topic}", f"incompatible QoS on {topic}: {name}")
        return cb

    def _publish(self, key: str, payload: bytes | memoryview) -> None:
        self.publishers[key].publish(bytes(payload))  # rclpy publishes serialised bytes as is

    def _tick(self) -> None:
        for key in self.subscriptions:
            topic = self.core.topics[key]
            n = self.node.count_publishers(topic)
            if n != self._counts[key]:
                peer = "matched" if n > self._counts[key] else "left"
                self._counts[key] = n
                self.core.on_publishers(key, n)
                self.core.log(f"publisher on {topic} {peer} ({n} now)")
        self.core.tick()

    def _status(self) -> None:
        self.core.log(self.core.status_line(self._window, self.params.live.status_period_s))
        self._window = self.core.window_snapshot()

    def destroy(self) -> None:
        self.node.destroy_node()


def run(params: Params | None = None, args: list[str] | None = None, *, ref_map: Any = None,
        map_topic: str | None = None) -> int:
    """Spin the node until Ctrl-C / SIGTERM (rclpy installs its own signal handlers)."""
    try:
        import rclpy
    except ImportError:
        raise TransportError(
            "rclpy is not importable: source a ROS 2 installation first, or run "
            "`sentinel live` (Cyclone DDS, no ROS needed)"
        ) from None
    try:
        rclpy.init(args=args)
    except Exception as exc:  # rclpy's RCLError: a malformed --ros-args, an unusable middleware
        raise TransportError(f"rclpy could not start: {' '.join(str(exc).split())}") from None
    try:
        node = SentinelRclpyNode(params, ref_map=ref_map, map_topic=map_topic)
    except BaseException:
        if rclpy.ok():
            rclpy.shutdown()
        raise
    try:
        rclpy.spin(node.node)
    except KeyboardInterrupt:
        pass
    except Exception as exc:
        # rclpy's SIGTERM path; or, as rclpy shuts its context down on SIGTERM, a callback
        # the executor had already taken (the graph poll) finding the context invalid
        if type(exc).__name__ != "ExternalShutdownException" and node.node.context.ok():
            raise
    finally:
        node.core.log("stopping: " + node.core.status_line())
        node.destroy()
        if rclpy.ok():
            rclpy.shutdown()
    return 0


def main(argv: list[str] | None = None) -> int:
    """Console entry point of the colcon package (``ros2 run sentinel_slam_ros sentinel``)."""
    return run(None, sys.argv if argv is None else argv)


if __name__ == "__main__":
    sys.exit(main())
