"""The online node: SENTINEL's Engine between the LiDAR driver and slam_toolbox.

Two layers, so the Cyclone DDS node and the rclpy node share every decision:

- :class:`NodeCore` (here) is transport-agnostic. It takes CDR payloads (the bytes on the
  wire) of /scan, the depth image, CameraInfo, /tf_static, /tf and the map topic, drives the
  :class:`~sentinel_slam.core.Engine` in streaming mode, and hands every output payload
  (/scan_adapted, the three Float32 scores, /diagnostics, /sentinel/beams: the messages
  `sentinel score` writes, :mod:`sentinel_slam.ros.verdict_messages`) to a
  ``publish(key, payload)`` sink. Its topics and QoS are in :mod:`.live_endpoints`, its input
  bounds in :mod:`.live_guard`, its counters, link health and status line in
  :mod:`.live_status`.
- :class:`~.live_dds.LiveNode` is the Cyclone DDS transport: readers and writers with ROS 2's
  names and QoS (:mod:`sentinel_slam.transport.qos`), one wait loop, graph events, signals, the
  periodic status line. :mod:`.rclpy_node` is the same on rclpy.

Time. The watchdog runs on the wall clock, in the scans' stamp domain: the engine's "now" is
the stamp of the last scan plus the (monotonic) time elapsed since it arrived. With a driver
that stamps with host time this is the wall clock less the transport latency; with a replayed
bag (stamps kept from the recording, possibly hours old) or a robot whose clock is not the
node's, the watchdog still fires exactly `timeout_s` of real time after the last scan arrived.

Order. Samples taken in one wake-up are fed in the order their writers published them (DDS
source timestamps), which for a replayed bag is the bag's order: the live engine then sees
what the offline scorer sees, except for samples a best-effort link drops (counted).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import Any

from ..core import Driver, Engine
from ..core.detectors import REGISTRY
from ..errors import ConfigError, MapError
from ..params import Params
from ..ros import messages as M
from ..ros.map_aware import MapAware
from ..ros.maps import grid_from_msg
from ..ros.odom_feed import OdomFeed
from ..ros.session_layer import SessionLayer
from ..ros.stream import Stream
from ..ros.verdict_messages import VerdictMessages, reflections_payload
from ..transport.dds_codec import DecodeError, decode, pad4
from ..types import CameraModel, Scan, Transform, Verdict, VerdictKind
from .findings import Findings
from .live_clock import CLOCK_TOPIC, JumpWatch, message_stamp_ns
from .live_endpoints import (
    INPUTS,
    OUTPUTS,
    input_qos,
    output_qos,
    outputs_for,
    resolve_domain_id,
    subscribed_inputs,
)
from .live_guard import input_problem, payload_problem
from .live_status import LinkHealth, NodeStats, status_line, window_snapshot

__all__ = [
    "INPUTS",
    "OUTPUTS",
    "NodeCore",
    "NodeStats",
    "input_qos",
    "log_stderr",
    "output_qos",
    "outputs_for",
    "resolve_domain_id",
    "subscribed_inputs",
]

# A scan stamped this far ahead of the watchdog's wall-clock "now" is a clock jump, not a late
# scan (transport jitter is milliseconds).
_JUMP_TOLERANCE_NS = 250_000_000
_TAKEN_MAX = 1024  # scans taken and not yet scored (each waits at most deskew.max_wait_s)


def log_stderr(line: str) -> None:
    print(f"sentinel live: {line}", file=sys.stderr, flush=True)


def _prepare_map(grid: Any) -> None:
    """Everything the map detector computes once per map (its walls, nearest-wall grid and
    the compiled cast's index, all cached on the map): run on the map worker thread."""
    from ..core.map_kernels import index_map

    index_map(grid.to_segment_map())


class NodeCore:
    """Engine + TF + camera bookkeeping, payloads in and out (see module docstring).

    `publish(key, payload)` receives outputs keyed as in :data:`OUTPUTS`. `log(line)` receives
    human-readable events (stderr in the CLI). `mono_ns` is the monotonic clock the watchdog
    uses; `wall_ns` stamps diagnostics that belong to no scan.

    The map detector runs with `ref_map` (a GridMap, e.g. from a map_server YAML file) or
    `map_topic` (an OccupancyGrid topic: each map received replaces the one in use once it is
    prepared, see :mod:`.live_map`; `background_maps` False prepares it in :meth:`handle`).
    Everything decoded goes to one :class:`~sentinel_slam.ros.stream.Stream`, which owns the
    engine, the transform buffer and the pose, map and session feeds, as bag scoring's does.
    """

    def __init__(
        self,
        params: Params,
        publish: Callable[[str, bytes | memoryview], Any],
        log: Callable[[str], None] = log_stderr,
        mono_ns: Callable[[], int] = time.monotonic_ns,
        wall_ns: Callable[[], int] = time.time_ns,
        ref_map: Any = None,
        map_topic: str | None = None,
        background_maps: bool = True,
    ) -> None:
        if ref_map is not None and map_topic is not None:
            raise ConfigError("give the node a map file or a map topic, not both")
        self.params = params
        self.publish = publish
        self.log = log
        self.mono_ns = mono_ns
        self.wall_ns = wall_ns
        self.stats = NodeStats()
        self.findings = Findings(params)  # what the detectors found, why scans were not passed
        self.topics = {k: getattr(params.topics, k) for k in (*INPUTS, *OUTPUTS)
                       if k not in ("map", "clock")}
        self.topics["map"] = map_topic or ""
        self.topics["clock"] = CLOCK_TOPIC
        self.sim_time = bool(params.live.use_sim_time)
        self._sim_now_ns: int | None = None  # the newest /clock (with sim_time)
        self._jumps = JumpWatch(params.live.time_jump_s)
        self.use_camera = bool(params.topics.depth) and params.cross_modal.enabled
        self.profile = params.profile_label  # named in every diagnostic and status line
        self._last_stamp_ns: int | None = None
        self._taken_ns: dict[int, int] = {}  # scan id -> when it was taken (perf_counter ns)
        self._handle_ns = 0  # when the payload being handled was taken (perf_counter ns)
        self._last_arrival_ns: int | None = None
        self.last_verdict: Verdict | None = None
        self.health = LinkHealth(self, mono_ns())
        self._warned_camera = False
        self._transport_ns: int | None = None
        self.maps = None  # the map topic's inbox
        self.beams_valid = self.beams_masked = 0
        # the last result of each enabled detector that declares a status text (its part
        # of the status line: localizability's)
        self.status_texts = {e.name: e.cls.status_text for e in REGISTRY.values()
                             if hasattr(e.cls, "status_text") and e.enabled(params)}
        self.last_results: dict[str, Any] = {}
        self._map_failures = 0
        if map_topic:
            from .live_map import MapInbox

            self.maps = MapInbox(_prepare_map, background=background_maps)
        # the engine and everything that holds time-ordered state for it: a clock jump
        # starts it again (reset_time)
        self.stream = Stream(params, ref_map=ref_map, map_topic=map_topic or None,
                             tf_configures=True, log=log)
        self.publishes_reflections = self.stream.publishes_reflections
        # per-beam masks exist whenever a detector runs: /sentinel/beams and the mask totals
        self.publishes_beams = bool(self.engine.detectors) and (
            self.aware is not None or self.engine.detecting)
        self.outputs = VerdictMessages(params, beams=self.publishes_beams)

    # the stream's parts, read by the status line and the tests
    @property
    def engine(self) -> Engine:
        return self.stream.engine

    @property
    def driver(self) -> Driver:
        return self.stream.driver

    @property
    def aware(self) -> MapAware | None:
        return self.stream.aware

    @property
    def odom(self) -> OdomFeed | None:
        return self.stream.odom

    @property
    def session(self) -> SessionLayer | None:
        return self.stream.session

    # ------------------------------------------------------------------ inputs

    def handle(self, key: str, payload: bytes | memoryview, source_ns: int | None = None
               ) -> None:
        """One received payload for input `key` (see :data:`INPUTS`). `source_ns`, the
        writer's DDS source timestamp (wall clock) when the transport knows it, gives the
        ``transport_us`` diagnostic: how long the scan took to reach the node."""
        t0 = self._handle_ns = time.perf_counter_ns()
        self.stats.received[key] += 1
        live = self.params.live
        problem = payload_problem(key, payload, live)
        if problem:
            self._drop(key, *problem)
            return
        try:
            msg = decode(payload, INPUTS[key])
        except DecodeError as exc:
            self.stats.malformed[key] += 1
            self._drop(key, "malformed message", str(exc))
            return
        problem = input_problem(key, msg, live)
        if problem:
            self._drop(key, *problem)
            return
        self._watch_clock(key, msg)
        if key == "scan":
            self._transport_ns = None if source_ns is None else self.wall_ns() - source_ns
            self._on_scan(msg, t0)
        elif key == "depth":
            self._on_depth(msg)
        elif key == "camera_info":
            self._on_camera_info(msg)
        elif key == "tf_static":
            self._on_tf_static(msg)
        elif key == "tf":
            self._on_tf(msg)
        elif key == "map":
            self._on_map(msg)

    def _watch_clock(self, key: str, msg: Any) -> None:
        """Follow /clock (sim time) and reset on a clock jump (see :mod:`.live_clock`)."""
        stamp = message_stamp_ns(key, msg)
        back_ns = self._jumps.check(key, stamp)
        if back_ns:
            assert stamp is not None
            self.reset_time(f"{self.topics[key]} jumped back {back_ns * 1e-9:.1f} s")
            self._jumps.restart(key, stamp)
        if key == "clock" and stamp is not None:
            self._sim_now_ns = stamp

    def reset_time(self, why: str) -> None:
        """Start again in time as tf2 does on a clock jump: a new engine (detector windows,
        gate, hold), an empty TF buffer but the static transforms, the watchdog unarmed until
        the next scan. The camera model and the map in use are kept; counters go on."""
        self.stats.clock_jumps += 1
        self._emit(self.stream.flush(), None)  # the scans waiting for odometry, in old time
        # a clock jump rebuilds the session map too: its keyframes' order and poses are lost
        self.stream = self.stream.restarted()
        self._last_stamp_ns = self._last_arrival_ns = None
        self._sim_now_ns = None
        self.log(f"clock jump: {why}; TF buffer, detector windows and watchdog reset "
                 f"(a looping replay, a simulator reset or a clock set on the robot)")

    @property
    def wants_tf_static(self) -> bool:
        """Whether /tf_static is read: the camera's extrinsic, or the mount and chain of a pose
        from /tf (the LiDAR's mount is used only to place such poses). A LiDAR-only node whose
        detectors need no pose reads no transform at all."""
        return self.use_camera or self.wants_tf

    @property
    def wants_tf(self) -> bool:
        """Whether an enabled detector needs dynamic /tf (the map's or the odom pose)."""
        return self.stream.wants_tf

    def _on_tf(self, msg: Any) -> None:
        if self.wants_tf:
            self.stream.on_tf(M.tfmsg_to_transforms(msg))
            released = self.stream.take_released()  # scans that waited for this odometry
            if released:
                self._emit(released, None)
                self._publish_reflections()

    def _on_map(self, msg: Any) -> None:
        if self.maps is None:
            return
        try:
            grid = grid_from_msg(msg)
        except MapError as exc:
            self._drop("map", "malformed map", str(exc))
            return
        if self.maps.offer(grid):
            self.log(f"map {grid.width}x{grid.height} cells of {grid.resolution_m:g} m in "
                     f"{grid.frame} on {self.topics['map']}: preparing it (the previous map, "
                     f"if any, is used meanwhile)")
        self._take_map()

    def _take_map(self) -> None:
        """Install the newest prepared map (the worker's result) before a scan or a tick."""
        inbox = self.maps
        if inbox is None:
            return
        if inbox.failed != self._map_failures:
            self._map_failures = inbox.failed
            self._drop("map", "unusable map", inbox.last_error)
        grid = inbox.take()
        if grid is None:
            return
        assert self.aware is not None
        first = self.aware.grid is None
        self.stream.on_map(grid)
        self.log(f"map {grid.width}x{grid.height} in use"
                 f"{'' if first else ', replacing the previous one'}")

    def _drop(self, key: str, kind: str, detail: str) -> None:
        """Count a dropped input; the first of each kind is logged, the rest are counted (the
        status line shows the totals)."""
        d = self.stats.dropped
        d[kind] = d.get(kind, 0) + 1
        if d[kind] == 1:
            self.log(f"dropped {kind} on {self.topics[key]}: {detail} (further ones are "
                     f"counted in the status line)")

    def _on_scan(self, msg: Any, t0_ns: int) -> None:
        self._take_map()
        scan = M.msg_to_scan(msg)
        arrival = self.mono_ns()
        self._skip_catch_up(scan, arrival)
        # a scan that waits for the odometry after its sweep comes out with a later message:
        # its processing is timed from that message's take, the wait from its own take
        if len(self._taken_ns) > _TAKEN_MAX:
            self._taken_ns.clear()  # only scans never scored could fill it
        self._taken_ns[id(scan)] = t0_ns
        verdicts = self.stream.on_scan(scan)  # the map note in its reason, the session fed
        self._last_stamp_ns = scan.stamp_ns
        self._last_arrival_ns = arrival
        self._emit(verdicts, None)
        self._publish_reflections()

    def _publish_reflections(self) -> None:
        """The session map's grid, when the scans just scored changed it."""
        grid = self.stream.take_reflections()
        if grid is not None:
            self.publish("reflections", pad4(reflections_payload(grid)))
            st = self.stats.published
            st["reflections"] = st.get("reflections", 0) + 1

    def _skip_catch_up(self, scan: Scan, arrival_ns: int) -> None:
        """Drop the watchdog ticks a forward jump of the scan clock would emit at once.

        Offline, a scan stamped S after a gap first emits the ticks due in the gap. Live, those
        ticks were already emitted on the wall clock while the gap lasted; if S runs further
        ahead than the real time elapsed (a replay resumed later in the bag, a restamped
        replay, a driver restarted with another clock), the remaining "ticks" never happened.
        Re-arming the watchdog at S (what the scan is about to do anyway) skips them without
        enumerating them (a clock jump of a year would be 3e8 ticks).
        """
        stamp = int(scan.stamp_ns)
        now = self.engine_now_ns(arrival_ns)
        due = self.engine.next_tick_ns
        if now is None or due is None or due >= stamp:
            return
        if stamp - now <= _JUMP_TOLERANCE_NS:
            return  # ordinary lateness: the engine emits the few ticks due before the scan
        # the scans waiting for odometry are from before the jump: scored now, not after it
        self._emit(self.stream.flush(), None)
        self._emit(self.stream.clock(now), None)
        skipped = self.stream.skip_ticks(scan)
        if skipped:
            self.log(f"scan stamps jumped {(stamp - now) * 1e-9:.1f} s ahead of the time "
                     f"elapsed; {skipped} catch-up timeout verdicts not emitted")

    def _on_depth(self, msg: Any) -> None:
        if not self.use_camera:
            return
        frame = M.msg_to_depth(msg)
        if self.extrinsic is None and not self._warned_camera and self.stats.received["depth"] > 30:
            self._warned_camera = True
            self.log(f"depth frames arrive on {self.topics['depth']} but the camera is not "
                     f"configured yet ({self._camera_missing()}); R = R_geo meanwhile")
        self.stream.on_depth(frame)

    def _on_camera_info(self, msg: Any) -> None:
        if self.use_camera:
            self.stream.on_camera(M.msg_to_camera(msg))

    def _on_tf_static(self, msg: Any) -> None:
        # kept by the stream across a clock jump; the driver re-resolves the chains
        self.stream.on_tf(M.tfmsg_to_transforms(msg), static=True)

    # ------------------------------------------------------------------ camera / extrinsic

    @property
    def camera(self) -> CameraModel | None:
        return self.driver.camera

    @property
    def extrinsic(self) -> Transform | None:
        return self.driver.extrinsic

    @property
    def extrinsic_source(self) -> str:
        return self.driver.extrinsic_source

    @property
    def laser_frame(self) -> str:
        return self.driver.laser_frame

    def _camera_missing(self) -> str:
        if self.camera is None:
            return f"no CameraInfo on {self.topics['camera_info']}"
        if not self.laser_frame:
            return "laser frame unknown until the first scan"
        return (f"no {self.driver.camera_frame} <- {self.laser_frame} chain on "
                f"{self.topics['tf_static']}")

    # ------------------------------------------------------------------ clock / events

    def engine_now_ns(self, mono_now_ns: int | None = None) -> int | None:
        """The watchdog's "now" in the scan stamp domain (None before the first scan): with
        sim time the newest /clock, else the last stamp plus the time elapsed since."""
        if self._last_stamp_ns is None or self._last_arrival_ns is None:
            return None
        if self.sim_time:
            return self._sim_now_ns
        now = self.mono_ns() if mono_now_ns is None else mono_now_ns
        return self._last_stamp_ns + max(0, now - self._last_arrival_ns)

    def tick(self) -> None:
        """Call often (>= 10 Hz): emits due watchdog verdicts and, before the first scan, the
        periodic "no publisher" diagnostics."""
        self._take_map()
        now = self.mono_ns()
        engine_now = self.engine_now_ns(now)
        if engine_now is not None:
            self._emit(self.stream.clock(engine_now), None)
        elif self._last_stamp_ns is None:
            self.health.idle(now)
        self.health.check(now)

    def on_publishers(self, key: str, count: int) -> None:
        """The number of matched publishers of input `key` changed."""
        self.health.on_publishers(key, count)

    def on_problem(self, key: str, text: str) -> None:
        """A transport problem (incompatible QoS, lost samples): stderr and /diagnostics."""
        self.health.on_problem(key, text)

    def clear_problem(self, key: str) -> None:
        self.health.clear_problem(key)

    # ------------------------------------------------------------------ outputs

    def _emit(self, verdicts: list[Verdict], t0_ns: int | None) -> None:
        pub = self.publish
        st = self.stats
        published = st.published
        for v in verdicts:
            t0 = t0_ns
            if v.kind is VerdictKind.SCAN and t0 is None:
                t0 = self._taken_ns.pop(id(v.scan), None)
            extra = self._live_values(v, t0)
            for key, payload in self.outputs.payloads(v, frame=self.laser_frame, extra=extra):
                pub(key, pad4(payload))
                published[key] = published.get(key, 0) + 1
            if self.publishes_beams and v.kind is VerdictKind.SCAN:
                self.beams_valid += v.n_valid
                self.beams_masked += v.n_masked
            for name in self.status_texts:
                res = v.detection.get(name) if v.detection else None
                if res is not None:
                    self.last_results[name] = res
            st.verdicts += 1
            st.timeouts += v.kind is VerdictKind.WATCHDOG
            st.gate[v.gate.value] += 1
            self.findings.add(v)
            self.last_verdict = v

    def _live_values(self, v: Verdict, t0_ns: int | None) -> Callable[[], list[tuple[str, str]]]:
        """The diagnostics key-values only the node has, after those `sentinel score` writes
        too: its drop accounting and, for a scan, the time from taking it to writing its
        /scan_adapted (called just after that) and from its publisher to the node."""
        st = self.stats

        def values() -> list[tuple[str, str]]:
            proc_ns = wait_ns = None
            if t0_ns is not None and v.kind is VerdictKind.SCAN:
                start = max(t0_ns, self._handle_ns)
                proc_ns = time.perf_counter_ns() - start
                wait_ns = start - t0_ns
                st.proc_ns.append(proc_ns)
                st.wait_ns.append(wait_ns)
            extra = [
                ("scans_received", str(st.received["scan"])),
                ("depth_received", str(st.received["depth"])),
            ]
            if proc_ns is not None:
                extra.append(("proc_us", f"{proc_ns / 1000:.1f}"))
                extra.append(("wait_us", f"{wait_ns / 1000:.1f}"))
                if self._transport_ns is not None:
                    extra.append(("transport_us", f"{self._transport_ns / 1000:.1f}"))
            return extra

        return values

    # ------------------------------------------------------------------ status

    def status_line(self, window: dict[str, int] | None = None, period_s: float = 0.0) -> str:
        """One line: input rates, gate shares over the window, last R, processing time (see
        :func:`.live_status.status_line`)."""
        return status_line(self, window, period_s)

    def window_snapshot(self) -> dict[str, int]:
        return window_snapshot(self.stats)
