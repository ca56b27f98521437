"""`sentinel replay`: publish a ROS 2 bag onto the DDS graph as its drivers would have.

Each topic gets the QoS its real publisher uses (:func:`topic_qos`): /scan best effort like
ydlidar_ros2_driver (``--qos reliable`` for sllidar_ros2), depth images as realsense-ros,
/tf_static latched (transient local, sent once at start, before any ``--start-at`` skip), and
an OccupancyGrid topic (the simulator's /map) latched as map_server publishes it (reliable,
transient local, keep last 1; the maps recorded before ``--start-at`` are sent at start too).
Payloads go out exactly as recorded (no decoding), paced by the bag's receive times.

Stamps. By default the header stamps are the recorded ones and only the *pacing* follows the
wall clock. The live node's watchdog measures real time since the last scan arrived (see
:mod:`.live`), so old stamps do not trip it, and its output carries the same stamps as an
offline scoring of the bag, which makes the two directly comparable. ``--restamp`` instead
shifts every header stamp (and each TF transform's) by one constant so the first message is
stamped "now", like a live driver; relative timing, hence scan/depth pairing, is unchanged.

``loops`` plays the bag again from ``start_at`` when it ends, as ``ros2 bag play -l`` does: the
stamps jump back at each new lap (what the live node must survive). ``clock`` publishes /clock
(rosgraph_msgs/Clock, the bag time each message was recorded at, shifted as the stamps are) as
``ros2 bag play --clock`` does, for nodes with use_sim_time.
"""

from __future__ import annotations

import struct
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import BagError, InputError
from ..params import Params
from ..ros.maps import OCCUPANCY_GRID
from ..ros.messages import MSGTYPES, TYPESTORE
from ..transport import idl
from ..transport import qos as Q
from ..transport.dds_codec import pad4, shift_stamps

__all__ = ["ReplayStats", "replay_bag", "topic_qos"]


def _log_stderr(line: str) -> None:
    print(f"sentinel replay: {line}", file=sys.stderr, flush=True)


def topic_qos(topic: str, msgtype: str, params: Params, scan_qos: str = Q.BEST_EFFORT,
              n_messages: int = 1) -> Q.QosProfile:
    """The QoS a real driver publishes `topic` with (see :mod:`.qos` for the sources)."""
    t = params.topics
    if topic == t.scan:
        if scan_qos == Q.BEST_EFFORT:
            return Q.SENSOR_DATA
        if scan_qos == Q.RELIABLE:
            return Q.DEFAULT
        raise InputError(f"--qos must be {Q.BEST_EFFORT} or {Q.RELIABLE}, got {scan_qos!r}")
    if msgtype == MSGTYPES["tf"]:
        if topic == t.tf_static:
            # One latched sample per recorded message, so late joiners get all of them.
            return Q.TF_STATIC_PUB.with_depth(max(1, min(int(n_messages), 100)))
        return Q.TF
    if msgtype == MSGTYPES["image"]:
        return Q.SYSTEM_DEFAULT_IMAGE
    if msgtype == OCCUPANCY_GRID:
        return Q.MAP  # latched like map_server's: a node started later still gets the map
    return Q.DEFAULT


@dataclass
class ReplayStats:
    published: dict[str, int] = field(default_factory=dict)
    failed: dict[str, int] = field(default_factory=dict)
    skipped_topics: list[str] = field(default_factory=list)
    wall_s: float = 0.0
    bag_s: float = 0.0
    interrupted: bool = False

    @property
    def total(self) -> int:
        return sum(self.published.values())


_CLOCK_PERIOD_S = 0.025  # ros2 bag play --clock's default 40 Hz
_LAP_GAP_NS = 100_000_000  # between a lap's last message and the next lap's first


def _clock_payload(ns: int) -> bytes:
    sec, nsec = divmod(int(ns), 1_000_000_000)
    # CDR little endian: encapsulation, then builtin_interfaces/Time (int32 sec, uint32 nsec)
    return b"\x00\x01\x00\x00" + struct.pack("<iI", sec, nsec)


def _open(path: Path) -> Any:
    from rosbags.highlevel import AnyReader

    if not path.exists():
        raise BagError(f"bag not found: {path}")
    try:
        reader = AnyReader([path], default_typestore=TYPESTORE)
        reader.open()
    except Exception as exc:
        raise BagError(f"cannot read bag {path}: {exc}") from None
    return reader


def replay_bag(
    bag: str | Path,
    params: Params,
    *,
    domain_id: int = 0,
    loopback: bool = False,
    rate: float = 1.0,
    scan_qos: str = Q.BEST_EFFORT,
    start_at: float = 0.0,
    stop_at: float | None = None,
    restamp: bool = False,
    wait_subscribers_s: float = 0.0,
    linger_s: float = 0.5,
    participant_index: int | str = "auto",
    progress: bool | None = None,
    log: Callable[[str], None] = _log_stderr,
    stop_event: threading.Event | None = None,
    loops: int = 1,
    clock: bool = False,
) -> ReplayStats:
    """Publish `bag` onto DDS domain `domain_id` (see module docstring). `start_at` /
    `stop_at` are seconds from the bag's start; `rate` scales the pace (2 = twice as fast)."""
    from tqdm import tqdm

    from ..transport.dds import DdsGraph

    if not rate > 0:
        raise InputError(f"--rate must be > 0, got {rate}")
    if start_at < 0 or (stop_at is not None and stop_at <= start_at):
        raise InputError("--start-at must be >= 0 and below --stop-at")
    if loops < 0:
        raise InputError(f"--loop must be >= 0 (0 = until stopped), got {loops}")
    stop_event = stop_event or threading.Event()
    reader = _open(Path(bag))
    stats = ReplayStats()
    graph = None
    try:
        counts: dict[str, int] = {}
        types: dict[str, str] = {}
        for c in reader.connections:
            counts[c.topic] = counts.get(c.topic, 0) + c.msgcount
            types.setdefault(c.topic, c.msgtype)
        if params.topics.scan not in types:
            log(f"warning: the bag has no {params.topics.scan}")
        graph = DdsGraph(domain_id, loopback=loopback, participant_index=participant_index)
        writers = {}
        for topic, msgtype in sorted(types.items()):
            if idl.idl_type(msgtype) is None:
                stats.skipped_topics.append(topic)
                log(f"skipping {topic}: no DDS type for {msgtype}")
                continue
            q = topic_qos(topic, msgtype, params, scan_qos, counts[topic])
            writers[topic] = graph.writer(topic, msgtype, q)
            stats.published[topic] = 0
        clock_w = None
        if clock:
            from .live_clock import CLOCK_TOPIC

            clock_w = graph.writer(CLOCK_TOPIC, MSGTYPES["clock"], Q.CLOCK)
            stats.published[CLOCK_TOPIC] = 0
        conns = [c for c in reader.connections if c.topic in writers]
        scan_w = writers.get(params.topics.scan)
        if wait_subscribers_s > 0 and scan_w is not None:
            deadline = time.monotonic() + wait_subscribers_s
            while scan_w.matched == 0 and time.monotonic() < deadline and not stop_event.is_set():
                time.sleep(0.02)
            if scan_w.matched == 0:
                log(f"no subscriber on {params.topics.scan} after {wait_subscribers_s:g} s; "
                    "publishing anyway")
            else:
                # The subscriber's other endpoints (depth, camera_info) are discovered within
                # milliseconds of its /scan reader; give them a moment so no frame is lost.
                settle = time.monotonic() + 1.0
                while (time.monotonic() < settle and not stop_event.is_set()
                       and any(w.matched == 0 for w in writers.values())):
                    time.sleep(0.02)

        t_bag0 = reader.start_time
        lo = t_bag0 + round(start_at * 1e9)
        hi = None if stop_at is None else t_bag0 + round(stop_at * 1e9)
        tf_static = params.topics.tf_static
        wall0 = time.monotonic_ns()
        first_bag_ns: int | None = None
        offset_ns = 0

        def send(topic: str, msgtype: str, data: Any) -> None:
            payload = shift_stamps(data, msgtype, offset_ns) if restamp else pad4(data)
            w = writers[topic]
            if w.write(payload):
                stats.published[topic] += 1
            else:
                stats.failed[topic] = stats.failed.get(topic, 0) + 1

        def send_clock(t_bag: int) -> None:
            if clock_w is not None and clock_w.write(_clock_payload(t_bag + offset_ns)):
                stats.published[clock_w.topic] += 1

        def report_events() -> None:
            for ev in graph.events():
                if ev.kind == "incompatible_qos":
                    offered = writers[ev.topic].qos if ev.topic in writers else None
                    hint = f" (this replay offers {offered.describe()})" if offered else ""
                    log(ev.describe() + hint)
                elif ev.kind in ("matched", "unmatched"):
                    log(ev.describe())

        # Latched static transforms first, whatever --start-at skips.
        if restamp:
            offset_ns = time.time_ns() - lo
        static_conns = [c for c in conns if c.topic == tf_static]
        # (rosbags reads every topic for an empty connection list: guard each list)
        for c, _t, data in reader.messages(connections=static_conns) if static_conns else ():
            send(c.topic, c.msgtype, data)
        # Maps recorded before --start-at too: map_server published its map when it started,
        # and the one-sample latched history keeps the newest (later ones follow in time).
        map_conns = [c for c in conns if c.msgtype == OCCUPANCY_GRID]
        for c, t, data in reader.messages(connections=map_conns) if map_conns else ():
            if t >= lo:
                break
            send(c.topic, c.msgtype, data)

        span_s = ((reader.end_time if hi is None else min(hi, reader.end_time)) - lo) * 1e-9
        # progress None: tqdm decides (shown on a terminal, silent when stderr is a pipe).
        bar = tqdm(total=max(span_s, 0.0), disable=None if progress is None else not progress,
                   desc="replay", file=sys.stderr,
                   bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} s of bag")
        shown = 0.0
        others = [c for c in conns if c.topic != tf_static]
        last_events = time.monotonic()
        lap = 0
        played_ns = 0  # bag time of the laps before this one
        while not stop_event.is_set() and (loops == 0 or lap < loops):
            lap += 1
            if lap > 1:
                log(f"lap {lap}: playing again from the start (stamps jump back)")
            last_t = None
            first_bag_ns = None
            for c, t, data in reader.messages(connections=others) if others else ():
                if stop_event.is_set():
                    stats.interrupted = True
                    break
                if t < lo:
                    continue
                if hi is not None and t > hi:
                    break
                if first_bag_ns is None:
                    first_bag_ns = t
                    if lap == 1:
                        wall0 = time.monotonic_ns()
                target = wall0 + (played_ns + t - first_bag_ns) / rate
                delay = (target - time.monotonic_ns()) * 1e-9
                if delay > 0:
                    # Sleep in slices so SIGINT / stop_event stay responsive on long gaps;
                    # the clock goes on in them (ros2 bag play publishes it at 40 Hz).
                    while delay > 0 and not stop_event.is_set():
                        time.sleep(min(delay, _CLOCK_PERIOD_S if clock_w else 0.1))
                        now = time.monotonic_ns()
                        delay = (target - now) * 1e-9
                        if delay > 0:
                            send_clock(first_bag_ns + round((now - wall0) * rate) - played_ns)
                send_clock(t)
                send(c.topic, c.msgtype, data)
                last_t = t
                stats.bag_s = (played_ns + t - (first_bag_ns or t)) * 1e-9
                if stats.bag_s - shown >= 0.5:
                    bar.update(stats.bag_s - shown)
                    shown = stats.bag_s
                if time.monotonic() - last_events > 0.2:
                    report_events()
                    last_events = time.monotonic()
            if last_t is None or first_bag_ns is None:
                break  # nothing in range: looping would spin
            # the next lap starts one mean message interval after this one's last message
            played_ns += last_t - first_bag_ns + _LAP_GAP_NS
        bar.close()
        stats.wall_s = (time.monotonic_ns() - wall0) * 1e-9
        if not stop_event.is_set() and linger_s > 0:
            # Let reliable subscribers catch up before the writers disappear.
            deadline = time.monotonic() + linger_s
            for w in writers.values():
                if w.qos.reliability == Q.RELIABLE and w.matched:
                    w.wait_for_acks(max(deadline - time.monotonic(), 0.0))
            time.sleep(max(deadline - time.monotonic(), 0.0))
        report_events()
        sent = ", ".join(f"{t} {n}" for t, n in stats.published.items())
        failed = sum(stats.failed.values())
        log(f"published {stats.total} messages over {stats.bag_s:.1f} s of bag time in "
            f"{stats.wall_s:.1f} s ({sent})" + (f"; {failed} writes failed" if failed else ""))
        return stats
    finally:
        if graph is not None:
            graph.close()
        reader.close()
