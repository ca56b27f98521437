"""What a `sentinel score` run did: :class:`ScoreResult` (counts, R statistics, findings) and its
one-screen summary, and :class:`ScoreStats`, which gathers the counts verdict by verdict."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..core.detectors.localizability import result_of
from ..core.fusion import REASON_NO_DEPTH
from ..types import CameraModel, GateState, Transform, Verdict, VerdictKind
from .findings import cause_lines, detector_lines, map_verdict

__all__ = ["MODE_CROSS", "MODE_LIDAR", "R_OVER_ALL", "R_OVER_DEPTH", "ScoreResult", "ScoreStats"]

MODE_CROSS = "cross-modal"
MODE_LIDAR = "lidar-only"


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
    # what the hot paths ran on, where the scorer chose (`sentinel score`); "" otherwise
    kernels: str = ""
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
            + (f"; kernels: {self.kernels}" if self.kernels else "")
        )
        return "\n".join(lines)



R_OVER_DEPTH = "scans after the first depth frame"
R_OVER_ALL = "scans (all: LiDAR-only)"


class ScoreStats:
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

