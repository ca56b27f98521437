"""Offline scoring of a recorded bag: bag -> Engine -> output bag + per-scan CSV + summary.

``score_bag`` is the library entry point used by ``sentinel score``, the fleet batch and the
reports. It streams the bag once in bag-timestamp order (constant memory):

1. A short pre-pass reads what the run needs before the first scan: the first CameraInfo
   (intrinsics), every ``/tf_static`` message (extrinsic T_cam<-laser through the TF chain), the
   first depth image (its encoding) and the first scan (its frame).
2. The main pass copies every input message unchanged into OUT, feeds scans and depth frames to
   the :class:`~sentinel_slam.core.Engine`, and writes each verdict as ``/scan_adapted``,
   ``/sentinel/r_geo``, ``/sentinel/r_cross``, ``/sentinel/reliability`` and ``/diagnostics``
   plus one CSV row.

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
import dataclasses
import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..atomic import atomic_file, atomic_path, check_output
from ..core import CameraEvent, ClockEvent, DepthEvent, Driver, Engine, ScanEvent
from ..core.cross_modal import camera_problem
from ..core.detectors.localizability import result_of
from ..core.extrinsic import SOURCE_TF, extrinsic_from_params, resolve_extrinsic
from ..core.fusion import REASON_NO_DEPTH
from ..core.grid_map import GridMap
from ..errors import BagError, ConfigError, InputError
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
from ..ros.beams import BEAMS_TOPIC
from ..ros.map_aware import MapAware
from ..ros.maps import OCCUPANCY_GRID, grid_from_msg, is_map_topic, load_map_file
from ..ros.messages import (
    DEPTH_ENCODINGS,
    MSGTYPES,
    msg_to_camera,
    msg_to_depth,
    msg_to_scan,
    odometry_to_pose,
    tfmsg_to_transforms,
)
from ..ros.odom_feed import OdomFeed, wants_odometry
from ..ros.reflections_topic import REFLECTIONS_TOPIC, reflections_qos
from ..ros.tf import TfTree
from ..ros.verdict_messages import (
    OUTPUT_TYPES,
    VerdictMessages,
    output_topic,
    reflections_payload,
)
from ..types import CameraModel, GateState, Scan, Transform, Verdict, VerdictKind
from .diagnose import Diagnoser
from .findings import Findings, cause_lines, detector_lines, map_verdict
from .session_layer import SessionLayer

__all__ = [
    "MODE_CROSS",
    "MODE_LIDAR",
    "ScoreResult",
    "ScoreSetup",
    "extrinsic_from_params",
    "prepare",
    "score_bag",
]

MODE_CROSS = "cross-modal"
MODE_LIDAR = "lidar-only"
REASON_UNDECODABLE = "undecodable scan"
_EMPTY_SCAN = "empty scan"  # the engine's geometric reason for a scan without beams

Log = Callable[[str], None]


# --------------------------------------------------------------------------- result


@dataclass
class ScoreResult:
    """What a scoring run did. Counts cover the whole bag.

    Scans and watchdog ticks are counted apart: `gate` counts scans per gate state (the shares
    of :meth:`share` are of scans), `watchdog_gate` counts the ticks (timeout verdicts: no scan
    arrived; frames for the gate all the same) per state. R statistics are over `r_scans` scans,
    the ones `r_over` names: in cross-modal mode the scans after the first depth frame (before
    it R_cross is 0 by rule, "no depth yet"), LiDAR-only all scans. `malformed` counts scans the
    engine scored as uninterpretable (undecodable ones included); `undecodable` counts, per
    topic, messages that failed to deserialise.
    """

    bag: Path
    out: Path | None
    csv: Path | None
    storage: str | None
    profile: str
    mode: str
    mode_reason: str
    scan_topic: str
    depth_topic: str | None
    extrinsic_source: str | None
    camera: CameraModel | None
    extrinsic: Transform | None
    messages_in: int = 0
    messages_out: int = 0
    scans: int = 0
    watchdog: int = 0
    malformed: int = 0
    depth_frames: int = 0
    depth_used: int = 0
    depth_unusable: int = 0
    bad_encodings: dict[str, int] = field(default_factory=dict)
    undecodable: dict[str, int] = field(default_factory=dict)
    gate: dict[str, int] = field(default_factory=lambda: {s.value: 0 for s in GateState})
    watchdog_gate: dict[str, int] = field(
        default_factory=lambda: {s.value: 0 for s in GateState})
    r_over: str = ""
    r_scans: int = 0
    r_min: float = math.nan
    r_mean: float = math.nan
    r_geo_mean: float = math.nan
    r_cross_mean: float = math.nan
    bag_duration_s: float = 0.0
    wall_s: float = 0.0
    notes: list[str] = field(default_factory=list)
    # Why most scans were not passed, when they were not (see sentinel_slam.apps.diagnose).
    diagnosis: tuple[str, ...] = ()
    # per-beam totals over the scan verdicts, and the map inputs (None: scored without a map)
    beams: int = 0
    beams_valid: int = 0
    beams_masked: int = 0
    gate_mode: str = "scan"  # gate.mode: "mask" removes the masked beams from /scan_adapted
    map_source: str | None = None
    map_counts: dict[str, int] = field(default_factory=dict)
    # scans the localizability detector scored, and those that do not fix the pose
    loc_scans: int = 0
    loc_degenerate: int = 0
    # what was found, per detector, and why scans were not passed (see .findings)
    findings: dict[str, Any] = field(default_factory=dict)
    # the masking detectors that ran (what gate.mode mask removes)
    mask_by: list[str] = field(default_factory=list)

    @property
    def verdicts(self) -> int:
        return self.scans + self.watchdog

    def share(self, state: GateState | str) -> float:
        """Fraction of the scans in gate `state` (0 when there were none); ticks apart."""
        key = state.value if isinstance(state, GateState) else str(state)
        return self.gate.get(key, 0) / self.scans if self.scans else 0.0

    @property
    def realtime_factor(self) -> float:
        return self.bag_duration_s / self.wall_s if self.wall_s > 0 else math.inf

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready summary (no arrays)."""
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        for k in ("bag", "out", "csv"):
            d[k] = None if d[k] is None else str(d[k])
        d["camera"] = None if self.camera is None else {
            "k": self.camera.k.tolist(), "width": self.camera.width,
            "height": self.camera.height, "frame": self.camera.frame,
        }
        d["extrinsic"] = None if self.extrinsic is None else {
            "matrix": self.extrinsic.matrix.tolist(), "target": self.extrinsic.target,
            "source": self.extrinsic.source,
        }
        for k in ("r_min", "r_mean", "r_geo_mean", "r_cross_mean"):
            if math.isnan(d[k]):
                d[k] = None
        d["verdicts"] = self.verdicts
        return d

    def summary(self) -> str:
        """The one-screen summary printed at the end of `sentinel score`."""

        def pct(state: GateState) -> str:
            return f"{state.value} {100.0 * self.share(state):.1f}%"

        def num(x: float) -> str:
            return "n/a" if math.isnan(x) else f"{x:.3f}"

        lines = [
            f"bag      {self.bag}  ({self.bag_duration_s:.1f} s, {self.messages_in} messages)",
            f"mode     {self.mode}" + (f" ({self.mode_reason})" if self.mode_reason else "")
            + f", profile {self.profile}",
            f"scans    {self.scans} on {self.scan_topic}, {self.malformed} malformed; "
            f"{self.watchdog} watchdog ticks (timeout verdicts, no scan)",
            f"gate     {pct(GateState.PASS)}, {pct(GateState.DEGRADED)}, "
            f"{pct(GateState.REJECT)} of {self.scans} scans"
            + (f"; ticks: {ticks}" if (ticks := ", ".join(
                f"{n} {k}" for k, n in self.watchdog_gate.items() if n)) else ""),
            f"R        min {num(self.r_min)}, mean {num(self.r_mean)} over {self.r_scans} "
            f"{self.r_over or 'scans'}  "
            f"(R_geo mean {num(self.r_geo_mean)}, R_cross mean {num(self.r_cross_mean)})",
        ]
        lines += [f"why      {x}" for x in cause_lines(self.findings)]
        masked = (f"{self.beams_masked} of {self.beams_valid} valid beams "
                  f"({100.0 * self.beams_masked / self.beams_valid:.2f}%)"
                  if self.beams_valid else "0 beams")
        if self.map_source is not None:
            mc = self.map_counts
            fit = map_verdict(self.findings)
            lines.append(f"map      {self.map_source}: {mc.get('scans_with_map', 0)} scans "
                         f"tested against it, {mc.get('scans_without_pose', 0)} without a pose, "
                         f"{mc.get('scans_without_map', 0)} before the map"
                         + (f"; {fit}" if fit else ""))
        by = f" by {', '.join(self.mask_by)}" if self.mask_by else ""
        if self.gate_mode == "mask":
            how = f"{by} (gate.mode mask: published as no-return)" if self.mask_by else \
                " (no masking detector ran)"
        elif self.beams_masked:
            how = (f"{by} (in /sentinel/beams and the CSV; /scan_adapted keeps them: "
                   "-p gate.mode:=mask removes them)")
        else:
            how = by
        lines.append(f"mask     {masked} masked{how}")
        lines += [f"found    {x}" for x in detector_lines(self.findings)]
        if self.loc_scans:
            lines.append(f"pose     {self.loc_degenerate} of {self.loc_scans} scans do not fix "
                         f"the pose ({100.0 * self.loc_degenerate / self.loc_scans:.1f}%, "
                         f"localizability < 1)")
        if self.mode == MODE_CROSS:
            lines.append(
                f"depth    {self.depth_frames} frames on {self.depth_topic}, {self.depth_used} "
                f"used, {self.depth_unusable} unusable; extrinsic from {self.extrinsic_source}"
            )
        if self.bad_encodings:
            enc = ", ".join(f"{k} x{v}" for k, v in sorted(self.bad_encodings.items()))
            lines.append(f"encoding unsupported depth encodings: {enc}")
        if self.undecodable:
            bad = ", ".join(f"{k} x{v}" for k, v in sorted(self.undecodable.items()))
            lines.append(f"skipped  undecodable messages: {bad}")
        outs = []
        if self.out is not None:
            outs.append(f"{self.out} ({self.storage}, {self.messages_out} messages)")
        if self.csv is not None:
            outs.append(f"{self.csv}")
        if outs:
            lines.append("wrote    " + "; ".join(outs))
        lines.extend(("warning  " if i == 0 else "cause    ") + line
                     for i, line in enumerate(self.diagnosis))
        rt = self.realtime_factor
        lines.append(
            f"time     {self.wall_s:.2f} s wall"
            + (f", {rt:.0f}x real time" if math.isfinite(rt) else "")
        )
        return "\n".join(lines)


# --------------------------------------------------------------------------- setup


@dataclass
class ScoreSetup:
    """How a bag will be scored: resolved from the bag's topics, the parameters and the
    pre-pass (see :func:`prepare`)."""

    scan_topic: str
    mode: str
    mode_reason: str
    depth_topic: str | None = None
    camera_info_topic: str | None = None
    camera: CameraModel | None = None
    extrinsic: Transform | None = None
    extrinsic_source: str | None = None
    notes: list[str] = field(default_factory=list)
    # reference map: (GridMap or None, map topic or None, pose topic or None)
    map: tuple[Any, str | None, str | None] = (None, None, None)


def choose_kernels(params: Params, map_given: bool) -> str:
    """`sentinel score`'s kernel policy (also `sentinel batch`'s workers), applied before the
    first scan and returned ("numba" or "numpy" for "auto").

    Reading and writing the bag dominate the whole-scan scores, so numba's start-up (~0.6 CPU-s
    and ~120 MB) would not pay back there, and the numpy path gives the same numbers. The
    map-less detectors' grid work is 3-5x faster compiled and the map test against a
    building's map ~30x, so with either of them the compiled kernels are kept.
    ``SENTINEL_KERNELS`` in the environment overrides the choice.
    """
    from ..core import kernels

    choice = "auto" if wants_odometry(params) or map_given else "numpy"
    kernels.set_default(choice)
    return choice


def _first(bag: BagReader, topic: str, msgtype: str) -> tuple[RawMessage, Any] | None:
    """First decodable message on `topic` with type `msgtype`."""
    conns = [c for c in bag.connections_for([topic]) if bag.cdr_msgtype(c) == msgtype]
    for raw in bag.messages(conns):
        try:
            return raw, bag.deserialize(raw)
        except Exception:
            continue
    return None


def _tf_static_tree(bag: BagReader, topic: str) -> TfTree:
    tree = TfTree()
    conns = [c for c in bag.connections_for([topic]) if bag.cdr_msgtype(c) == MSGTYPES["tf"]]
    for raw in bag.messages(conns):
        try:
            msg = bag.deserialize(raw)
        except Exception:
            continue
        for _, tr in tfmsg_to_transforms(msg):
            tree.add(tr, static=True)
    return tree


def _check_topic_type(bag: BagReader, topic: str, msgtype: str, what: str) -> None:
    have = bag.topics().get(topic)
    if have is not None and have != msgtype:
        raise BagError(f"{what} topic {topic} in {bag.path} has type {have}, expected {msgtype}")


def prepare(bag: BagReader, params: Params, lidar_only: bool = False) -> ScoreSetup:
    """Resolve topics, mode, intrinsics and extrinsic for `bag` (the pre-pass).

    Raises BagError / ConfigError for a bag that cannot be scored as configured.
    """
    t = params.topics
    topics = bag.topics()
    counts = bag.message_counts()
    if t.scan not in topics:
        scans = sorted(k for k, v in topics.items() if v == MSGTYPES["scan"])
        hint = f" (LaserScan topics in the bag: {', '.join(scans)}; set topics.scan)" if scans \
            else " (the bag has no LaserScan topic)"
        raise BagError(f"scan topic {t.scan} not found in {bag.path}{hint}")
    _check_topic_type(bag, t.scan, MSGTYPES["scan"], "scan")
    if counts.get(t.scan, 0) == 0:
        raise BagError(f"scan topic {t.scan} in {bag.path} has no messages")
    first_scan = _first(bag, t.scan, MSGTYPES["scan"])
    if first_scan is None:
        raise BagError(f"no decodable scan on {t.scan} in {bag.path}")
    laser_frame = params.extrinsic.laser_frame or str(first_scan[1].header.frame_id).lstrip("/")

    # Mode.
    reason = ""
    if lidar_only:
        reason = "requested"
    elif not params.cross_modal.enabled:
        reason = "cross_modal.enabled is false"
    elif not t.depth:
        reason = "topics.depth is empty"
    elif counts.get(t.depth, 0) == 0:
        reason = f"no depth topic {t.depth} in the bag"
    if reason:
        setup = ScoreSetup(t.scan, MODE_LIDAR, reason)
        if reason != "requested":
            setup.notes.append(f"LiDAR-only mode: {reason}; R = R_geo")
        return setup

    # Cross-modal: depth encoding, intrinsics, extrinsic.
    _check_topic_type(bag, t.depth, MSGTYPES["image"], "depth")
    first_depth = _first(bag, t.depth, MSGTYPES["image"])
    if first_depth is None:
        raise BagError(f"no decodable image on depth topic {t.depth} in {bag.path}")
    encoding = str(first_depth[1].encoding)
    if encoding not in DEPTH_ENCODINGS:
        raise ConfigError(
            f"depth topic {t.depth} in {bag.path} has encoding '{encoding}' (supported: 16UC1, "
            f"32FC1); point topics.depth at a depth image or use --lidar-only"
        )
    if counts.get(t.camera_info, 0) == 0:
        raise BagError(
            f"depth topic {t.depth} is in {bag.path} but camera_info topic {t.camera_info} is "
            f"not (set topics.camera_info, or use --lidar-only)"
        )
    _check_topic_type(bag, t.camera_info, MSGTYPES["camera_info"], "camera_info")
    first_info = _first(bag, t.camera_info, MSGTYPES["camera_info"])
    if first_info is None:
        raise BagError(f"no decodable CameraInfo on {t.camera_info} in {bag.path}")
    camera = msg_to_camera(first_info[1])
    camera_frame = (
        params.extrinsic.camera_frame
        or camera.frame.lstrip("/")
        or str(first_depth[1].header.frame_id).lstrip("/")
    )

    e = params.extrinsic
    tree = _tf_static_tree(bag, t.tf_static) if e.source == SOURCE_TF else None
    extrinsic, source = resolve_extrinsic(params, tree.lookup if tree else None, laser_frame,
                                          camera_frame)
    if extrinsic is None:
        raise ConfigError(
            f"no transform from laser frame '{laser_frame}' to camera frame "
            f"'{camera_frame}' in {t.tf_static} of {bag.path}: set "
            f"extrinsic.source: parameters (or extrinsic.fallback_to_parameters: true) "
            f"with extrinsic.camera_in_laser_xyz/rpy, or use --lidar-only"
        )
    problem = camera_problem(camera, extrinsic)
    if problem:
        where = f"CameraInfo on {t.camera_info}" if "camera" in problem else f"extrinsic ({source})"
        raise ConfigError(f"{problem}: the {where} in {bag.path} cannot be used for projection "
                          f"(use --lidar-only)")
    setup = ScoreSetup(
        t.scan, MODE_CROSS, "", depth_topic=t.depth, camera_info_topic=t.camera_info,
        camera=camera, extrinsic=extrinsic, extrinsic_source=source,
    )
    if source == "parameters" and e.source == "tf_static":
        setup.notes.append(
            f"no '{laser_frame}' -> '{camera_frame}' chain in {t.tf_static}: extrinsic from "
            f"parameters"
        )
    return setup


# --------------------------------------------------------------------------- outputs


class _Outputs:
    """The added topics of the output bag (or nothing when there is no output bag)."""

    def __init__(self, writer: BagWriter | None, params: Params, bag: BagReader) -> None:
        self.writer = writer
        self.extra = (("profile", params.profile_label),)
        if writer is None:
            return
        t = params.topics
        existing = bag.topics()
        for topic in (t.scan_adapted, t.r_geo, t.r_cross, t.reliability, BEAMS_TOPIC):
            if topic in existing:
                raise BagError(
                    f"{bag.path} already contains {topic} (a scored bag?): score the original "
                    f"recording, or rename the output topics in the parameter file"
                )
        if existing.get(t.diagnostics, MSGTYPES["diagnostics"]) != MSGTYPES["diagnostics"]:
            raise BagError(
                f"{t.diagnostics} in {bag.path} has type {existing[t.diagnostics]}, "
                f"not {MSGTYPES['diagnostics']}: set topics.diagnostics"
            )
        keys = ["scan_adapted", "r_geo", "r_cross", "reliability", "diagnostics"]
        if params.detection.localizability.enabled:
            if t.localizability in existing:
                raise BagError(f"{bag.path} already contains {t.localizability} (a scored "
                               f"bag?): score the original recording")
            keys.append("localizability")
        keys.append("beams")
        if params.session_map.enabled:
            if REFLECTIONS_TOPIC in existing:
                raise BagError(f"{bag.path} already contains {REFLECTIONS_TOPIC} (a scored "
                               f"bag?): score the original recording")
            keys.append("reflections")
        # /diagnostics already in the bag: our statuses join that stream (a separate connection
        # unless the QoS matches), as on a live robot where many nodes publish there.
        self.conns = {
            key: writer.add_topic(output_topic(params, key), OUTPUT_TYPES[key],
                                  *((reflections_qos(),) if key == "reflections" else ()))
            for key in keys}
        self.messages = VerdictMessages(params)

    def write_reflections(self, grid: GridMap, bag_ns: int) -> None:
        conn = self.conns.get("reflections") if self.writer is not None else None
        if conn is not None:
            self.writer.write(conn, bag_ns, reflections_payload(grid))  # type: ignore[union-attr]

    def write(self, v: Verdict, bag_ns: int) -> None:
        w = self.writer
        if w is None:
            return
        conns = self.conns
        for key, payload in self.messages.payloads(v, extra=self.extra):
            w.write(conns[key], bag_ns, payload)


R_OVER_DEPTH = "scans after the first depth frame"
R_OVER_ALL = "scans (all: LiDAR-only)"


class _Stats:
    """Gate counts of scans and ticks apart; R statistics over the scans `r_over` names."""

    def __init__(self, cross: bool) -> None:
        self.cross = cross
        self.gate = {s.value: 0 for s in GateState}
        self.ticks = {s.value: 0 for s in GateState}
        self.n = 0
        self.r_sum = 0.0
        self.r_geo_sum = 0.0
        self.r_cross_sum = 0.0
        self.r_min = math.inf
        self.beams = 0
        self.valid = 0
        self.masked = 0
        self.loc_n = 0
        self.loc_degenerate = 0

    def add(self, v: Verdict) -> None:
        if v.kind is not VerdictKind.SCAN:
            self.ticks[v.gate.value] += 1
            return
        self.gate[v.gate.value] += 1
        self.beams += v.n_beams
        self.valid += v.n_valid
        if v.mask is not None:
            self.masked += int(np.count_nonzero(v.mask))
        loc = result_of(v.detection)
        if loc is not None and not math.isnan(loc.score):
            self.loc_n += 1
            self.loc_degenerate += loc.score < 1.0
        if self.cross and REASON_NO_DEPTH in v.reason.split("; "):
            return  # R_cross 0 by rule before the first depth frame: not the scan's quality
        self.n += 1
        self.r_sum += v.r
        self.r_geo_sum += v.r_geo
        self.r_cross_sum += v.r_cross
        self.r_min = min(self.r_min, v.r)

    def fill(self, res: ScoreResult, cross: bool) -> None:
        res.gate = dict(self.gate)
        res.watchdog_gate = dict(self.ticks)
        res.r_over = R_OVER_DEPTH if cross else R_OVER_ALL
        res.r_scans = self.n
        res.beams, res.beams_valid, res.beams_masked = self.beams, self.valid, self.masked
        res.loc_scans, res.loc_degenerate = self.loc_n, self.loc_degenerate
        if not self.n:
            return
        res.r_min = self.r_min
        res.r_mean = self.r_sum / self.n
        res.r_geo_mean = self.r_geo_sum / self.n
        res.r_cross_mean = self.r_cross_sum / self.n if cross else math.nan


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
    grid, map_topic, map_source = _resolve_map(map_spec)

    with BagReader(in_path) as bag:
        setup = prepare(bag, params, lidar_only=lidar_only)
        if map_topic is not None:
            _check_map_topic(bag, map_topic)
        if pose_topic is not None:
            _check_pose_topic(bag, pose_topic)
        setup.map = (grid, map_topic, pose_topic)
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
    return res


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
    engine = Engine(params, setup.camera, setup.extrinsic) if cross else Engine(params)
    driver = Driver(engine)
    grid, map_topic, pose_topic = setup.map
    aware = None
    if grid is not None or map_topic is not None:
        aware = MapAware(engine, grid=grid, map_topic=map_topic, pose_topic=pose_topic)
    session = SessionLayer.create(engine, params, map_given=aware is not None)
    # the map-less detectors read the odom pose from the bag's TF (with a map only those
    # that run beside it, `when_map`); so does the session map without a map
    odom = OdomFeed(session or engine) \
        if wants_odometry(params, with_map=aware is not None) \
        or (session is not None and aware is None) else None
    tf_type, tf_topics = MSGTYPES["tf"], {params.topics.tf: False, params.topics.tf_static: True}
    outputs = _Outputs(writer, params, bag)
    stats = _Stats(cross)
    scan_type, image_type, info_type = MSGTYPES["scan"], MSGTYPES["image"], MSGTYPES["camera_info"]
    scan_topic, depth_topic, info_topic = setup.scan_topic, setup.depth_topic, \
        setup.camera_info_topic

    offset: int | None = None  # bag time - header stamp of the last decoded scan (ns)
    last_scan: Scan | None = None
    seen_bad_enc: set[str] = set()

    def emit(verdicts: list[Verdict], bag_ns: int | None, off: int) -> None:
        for v in verdicts:
            at = bag_ns if bag_ns is not None and v.kind is VerdictKind.SCAN else v.stamp_ns + off
            outputs.write(v, at)
            if sink is not None:
                sink.write(v)
            stats.add(v)
            if on_verdict is not None:
                on_verdict(v)

    def undecodable(topic: str) -> None:
        res.undecodable[topic] = res.undecodable.get(topic, 0) + 1

    # Only the messages the run reads, unless each one is to be copied: the others would be
    # read for nothing (an MCAP input's chunks are copied as they are, see BagWriter).
    wanted = None
    if not copy_each:
        topics = {scan_topic}
        if cross:
            topics |= {depth_topic, info_topic}
        if aware is not None or odom is not None:
            topics |= set(tf_topics)
        if aware is not None:
            topics |= {aware.map_topic, aware.pose_topic}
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
            if odom is not None and topic in tf_topics \
                    and bag.cdr_msgtype(raw.connection) == tf_type:
                # a broken TF message is skipped: the scans it would have served say so
                with contextlib.suppress(Exception):
                    odom.on_tf(tfmsg_to_transforms(bag.deserialize(raw)),
                               static=tf_topics[topic])
            if aware is not None and not is_scan and _feed_map_input(aware, bag, raw, topic,
                                                                     tf_topics, tf_type):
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
                # The ticks strictly before the scan in bounded chunks (the driver); a scan
                # exactly at a tick's time prevents it.
                map_note = aware.before_scan(scan) if aware is not None and not reason else ""
                if odom is not None and not reason:
                    odom.set_laser_frame(scan.frame)  # the mount is base -> the scan's frame
                verdicts: list[Verdict] = []
                for chunk in driver.feed_iter(ScanEvent(scan)):  # the scan's comes last
                    emit(verdicts, None, prev_off)
                    verdicts = chunk
                if map_note:
                    v = verdicts[-1]
                    verdicts[-1] = dataclasses.replace(v, reason="; ".join(
                        r for r in (v.reason, map_note) if r))
                if reason:
                    verdicts[-1] = dataclasses.replace(
                        verdicts[-1], reason=verdicts[-1].reason.replace(_EMPTY_SCAN, reason, 1)
                    )
                else:
                    offset, last_scan = now - scan.stamp_ns, scan
                if offset is None:
                    offset = prev_off
                emit(verdicts[:-1], None, prev_off)
                emit(verdicts[-1:], now, prev_off)
                if session is not None and not reason:
                    session.after_scan(verdicts[-1])  # scored first: never its own map
                    grid_out = session.take_reflections()
                    if grid_out is not None:
                        outputs.write_reflections(grid_out, now)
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
                driver.feed(DepthEvent(frame))
            elif cross and topic == info_topic and bag.cdr_msgtype(raw.connection) == info_type:
                try:
                    camera = msg_to_camera(bag.deserialize(raw))
                except Exception:
                    undecodable(topic)
                    continue
                driver.feed(CameraEvent(camera))
        if offset is not None:
            for ticks in driver.feed_iter(ClockEvent(bag.end_ns - offset)):
                emit(ticks, None, offset)
        if wanted is not None:
            res.messages_in = bag.message_count  # every message, read or not
    finally:
        bar.update(pending)
        bar.close()

    c = engine.counters
    res.scans = c.scans
    res.watchdog = c.watchdog_ticks
    res.malformed = c.malformed_scans
    res.depth_frames = c.depth_frames
    res.depth_used = c.depth_used
    res.depth_unusable = c.depth_unusable
    stats.fill(res, cross)
    if aware is not None:
        res.map_counts = aware.counts.as_dict()


_POSE_TYPES = ("geometry_msgs/msg/PoseWithCovarianceStamped", MSGTYPES["odometry"])


def _resolve_map(spec: str | Path | GridMap | None
                 ) -> tuple[GridMap | None, str | None, str | None]:
    """(grid, topic, description) of a map argument; MapError for a bad map file."""
    if spec is None:
        return None, None, None
    if isinstance(spec, GridMap):
        return spec, None, f"a {spec.width}x{spec.height} grid"
    text = str(spec)
    if is_map_topic(text):
        return None, text, f"topic {text}"
    grid = load_map_file(text)
    return grid, None, f"{text} ({grid.width}x{grid.height} cells at {grid.resolution_m:g} m)"


def _check_map_topic(bag: BagReader, topic: str) -> None:
    have = bag.topics().get(topic)
    if have is None:
        grids = sorted(k for k, v in bag.topics().items() if v == OCCUPANCY_GRID)
        hint = f" (OccupancyGrid topics: {', '.join(grids)})" if grids else \
            " (the bag has no OccupancyGrid topic; give a map file instead)"
        raise BagError(f"map topic {topic} not found in {bag.path}{hint}")
    if have != OCCUPANCY_GRID:
        raise BagError(f"map topic {topic} in {bag.path} has type {have}, expected "
                       f"{OCCUPANCY_GRID}")


def _check_pose_topic(bag: BagReader, topic: str) -> None:
    have = bag.topics().get(topic)
    if have is None:
        raise BagError(f"pose topic {topic} not found in {bag.path}")
    if have not in _POSE_TYPES:
        raise BagError(f"pose topic {topic} in {bag.path} has type {have}, expected "
                       f"{' or '.join(_POSE_TYPES)}")


def _feed_map_input(aware: MapAware, bag: BagReader, raw: RawMessage, topic: str,
                    tf_topics: dict[str, bool], tf_type: str) -> bool:
    """Hand a /tf, /tf_static, map or pose message to `aware`; True if it was one (a bad
    message of these is skipped: the scans it would have served say so in their reason)."""
    msgtype = bag.cdr_msgtype(raw.connection)
    if topic in tf_topics and msgtype == tf_type:
        try:
            aware.on_tf(tfmsg_to_transforms(bag.deserialize(raw)), static=tf_topics[topic])
        except Exception:
            return True
        return True
    if topic == aware.map_topic and msgtype == OCCUPANCY_GRID:
        try:
            aware.on_map(grid_from_msg(bag.deserialize(raw)))
        except Exception:
            return True
        return True
    if topic == aware.pose_topic and msgtype in _POSE_TYPES:
        try:
            msg = bag.deserialize(raw)
            pose = odometry_to_pose(msg)
            child = getattr(msg, "child_frame_id", None)
            aware.on_pose(pose, str(msg.header.frame_id), str(child) if child else None)
        except Exception:
            return True
        return True
    return False


def _counted(it: Iterator[RawMessage], res: ScoreResult) -> Iterator[RawMessage]:
    for raw in it:
        res.messages_in += 1
        yield raw
