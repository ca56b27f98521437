"""Offline scoring of a recorded bag: bag -> Engine -> output bag + per-scan CSV + summary.

``score_bag`` is the library entry point used by ``sentinel score``, the fleet batch and the
reports. It streams the bag once in bag-timestamp order (constant memory):

1. A short pre-pass (:mod:`.score_setup`) reads what the run needs before the first scan: the
   first CameraInfo (intrinsics), every ``/tf_static`` message (extrinsic T_cam<-laser through
   the TF chain), the first depth image (its encoding) and the first scan (its frame).
2. The main pass copies every input message unchanged into OUT, feeds scans and depth frames to
   the :class:`~sentinel_slam.core.Engine`, and writes each verdict as ``/scan_adapted``,
   ``/sentinel/r_geo``, ``/sentinel/r_cross``, ``/sentinel/reliability``, ``/diagnostics`` and
   ``/sentinel/beams`` (:mod:`.score_outputs`, the live node's messages) plus one CSV row.
   :class:`~.score_result.ScoreResult` says what the run did.

Timing. The engine runs in the scans' header clock (verdict stamps, CSV ``stamp`` and the
diagnostics header are header stamps), fed through the one :class:`~..core.Driver` every
path uses. Which watchdog ticks exist follows from the scan stamps
alone: the ticks of a gap in ``/scan`` are emitted by the scan that ends it (in bounded steps,
so an hour-long gap costs constant memory), and those after the last scan up to the end of the
recording (its end in bag time mapped to the scans' clock with the last scan's offset = bag
time - header stamp). Other topics never advance the watchdog: mapped through an offset that
jitters from scan to scan, a /tf or odometry message could otherwise emit a tick that the next
scan would have prevented, and the verdicts would depend on which topics were recorded. Output
messages are written at bag time: a scan's verdict at its scan's bag timestamp, a watchdog
verdict at its tick time mapped back to bag time with the offset of the scan before the gap.

Bad input. Problems with the bag or the configuration raise a SentinelError (one line, CLI exit
2) before anything is written. Inside a good bag, a scan that cannot be decoded is scored as a
malformed (empty) scan with reason "undecodable scan", a depth image in an unsupported encoding
is handed to the engine (R_cross 0, reason "unknown encoding") and both are counted.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from ..atomic import atomic_file, atomic_path, check_output
from ..core.extrinsic import extrinsic_from_params
from ..core.grid_map import GridMap
from ..errors import InputError
from ..outpaths import check_paths
from ..params import (
    DEFAULT_PROFILE,
    Params,
    get_profile,
    mask_sources,
    masking_detectors,
    running_maskers,
)
from ..progress import progress
from ..records import CsvSink, schema_path, schema_text
from ..ros.bag import STORAGES, BagReader, BagWriter, RawMessage
from ..ros.messages import (
    DEPTH_ENCODINGS,
    MSGTYPES,
    msg_to_camera,
    msg_to_depth,
    msg_to_scan,
)
from ..ros.stream import Stream
from ..types import Scan, Verdict, VerdictKind
from .diagnose import Diagnoser
from .findings import Findings
from .score_map_input import check_map_topic, check_pose_topic, feed_stream_input, resolve_map
from .score_outputs import BagOutputs
from .score_result import MODE_CROSS, MODE_LIDAR, ScoreResult, ScoreStats
from .score_setup import ScoreSetup, choose_kernels, kernels_for_bag, prepare

__all__ = [
    "MODE_CROSS",
    "MODE_LIDAR",
    "ScoreResult",
    "ScoreSetup",
    "choose_kernels",
    "extrinsic_from_params",
    "kernels_for_bag",
    "prepare",
    "score_bag",
]

REASON_UNDECODABLE = "undecodable scan"

Log = Callable[[str], None]


def _progress(total: int, enabled: bool | None) -> Any:
    """Progress on stderr (see :mod:`..progress`): forced on/off, or (None) a bar on a
    terminal once a run passes 2 s, a line every few seconds with the ETA in a log."""
    return progress(total, "scoring", "msg", enabled, prefix="sentinel score", unit_scale=True)


def _check_paths(bag: Path, out: Path | None, csv: Path | None, force: bool) -> None:
    outs = [(what, p) for p, what in ((out, "output bag"), (csv, "CSV")) if p is not None]
    # the CSV's schema sidecar is written (replaced) beside it: never over an input either
    check_paths([bag], [*outs, *([("CSV schema", schema_path(csv))] if csv is not None else [])])
    for _what, p in outs:
        check_output(p, force)
    if out is not None and csv is not None and csv.resolve().is_relative_to(out.resolve()):
        raise InputError(f"CSV {csv} must not be inside the output bag {out}")


def _malformed_scan(prev: Scan | None, stamp_ns: int) -> Scan:
    """A scan without beams standing in for one that could not be decoded."""
    return Scan(
        ranges=np.zeros(0, np.float32),
        angle_min=prev.angle_min if prev else 0.0,
        angle_increment=prev.angle_increment if prev else 0.0,
        range_min=prev.range_min if prev else 0.0,
        range_max=prev.range_max if prev else 0.0,
        stamp_ns=stamp_ns,
        frame=prev.frame if prev else "",
        scan_time=prev.scan_time if prev else 0.0,
    )


# --------------------------------------------------------------------------- the run


def score_bag(
    in_path: str | Path,
    out_path: str | Path | None = None,
    params: Params | None = None,
    *,
    csv_path: str | Path | None = None,
    storage: str | None = None,
    force: bool = False,
    progress: bool | None = False,
    lidar_only: bool = False,
    on_verdict: Callable[[Verdict], None] | None = None,
    log: Log | None = None,
    map_spec: str | Path | GridMap | None = None,
    pose_topic: str | None = None,
    kernel_policy: bool = False,
) -> ScoreResult:
    """Score the bag at `in_path`.

    Args:
        in_path: ROS 2 bag directory, bare ``.mcap`` / ``.db3`` file, or ROS 1 ``.bag``.
        out_path: output bag directory (every input message plus the output topics), or None to
            write no bag.
        params: parameters (default: the default profile).
        csv_path: per-scan CSV, or None.
        storage: ``mcap`` or ``sqlite3`` for OUT; None follows IN (ROS 1 input -> mcap).
        force: replace existing outputs.
        progress: True / False to force the progress report on / off; None = a bar on a
            terminal after 2 s, a line every few seconds with the ETA when stderr is a log.
        lidar_only: ignore the depth camera (R = R_geo).
        on_verdict: called with every verdict in time order (watchdog ticks included).
        log: receives one-line notes (LiDAR-only fallback, unsupported encodings...).
        map_spec: reference map for the map detector: a map_server YAML file, a GridMap, or a
            topic in the bag carrying nav_msgs/OccupancyGrid ("/map"); None = no map. The
            detectors `params` enables for a map use it (see ``sentinel params --dump``).
        pose_topic: the scan's pose from this topic (PoseWithCovarianceStamped or Odometry
            in the map frame) instead of the TF chain map -> scan frame.
        kernel_policy: choose the process's kernels for this bag before its first scan
            (`sentinel score`: :func:`.score_setup.kernels_for_bag`); False leaves them as
            the process has them.

    Returns:
        ScoreResult with counts and R statistics.

    Raises:
        BagError, ConfigError, InputError, ParameterError: the run cannot start; nothing is
        written.
    """
    t0 = time.perf_counter()
    params = params if params is not None else get_profile(DEFAULT_PROFILE)
    in_path = Path(in_path)
    out = Path(out_path) if out_path is not None else None
    csv = Path(csv_path) if csv_path is not None else None
    if storage is not None and storage not in STORAGES:
        raise InputError(f"unknown storage '{storage}' (use one of {', '.join(STORAGES)})")
    _check_paths(in_path, out, csv, force)
    say: Log = log if log is not None else (lambda _msg: None)
    grid, map_topic, map_source = resolve_map(map_spec)

    with BagReader(in_path) as bag:
        setup = prepare(bag, params, lidar_only=lidar_only)
        if map_topic is not None:
            check_map_topic(bag, map_topic)
        if pose_topic is not None:
            check_pose_topic(bag, pose_topic)
        setup.map = (grid, map_topic, pose_topic)
        kernels_chosen = kernels_for_bag(params, bag, map_source is not None) \
            if kernel_policy else ""
        out_storage = storage or (bag.storage if bag.storage in STORAGES else "mcap")
        res = ScoreResult(
            bag=in_path, out=out, csv=csv, storage=out_storage if out else None,
            profile=params.profile_label, mode=setup.mode, mode_reason=setup.mode_reason,
            scan_topic=setup.scan_topic, depth_topic=setup.depth_topic,
            extrinsic_source=setup.extrinsic_source, camera=setup.camera,
            extrinsic=setup.extrinsic, bag_duration_s=bag.duration_s, map_source=map_source,
            gate_mode=params.gate.mode,
        )
        res.mask_by = running_maskers(params, map_source is not None)
        if params.gate.mode == "mask" and not res.mask_by:
            setup.notes.append(
                "gate.mode mask: no masking detector runs "
                + ("with" if map_source is not None else "without") + " a map here ("
                + mask_sources(params) + "): /scan_adapted keeps every beam")
        for note in setup.notes:
            res.notes.append(note)
            say(note)
        if not bag.is_ros2 and out is not None:
            note = "ROS 1 input: messages are converted to CDR in the output bag"
            res.notes.append(note)
            say(note)
        with contextlib.ExitStack() as stack:
            writer = None
            copy_each = False  # True: the writer copies the input message by message
            if out is not None:
                tmp = stack.enter_context(atomic_path(out, force))
                writer = stack.enter_context(BagWriter(tmp, out_storage))
                # an MCAP input's chunks are copied as they are; otherwise every message
                copy_each = not writer.copy_whole(bag)
                if copy_each:
                    writer.copy_connections(bag)
            sink = None
            if csv is not None:
                sink = CsvSink(stack.enter_context(atomic_file(csv, force)), params=params)
                # the schema sidecar, renamed into place with the CSV
                stack.enter_context(atomic_file(schema_path(csv), True)).write(
                    schema_text(params, map_given=map_source is not None))
            diag = Diagnoser(params)
            found = Findings(params)
            _run(bag, params, setup, writer, sink, res,
                 _also(_also(diag.add, found.add), on_verdict), say, progress, copy_each)
            res.diagnosis = diag.result().lines
            res.findings = found.result(masking_detectors(params))
            if writer is not None:
                res.messages_out = writer.messages_written
            # Leaving the stack closes the writer, then renames OUT / CSV into place.
    res.wall_s = time.perf_counter() - t0
    if kernels_chosen:
        res.kernels = _handed_over() if kernels_chosen == "background" else \
            {"numpy": "numpy path"}.get(kernels_chosen, kernels_chosen)
    return res


def _handed_over() -> str:
    """How a run that started numba in the background ended."""
    from ..core import kernels

    if kernels.loading():
        return "numpy path (numba was still loading at the end)"
    return "numpy path, then numba" if kernels.backend() == "numba" else "numpy path"


def _also(
    first: Callable[[Verdict], None], then: Callable[[Verdict], None] | None
) -> Callable[[Verdict], None]:
    if then is None:
        return first

    def both(v: Verdict) -> None:
        first(v)
        then(v)

    return both


def _run(
    bag: BagReader,
    params: Params,
    setup: ScoreSetup,
    writer: BagWriter | None,
    sink: CsvSink | None,
    res: ScoreResult,
    on_verdict: Callable[[Verdict], None] | None,
    say: Log,
    progress: bool | None,
    copy_each: bool = False,
) -> None:
    cross = setup.mode == MODE_CROSS
    grid, map_topic, pose_topic = setup.map
    stream = Stream(params, camera=setup.camera if cross else None,
                    extrinsic=setup.extrinsic if cross else None, ref_map=grid,
                    map_topic=map_topic, pose_topic=pose_topic, tf_configures=False)
    tf_type, tf_topics = MSGTYPES["tf"], {params.topics.tf: False, params.topics.tf_static: True}
    outputs = BagOutputs(writer, params, bag)
    stats = ScoreStats(cross)
    scan_type, image_type, info_type = MSGTYPES["scan"], MSGTYPES["image"], MSGTYPES["camera_info"]
    scan_topic, depth_topic, info_topic = setup.scan_topic, setup.depth_topic, \
        setup.camera_info_topic

    offset: int | None = None  # bag time - header stamp of the last decoded scan (ns)
    last_scan: Scan | None = None
    seen_bad_enc: set[str] = set()

    # a scan's verdict is written at the scan's own bag time, also when it waited for the
    # odometry after its sweep and comes out with a later message (see Stream)
    bag_time: dict[int, int] = {}

    def emit(verdicts: list[Verdict], off: int) -> None:
        scan_at = None
        for v in verdicts:
            at = bag_time.pop(id(v.scan), None) if v.kind is VerdictKind.SCAN else None
            if at is None:
                at = v.stamp_ns + off
            if v.kind is VerdictKind.SCAN:
                scan_at = at
            outputs.write(v, at)
            if sink is not None:
                sink.write(v)
            stats.add(v)
            if on_verdict is not None:
                on_verdict(v)
        if scan_at is not None:
            # the session map's grid those scans made, at the bag time of the last of them
            grid_out = stream.take_reflections()
            if grid_out is not None:
                outputs.write_reflections(grid_out, scan_at)


    def undecodable(topic: str) -> None:
        res.undecodable[topic] = res.undecodable.get(topic, 0) + 1

    # Only the messages the run reads, unless each one is to be copied: the others would be
    # read for nothing (an MCAP input's chunks are copied as they are, see BagWriter).
    wanted = None
    if not copy_each:
        topics = {scan_topic}
        if cross:
            topics |= {depth_topic, info_topic}
        if stream.wants_tf:
            topics |= set(tf_topics)
        if stream.aware is not None:
            topics |= {map_topic, pose_topic}
        wanted = bag.connections_for(topics)
    bar = _progress(bag.message_count if wanted is None else sum(c.msgcount for c in wanted),
                    progress)
    pending = 0
    try:
        for raw in _counted(bag.messages(wanted), res):
            pending += 1
            if pending >= 512:
                bar.update(pending)
                pending = 0
            if copy_each:
                writer.write_raw(raw)  # type: ignore[union-attr]
            topic = raw.connection.topic
            now = raw.timestamp_ns
            is_scan = topic == scan_topic and bag.cdr_msgtype(raw.connection) == scan_type
            if not is_scan and stream.wants_tf and feed_stream_input(stream, bag, raw, topic,
                                                                    tf_topics, tf_type):
                released = stream.take_released()
                if released:
                    emit(released, offset or 0)
                continue
            if is_scan:
                reason = ""
                try:
                    scan = msg_to_scan(bag.deserialize(raw))
                except Exception:
                    # Scored as a malformed scan at its bag time in the scans' clock.
                    scan = _malformed_scan(last_scan, now - (offset or 0))
                    reason = REASON_UNDECODABLE
                    undecodable(topic)
                prev_off = offset if offset is not None else now - scan.stamp_ns
                # The ticks strictly before the scan in bounded chunks; a scan exactly at a
                # tick's time prevents it. The scan's own verdict ends the last chunk, unless
                # it waits for the odometry after its sweep.
                bag_time[id(scan)] = now
                for chunk in stream.scan_iter(scan, undecodable=reason):
                    emit(chunk, prev_off)
                if not reason:
                    offset, last_scan = now - scan.stamp_ns, scan
                if offset is None:
                    offset = prev_off
            elif cross and topic == depth_topic and bag.cdr_msgtype(raw.connection) == image_type:
                try:
                    frame = msg_to_depth(bag.deserialize(raw))
                except Exception:
                    undecodable(topic)
                    continue
                if frame.encoding not in DEPTH_ENCODINGS:
                    res.bad_encodings[frame.encoding] = res.bad_encodings.get(frame.encoding, 0) + 1
                    if frame.encoding not in seen_bad_enc:
                        seen_bad_enc.add(frame.encoding)
                        note = (f"depth frames on {topic} in encoding '{frame.encoding}' are not "
                                f"supported (16UC1, 32FC1): scored with R_cross 0")
                        res.notes.append(note)
                        say(note)
                stream.on_depth(frame)
            elif cross and topic == info_topic and bag.cdr_msgtype(raw.connection) == info_type:
                try:
                    camera = msg_to_camera(bag.deserialize(raw))
                except Exception:
                    undecodable(topic)
                    continue
                stream.on_camera(camera)
        emit(stream.flush(), offset or 0)  # the scans still waiting at the bag's end
        if offset is not None:
            for ticks in stream.clock_iter(bag.end_ns - offset):
                emit(ticks, offset)
        if wanted is not None:
            res.messages_in = bag.message_count  # every message, read or not
    finally:
        bar.update(pending)
        bar.close()

    c = stream.engine.counters
    res.scans = c.scans
    res.watchdog = c.watchdog_ticks
    res.malformed = c.malformed_scans
    res.depth_frames = c.depth_frames
    res.depth_used = c.depth_used
    res.depth_unusable = c.depth_unusable
    stats.fill(res, cross)
    if stream.aware is not None:
        res.map_counts = stream.aware.counts.as_dict()


def _counted(it: Iterator[RawMessage], res: ScoreResult) -> Iterator[RawMessage]:
    for raw in it:
        res.messages_in += 1
        yield raw
