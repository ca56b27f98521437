"""The online node: SENTINEL's Engine between the LiDAR driver and slam_toolbox.

Two layers, so the Cyclone DDS node and the rclpy node share every decision:

- :class:`NodeCore` is transport-agnostic. It takes CDR payloads (the bytes on the wire) of
  /scan, the depth image, CameraInfo, /tf_static, /tf and the map topic, drives the
  :class:`~sentinel_slam.core.Engine` in streaming mode, and hands every output payload
  (/scan_adapted, the three Float32 scores, /diagnostics) to a ``publish(key, payload)`` sink.
- :class:`LiveNode` is the Cyclone DDS transport: readers and writers with ROS 2's names and
  QoS (:mod:`.qos`), one wait loop, graph events, signals, the periodic status line.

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

import dataclasses
import gc
import math
import os
import signal
import struct
import sys
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..core import CameraEvent, ClockEvent, DepthEvent, Driver, Engine, ScanEvent, TransformEvent
from ..core.detectors.localizability import result_of
from ..errors import ConfigError, MapError, TransportError
from ..params import Params, running_maskers
from ..ros import messages as M
from ..ros.beams import BEAMS_TOPIC
from ..ros.maps import OCCUPANCY_GRID, grid_from_msg
from ..ros.odom_feed import OdomFeed, wants_odometry
from ..ros.reflections_topic import REFLECTIONS_TOPIC
from ..ros.tf import TfTree
from ..ros.verdict_messages import VerdictMessages, reflections_payload
from ..transport import qos as Q
from ..transport.dds_codec import DecodeError, decode, encode, pad4
from ..types import CameraModel, GateState, Scan, Transform, Verdict, VerdictKind
from .findings import Findings, cause_lines, short_status
from .live_clock import CLOCK_TOPIC, JumpWatch, message_stamp_ns
from .session_layer import SessionLayer

__all__ = [
    "INPUTS",
    "OUTPUTS",
    "LiveNode",
    "NodeCore",
    "NodeStats",
    "input_qos",
    "output_qos",
    "outputs_for",
    "resolve_domain_id",
    "subscribed_inputs",
]

# Topic keys (names are in params.topics) -> message type.
INPUTS: dict[str, str] = {
    "scan": M.MSGTYPES["scan"],
    "depth": M.MSGTYPES["image"],
    "camera_info": M.MSGTYPES["camera_info"],
    "tf_static": M.MSGTYPES["tf"],
    # dynamic TF: subscribed when a detector needs a pose (the map detector's map -> ... ->
    # laser, the map-less detectors' odom -> base_link)
    "tf": M.MSGTYPES["tf"],
    # an OccupancyGrid topic (`--map /map`): its name comes from the command line
    "map": OCCUPANCY_GRID,
    # the simulated clock, subscribed with live.use_sim_time
    "clock": M.MSGTYPES["clock"],
}
OUTPUTS: dict[str, str] = {
    "scan_adapted": M.MSGTYPES["scan"],
    "r_geo": M.MSGTYPES["float32"],
    "r_cross": M.MSGTYPES["float32"],
    "reliability": M.MSGTYPES["float32"],
    "diagnostics": M.MSGTYPES["diagnostics"],
    "localizability": M.MSGTYPES["float32"],
}
# Outputs that exist only when their detector is enabled.
_OPTIONAL_OUTPUTS = {"localizability": lambda p: p.detection.localizability.enabled}


def outputs_for(params: Params) -> dict[str, str]:
    """The outputs a node with `params` publishes (key -> message type)."""
    return {k: t for k, t in OUTPUTS.items()
            if k not in _OPTIONAL_OUTPUTS or _OPTIONAL_OUTPUTS[k](params)}


# Full cyclic-GC passes are scheduled by the node loop (LiveNode.run): this gen2 threshold
# never triggers one on its own; one pass every _FULL_GC_PERIOD_S keeps reference cycles
# collected, the first after _WARMUP_FULL_GC_S of running.
_NO_AUTO_FULL_GC = 1_000_000_000
_FULL_GC_PERIOD_S = 5.0
_WARMUP_FULL_GC_S = 3.0

# A scan stamped this far ahead of the watchdog's wall-clock "now" is a clock jump, not a late
# scan (transport jitter is milliseconds).
_JUMP_TOLERANCE_NS = 250_000_000
# /tf_static messages replayed into the fresh TF buffer after a clock jump (one per broadcaster
# is what matters; a bound keeps a chatty one from growing the list without end)
_KEPT_STATIC_MESSAGES = 256


def input_qos(key: str) -> Q.QosProfile:
    """Subscriber QoS per input (see :mod:`.qos` for why)."""
    if key == "tf_static":
        return Q.TF_STATIC_SUB
    if key == "map":
        return Q.MAP  # transient local: the map published before the node started arrives
    return Q.SENSOR_DATA  # best effort matches both best-effort and reliable drivers


def subscribed_inputs(core: NodeCore) -> list[str]:
    """The inputs a node subscribes to (both transports): the camera's only when cross-modal
    scoring is on, /tf only when a detector needs a pose, /tf_static only when something reads
    it (the camera's extrinsic, a pose's chain), the map topic only when given,
    /clock only with live.use_sim_time."""
    out = []
    for key in INPUTS:
        if key in ("depth", "camera_info") and not core.use_camera:
            continue
        if key == "clock" and not core.sim_time:
            continue
        if (key == "tf" and not core.wants_tf) or (key == "map" and core.maps is None):
            continue
        if key == "tf_static" and not core.wants_tf_static:
            continue
        out.append(key)
    return out


def output_qos(key: str) -> Q.QosProfile:
    if key == "reflections":
        return Q.MAP  # latched like a map: a costmap started later still gets the last one
    return Q.OUTPUT_SCAN if key == "scan_adapted" else Q.DEFAULT


def resolve_domain_id(cli_value: int | None, params: Params) -> int:
    """--domain-id, else ROS_DOMAIN_ID (as ROS nodes use it), else `live.domain_id`."""
    if cli_value is not None:
        return int(cli_value)
    env = os.environ.get("ROS_DOMAIN_ID", "").strip()
    if env:
        try:
            return int(env)
        except ValueError:
            raise ConfigError(f"ROS_DOMAIN_ID must be an integer, got {env!r}") from None
    return int(params.live.domain_id)


def _log_stderr(line: str) -> None:
    print(f"sentinel live: {line}", file=sys.stderr, flush=True)


@dataclass
class NodeStats:
    """Counters of one node run (what the status line and the final summary report)."""

    received: dict[str, int] = field(default_factory=lambda: dict.fromkeys(INPUTS, 0))
    malformed: dict[str, int] = field(default_factory=lambda: dict.fromkeys(INPUTS, 0))
    # Dropped inputs per kind (malformed CDR, oversized, too many beams, ...), all topics.
    dropped: dict[str, int] = field(default_factory=dict)
    published: dict[str, int] = field(default_factory=lambda: dict.fromkeys(OUTPUTS, 0))
    verdicts: int = 0
    timeouts: int = 0
    clock_jumps: int = 0
    gate: dict[str, int] = field(default_factory=lambda: {s.value: 0 for s in GateState})
    proc_ns: deque[int] = field(default_factory=lambda: deque(maxlen=2000))

    def proc_percentiles_ms(self) -> tuple[float, float]:
        if not self.proc_ns:
            return math.nan, math.nan
        a = np.fromiter(self.proc_ns, dtype=np.float64) * 1e-6
        return float(np.percentile(a, 50)), float(np.percentile(a, 99))


def _too_many_transforms(n: int, live: Any) -> tuple[str, str]:
    return ("tf message with too many transforms",
            f"{n} > live.max_transforms {live.max_transforms}")


def _payload_problem(key: str, payload: bytes | memoryview, live: Any) -> tuple[str, str] | None:
    """Bounds checked on the raw bytes, before decoding: size, and the transform count of a
    TFMessage (its first field; decoding a sequence of structs costs Python time per element,
    seconds for 10^5 of them)."""
    size = len(payload)
    if size > live.max_message_bytes:
        return ("oversized message",
                f"{size} bytes > live.max_message_bytes {live.max_message_bytes}")
    tf = key in ("tf_static", "tf")
    if tf and size >= 8 and bytes(payload[:2]) in (b"\x00\x00", b"\x00\x01"):
        (n,) = struct.unpack_from("<I" if payload[1] == 1 else ">I", payload, 4)
        if n > live.max_transforms:
            return _too_many_transforms(n, live)
    return None


def _input_problem(key: str, msg: Any, live: Any) -> tuple[str, str] | None:
    """(kind, detail) when a decoded message exceeds a bound or contradicts its own header,
    else None. Checked on the zero-copy views, before anything is allocated for it."""
    if key == "scan":
        n = len(msg.ranges)
        if n > live.max_beams:
            return "scan with too many beams", f"{n} beams > live.max_beams {live.max_beams}"
    elif key == "depth":
        h, w, step = int(msg.height), int(msg.width), int(msg.step)
        if h * w > live.max_image_pixels:
            return ("oversized depth image",
                    f"{w}x{h} > live.max_image_pixels {live.max_image_pixels}")
        item = {"16UC1": 2, "mono16": 2, "32FC1": 4}.get(str(msg.encoding), 1)
        if step < w * item or len(msg.data) < h * step:
            return ("depth image whose data disagrees with its header",
                    f"{len(msg.data)} bytes for {w}x{h} {msg.encoding} with step {step}")
    elif key == "camera_info" and int(msg.width) * int(msg.height) > live.max_image_pixels:
        return ("oversized camera model", f"{msg.width}x{msg.height} > "
                f"live.max_image_pixels {live.max_image_pixels}")
    elif key in ("tf_static", "tf") and len(msg.transforms) > live.max_transforms:
        return _too_many_transforms(len(msg.transforms), live)
    return None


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
    The pose comes from /tf and /tf_static; without a map, enabled map-less detectors get the
    odom pose from the same messages (:class:`~sentinel_slam.ros.odom_feed.OdomFeed`).
    """

    def __init__(
        self,
        params: Params,
        publish: Callable[[str, bytes | memoryview], Any],
        log: Callable[[str], None] = _log_stderr,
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
        self._static_tf: list[list[tuple[int, Transform]]] = []  # kept across a clock jump
        self.use_camera = bool(params.topics.depth) and params.cross_modal.enabled
        self.profile = params.profile_label  # named in every diagnostic and status line
        self._last_stamp_ns: int | None = None
        self._last_arrival_ns: int | None = None
        self._last_verdict: Verdict | None = None
        self._started_ns = mono_ns()
        self._publishers: dict[str, int] = dict.fromkeys(INPUTS, 0)
        self._no_publisher_since_ns: int | None = self._started_ns
        self._no_publisher_warned = False
        self._idle_diag_due_ns = self._started_ns
        self._problems: dict[str, str] = {}
        self._warned_camera = False
        self._transport_ns: int | None = None
        self.maps = None  # the map topic's inbox
        self.beams_valid = self.beams_masked = 0
        self._last_loc = None  # the last scan's localizability result (when enabled)
        self._map_failures = 0
        if map_topic:
            from .live_map import MapInbox

            self.maps = MapInbox(_prepare_map, background=background_maps)
        self._build_engine(ref_map, map_topic)
        # per-beam masks exist whenever a detector runs: /sentinel/beams and the mask totals
        self.publishes_beams = bool(self.engine.detectors) and (
            self.aware is not None or self.engine.detecting)
        self.outputs = VerdictMessages(params, beams=self.publishes_beams)

    def _build_engine(self, ref_map: Any, map_topic: str | None) -> None:
        """The engine and everything that holds time-ordered state for it: the transform
        tree, the map-aware pose lookup (the map and the pose from /tf + /tf_static), the odom
        pose feed. Built at start and again after a clock jump."""
        params = self.params
        self.engine = Engine(params)
        self.tf = TfTree()
        self.driver = Driver(self.engine, transforms=self.tf, tf_source=params.topics.tf_static,
                             log=self.log)
        self.aware = None
        if ref_map is not None or map_topic:
            from ..ros.map_aware import MapAware

            self.aware = MapAware(self.engine, grid=ref_map, map_topic=map_topic or None,
                                  driver=self.driver)
        # a clock jump rebuilds the session map too: its keyframes' order and poses are lost
        self.session = SessionLayer.create(self.engine, params, map_given=self.aware is not None)
        # the map-less detectors read the odom pose from the same TF messages (with a map
        # only those that run beside it, `when_map`); so does the session map without a map
        self.odom = OdomFeed(self.session or self.engine) \
            if wants_odometry(params, with_map=self.aware is not None) \
            or (self.session is not None and self.aware is None) else None
        self.publishes_reflections = self.session is not None

    # ------------------------------------------------------------------ inputs

    def handle(self, key: str, payload: bytes | memoryview, source_ns: int | None = None
               ) -> None:
        """One received payload for input `key` (see :data:`INPUTS`). `source_ns`, the
        writer's DDS source timestamp (wall clock) when the transport knows it, gives the
        ``transport_us`` diagnostic: how long the scan took to reach the node."""
        t0 = time.perf_counter_ns()
        self.stats.received[key] += 1
        live = self.params.live
        problem = _payload_problem(key, payload, live)
        if problem:
            self._drop(key, *problem)
            return
        try:
            msg = decode(payload, INPUTS[key])
        except DecodeError as exc:
            self.stats.malformed[key] += 1
            self._drop(key, "malformed message", str(exc))
            return
        problem = _input_problem(key, msg, live)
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
        camera = self.driver.camera
        grid = self.aware.grid if self.aware is not None else None
        self._build_engine(grid, self.topics["map"] or None)
        for stamped in self._static_tf:
            self._feed_static(stamped)
        if camera is not None:
            self.driver.feed(CameraEvent(camera))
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
        return self.aware is not None or self.odom is not None

    def _on_tf(self, msg: Any) -> None:
        if not self.wants_tf:
            return
        stamped = M.tfmsg_to_transforms(msg)
        if self.aware is not None:
            self.aware.on_tf(stamped)
        if self.odom is not None:
            self.odom.on_tf(stamped)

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
        self.aware.on_map(grid)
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
        note = self.aware.before_scan(scan) if self.aware is not None else ""
        if self.odom is not None:
            self.odom.set_laser_frame(scan.frame)  # the mount is base -> the scan's frame
        verdicts = self.driver.feed(ScanEvent(scan))
        if note and verdicts:
            v = verdicts[-1]
            verdicts[-1] = dataclasses.replace(
                v, reason="; ".join(r for r in (v.reason, note) if r))
        self._last_stamp_ns = scan.stamp_ns
        self._last_arrival_ns = arrival
        self._emit(verdicts, t0_ns)
        if self.session is not None and verdicts:
            self._session_after(verdicts[-1])

    def _session_after(self, v: Verdict) -> None:
        """The scored scan joins the session map; a changed reflections grid is published."""
        self.session.after_scan(v)
        grid = self.session.take_reflections()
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
        self._emit(self.driver.feed(ClockEvent(now)), None)
        skipped = self.engine.skip_ticks(scan)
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
        self.driver.feed(DepthEvent(frame))

    def _on_camera_info(self, msg: Any) -> None:
        if self.use_camera:
            self.driver.feed(CameraEvent(M.msg_to_camera(msg)))

    def _on_tf_static(self, msg: Any) -> None:
        stamped = M.tfmsg_to_transforms(msg)
        self._static_tf.append(stamped)
        del self._static_tf[:-_KEPT_STATIC_MESSAGES]
        self._feed_static(stamped)

    def _feed_static(self, stamped: list[tuple[int, Transform]]) -> None:
        # a new broadcaster may complete or change the chain; the driver re-resolves
        transforms = tuple(tr for _stamp, tr in stamped)
        self.driver.feed(TransformEvent(transforms, static=True))
        if self.aware is not None:
            self.aware.on_tf(stamped, static=True)
        if self.odom is not None:
            self.odom.on_tf(stamped, static=True)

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
            self._emit(self.driver.feed(ClockEvent(engine_now)), None)
        elif self._last_stamp_ns is None and now >= self._idle_diag_due_ns:
            self._idle_diag_due_ns = now + 1_000_000_000
            self._publish_idle_diagnostics()
        self._check_no_publisher(now)

    def on_publishers(self, key: str, count: int) -> None:
        """The number of matched publishers of input `key` changed."""
        before = self._publishers.get(key, 0)
        self._publishers[key] = count
        if key == "scan":
            if count == 0 and before > 0:
                self._no_publisher_since_ns = self.mono_ns()
                self._no_publisher_warned = False
            elif count > 0:
                self._no_publisher_since_ns = None

    def _check_no_publisher(self, now: int) -> None:
        since = self._no_publisher_since_ns
        if since is None or self._no_publisher_warned:
            return
        waited = (now - since) * 1e-9
        if waited >= self.params.live.no_publisher_after_s:
            self._no_publisher_warned = True
            text = f"no publisher on {self.topics['scan']} after {waited:.0f} s"
            self.log(text)
            self._problems["no_publisher"] = text
            self._publish_transport(text, level=2)

    def on_problem(self, key: str, text: str) -> None:
        """A transport problem (incompatible QoS, lost samples): stderr and /diagnostics."""
        if self._problems.get(key) == text:
            return
        self._problems[key] = text
        self.log(text)
        self._publish_transport(text, level=1)

    def clear_problem(self, key: str) -> None:
        self._problems.pop(key, None)

    # ------------------------------------------------------------------ outputs

    def _emit(self, verdicts: list[Verdict], t0_ns: int | None) -> None:
        pub = self.publish
        st = self.stats
        published = st.published
        for v in verdicts:
            extra = self._live_values(v, t0_ns)
            for key, payload in self.outputs.payloads(v, frame=self.laser_frame, extra=extra):
                pub(key, pad4(payload))
                published[key] = published.get(key, 0) + 1
            if self.publishes_beams and v.kind is VerdictKind.SCAN:
                self.beams_valid += v.n_valid
                self.beams_masked += v.n_masked
            loc = result_of(v.detection)
            if loc is not None:
                self._last_loc = loc
            st.verdicts += 1
            st.timeouts += v.kind is VerdictKind.WATCHDOG
            st.gate[v.gate.value] += 1
            self.findings.add(v)
            self._last_verdict = v

    def _live_values(self, v: Verdict, t0_ns: int | None) -> Callable[[], list[tuple[str, str]]]:
        """The diagnostics key-values only the node has: its drop accounting and, for a scan,
        the time from taking it to writing its /scan_adapted (called just after that)."""
        st = self.stats

        def values() -> list[tuple[str, str]]:
            proc_ns = None
            if t0_ns is not None and v.kind is VerdictKind.SCAN:
                proc_ns = time.perf_counter_ns() - t0_ns
                st.proc_ns.append(proc_ns)
            extra = [
                ("kind", v.kind.value),
                ("n_beams", str(v.n_beams)),
                ("n_valid", str(v.n_valid)),
                ("scans_received", str(st.received["scan"])),
                ("depth_received", str(st.received["depth"])),
                ("profile", self.profile),
            ]
            if proc_ns is not None:
                extra.append(("proc_us", f"{proc_ns / 1000:.1f}"))
                if self._transport_ns is not None:
                    extra.append(("transport_us", f"{self._transport_ns / 1000:.1f}"))
            return extra

        return values

    def _diag_array(self, level: int, name: str, message: str, values: list[tuple[str, str]]
                    ) -> Any:
        T = M.TYPESTORE.types
        kv = T["diagnostic_msgs/msg/KeyValue"]
        status = T["diagnostic_msgs/msg/DiagnosticStatus"](
            level=level, name=name, message=message, hardware_id=self.laser_frame,
            values=[kv(key=k, value=v) for k, v in values],
        )
        header = T["std_msgs/msg/Header"](stamp=M.ns_to_time(self.wall_ns()),
                                          frame_id=self.laser_frame)
        return T[OUTPUTS["diagnostics"]](header=header, status=[status])

    def _publish_idle_diagnostics(self) -> None:
        n = self._publishers.get("scan", 0)
        topic = self.topics["scan"]
        message = (f"no publisher on {topic}" if n == 0 else
                   f"waiting for the first scan on {topic} ({n} publisher{'s' * (n != 1)})")
        diag = self._diag_array(3, "sentinel", message, [
            ("gate", ""), ("reason", "no publisher" if n == 0 else "no scan yet"),
            ("publishers", str(n)), ("profile", self.profile),
        ])
        self.publish("diagnostics", encode(diag, OUTPUTS["diagnostics"]))
        self.stats.published["diagnostics"] += 1

    def _publish_transport(self, text: str, level: int) -> None:
        diag = self._diag_array(level, "sentinel/transport", text, [
            (f"publishers {self.topics[k]}", str(n)) for k, n in self._publishers.items()
        ])
        self.publish("diagnostics", encode(diag, OUTPUTS["diagnostics"]))
        self.stats.published["diagnostics"] += 1

    # ------------------------------------------------------------------ status

    def status_line(self, window: dict[str, int] | None = None, period_s: float = 0.0) -> str:
        """One line: input rates, gate shares over the window, last R, processing time."""
        st = self.stats
        rate = ""
        if window is not None and period_s > 0:
            rate = (f"{(st.received['scan'] - window.get('scan', 0)) / period_s:.1f} scans/s, "
                    f"{(st.received['depth'] - window.get('depth', 0)) / period_s:.1f} depth/s | ")
        gates = {g: st.gate[g] - (window or {}).get("gate_" + g, 0) for g in st.gate}
        total = sum(gates.values())
        share = " ".join(f"{g} {100 * n / total:.0f}%" for g, n in gates.items()) if total \
            else "no verdicts"
        v = self._last_verdict
        last = (f"last R {v.r:.3f} {v.gate.value}{' (timeout)' if v.is_timeout else ''}"
                if v is not None else "no scan yet")
        p50, p99 = st.proc_percentiles_ms()
        proc = f" | proc p50 {p50:.2f} ms p99 {p99:.2f} ms" if st.proc_ns else ""
        pubs = f" | publishers {self.topics['scan']}: {self._publishers.get('scan', 0)}"
        probs = f" | {'; '.join(self._problems.values())}" if self._problems else ""
        dropped = (" | dropped " + ", ".join(f"{n} {k}" for k, n in sorted(st.dropped.items()))
                   if st.dropped else "")
        mode = "cross-modal" if self.extrinsic is not None and self.use_camera else "lidar-only"
        mask = ""
        if self.publishes_beams:
            share_m = (100.0 * self.beams_masked / self.beams_valid) if self.beams_valid else 0.0
            # outside gate.mode mask the masked beams are flags (/sentinel/beams, the
            # diagnostics): say so, a user reading "mask" would think they were dropped
            kept = ("" if self.params.gate.mode == "mask" or not self.beams_masked else
                    ", flags only: /scan_adapted keeps them")
            by = running_maskers(self.params, self.aware is not None)
            mask = (f" | mask {self.beams_masked} of {self.beams_valid} valid beams "
                    f"({share_m:.2f}%{kept})" + (f" by {', '.join(by)}" if by else ""))
        if self.aware is not None:
            mask += f", {self.aware.counts.scans_without_pose} scans without a map pose"
            if self.maps is not None:
                g, topic = self.aware.grid, self.topics["map"]
                mask += (f", {self.aware.counts.scans_without_map} scans before a map on "
                         f"{topic}" if g is None else
                         f", map {g.width}x{g.height} from {topic} "
                         f"({self.stats.received['map']} received)")
        loc = ""
        if self._last_loc is not None:
            lr = self._last_loc
            free = lr.values.get("degenerate_dir_deg", math.nan)
            loc = f" | localizability {lr.score:.2f}" + (
                "" if lr.score >= 1.0 else
                f" (free along {free:.0f} deg)" if math.isfinite(free) else " (heading free)")
        found = self.findings.result()
        why = "; ".join(cause_lines(found)[:2])  # reject and degraded by cause, since start
        seen = short_status(found)
        tail = (f" | since start: {why}" if why else "") + (f" | {seen}" if seen else "")
        return (f"{rate}{share} | {last}{loc}{proc}{pubs} | profile {self.profile}, {mode}"
                f"{mask}{tail}{probs}{dropped}")

    def window_snapshot(self) -> dict[str, int]:
        st = self.stats
        snap = {"scan": st.received["scan"], "depth": st.received["depth"]}
        snap.update({"gate_" + g: n for g, n in st.gate.items()})
        return snap


class LiveNode:
    """`sentinel live` on Cyclone DDS: NodeCore behind ROS 2-compatible endpoints."""

    def __init__(
        self,
        params: Params,
        *,
        domain_id: int | None = None,
        loopback: bool = False,
        participant_index: int | str = "auto",
        log: Callable[[str], None] = _log_stderr,
        ref_map: Any = None,
        map_topic: str | None = None,
    ) -> None:
        from ..transport.dds import DdsGraph

        self.params = params
        self.log = log
        self.domain_id = resolve_domain_id(domain_id, params)
        # On loopback Cyclone itself discards samples over the bound (never reassembled here);
        # otherwise NodeCore drops them before decoding.
        self.graph = DdsGraph(self.domain_id, loopback=loopback,
                              participant_index=participant_index,
                              max_sample_bytes=params.live.max_message_bytes)
        self.writers = {}
        try:
            for key, msgtype in outputs_for(params).items():
                self.writers[key] = self.graph.writer(getattr(params.topics, key), msgtype,
                                                      output_qos(key))
            self.core = NodeCore(params, self._publish, log=log, ref_map=ref_map,
                                 map_topic=map_topic)
            if self.core.publishes_beams:
                self.writers["beams"] = self.graph.writer(BEAMS_TOPIC, M.MSGTYPES["scan"],
                                                          output_qos("beams"))
            if self.core.publishes_reflections:
                self.writers["reflections"] = self.graph.writer(
                    REFLECTIONS_TOPIC, OCCUPANCY_GRID, output_qos("reflections"))
            self.readers = {}
            for key in subscribed_inputs(self.core):
                self.readers[key] = self.graph.reader(self.core.topics[key], INPUTS[key],
                                                      input_qos(key))
        except Exception:
            self.graph.close()
            raise
        self._by_topic = {self.core.topics[k]: k for k in self.readers}
        self._write_failures = 0
        self.stop_event = threading.Event()

    def _publish(self, key: str, payload: bytes | memoryview) -> None:
        w = self.writers[key]
        if not w.write(payload) and w.failed in (1, 10, 100, 1000):
            self.log(f"{w.last_error} ({w.failed} so far)")

    def _drain_events(self) -> None:
        for ev in self.graph.events():
            key = self._by_topic.get(ev.topic)
            if ev.role == "reader" and key is not None and ev.kind in ("matched", "unmatched"):
                self.core.on_publishers(key, ev.count)
                self.log(ev.describe())
            elif ev.kind == "incompatible_qos":
                self.core.on_problem(f"qos {ev.role} {ev.topic}", ev.describe())
            elif ev.kind == "sample_lost":
                self.core.on_problem(f"lost {ev.topic}", ev.describe())
            elif ev.kind in ("matched", "unmatched"):
                self.log(ev.describe())

    def step(self, timeout_s: float = 0.05) -> int:
        """One wake-up: wait, take everything, feed it in publication order, tick."""
        self.graph.wait(timeout_s)
        batch = []
        for key, reader in self.readers.items():
            for s in reader.take():
                batch.append((s.source_ns, key, s.data))
        if len(batch) > 1:
            batch.sort(key=lambda x: x[0])
        for src, key, data in batch:
            self.core.handle(key, data, src)
        self._drain_events()
        self.core.tick()
        return len(batch)

    def run(self, duration_s: float | None = None) -> int:
        """Run until SIGINT/SIGTERM/SIGHUP, `stop_event`, or `duration_s`; the exit code."""
        handlers = {}
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
                handlers[sig] = signal.signal(sig, lambda *_: self.stop_event.set())
        p = self.params
        topics = ", ".join(self.core.topics[k] for k in self.readers)
        self.log(f"domain {self.domain_id}, profile '{p.profile_label}', subscribed to {topics}"
                 f"{'' if self.core.use_camera else ' (LiDAR-only)'}")
        period = p.live.status_period_s
        # Everything allocated so far (modules, typestore, endpoints) lives for the whole run:
        # keep it out of the cyclic collector's full passes, which would stall a scan.
        gc.collect()
        gc.freeze()
        # Automatic full (gen2) passes fire whenever the allocator counts say so, which can be
        # in the middle of a depth frame just ahead of a scan (20-35 ms measured, bench_live).
        # Young generations stay automatic (sub-ms); full passes run here, just after a
        # scan's outputs are written, when the next scan is a whole scan period away.
        thresholds = gc.get_threshold()
        gc.set_threshold(thresholds[0], thresholds[1], _NO_AUTO_FULL_GC)
        next_full_gc = time.monotonic() + _WARMUP_FULL_GC_S
        refreeze = True
        start = time.monotonic()
        next_status = start + period
        window = self.core.window_snapshot()
        try:
            while not self.stop_event.is_set():
                now = time.monotonic()
                if duration_s is not None and now - start >= duration_s:
                    break
                scans = self.core.stats.received["scan"]
                self.step(0.05)
                now = time.monotonic()
                scanned = self.core.stats.received["scan"] != scans
                if now >= next_full_gc and (scanned or now >= next_full_gc + _FULL_GC_PERIOD_S):
                    # (without scans, e.g. no driver yet, a pass is due anyway a period later)
                    gc.collect()
                    if refreeze:
                        # what survived the first scans (lazily built codecs, engine state)
                        # is as long-lived as the start-up objects: freeze it too
                        gc.freeze()
                        refreeze = False
                    now = time.monotonic()
                    next_full_gc = now + _FULL_GC_PERIOD_S
                if now >= next_status:
                    self.log(self.core.status_line(window, period))
                    window = self.core.window_snapshot()
                    next_status = now + period
        except TransportError as exc:
            self.log(f"transport failure: {exc}")
            return 1
        finally:
            gc.set_threshold(*thresholds)
            for sig, h in handlers.items():
                signal.signal(sig, h)
            self.log("stopping: " + self.core.status_line())
            self.graph.close()
        return 0

    def close(self) -> None:
        self.graph.close()
