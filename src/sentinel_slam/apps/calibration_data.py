"""The clean recordings as the calibration sees them, and R and the gate replayed over them.

Each clean bag is scored once by the engine (online adaptation off, so the statistics are the
scans' own); per verdict the calibration keeps what its constants act on: the validity v, the
variance model's dispersion q and the valid-beam count of each scan, its R_cross, and the scan
period the gate knew (all carried by the engine's verdicts). Under a candidate parameter set R
and the gate's states then follow without scoring a scan again
(:mod:`sentinel_slam.core.rescoring`, the engine's own formulas and gate rules), which is what
the learning rule and its leave-one-bag-out estimate need thousands of times.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.rescoring import GATE_VALUES, fuse_rows, gate_counts, r_geo_rows, replay_gate
from ..core.scale import model_limit
from ..errors import InputError
from ..params import Params
from ..types import GateState, Verdict, VerdictKind

__all__ = [
    "BagStats",
    "VerdictCollector",
    "collect",
    "engine_share",
    "not_passed_share",
    "pooled_share",
    "replay",
    "scores",
]

Log = Callable[[str], None]


@dataclass(frozen=True, eq=False)
class BagStats:
    """One clean recording as the calibration sees it: one row per verdict, in time order.

    Scan rows carry the validity v, the base model's dispersion q, the number of valid beams,
    whether the scan could be scored, and R_cross (NaN in LiDAR-only mode); watchdog rows are
    marked by `is_tick` (their R is 0 whatever the constants). `period_ns` is the scan period the
    engine's gate knew at each row (``Verdict.gate_period_ns``: 0 with counts in frames or
    before a period is known), for gates whose counts are given in seconds.
    """

    name: str
    is_tick: np.ndarray
    validity: np.ndarray
    dispersion: np.ndarray
    n_valid: np.ndarray
    usable: np.ndarray
    r_cross: np.ndarray
    lidar_only: bool
    spacing_s: np.ndarray  # positive spacings of consecutive scan stamps
    period_ns: np.ndarray | None = None

    @property
    def scans(self) -> int:
        return int(np.count_nonzero(~self.is_tick))

    def scan_rows(self) -> np.ndarray:
        return ~self.is_tick

    def split(self, fraction: float) -> tuple[BagStats, BagStats]:
        """(first part, rest) at `fraction` of the scans (by time), e.g. to train on one part
        of a recording and measure on the other."""
        idx = np.flatnonzero(~self.is_tick)
        if idx.size < 2:
            raise InputError(f"{self.name}: too few scans to split")
        cut = int(idx[max(1, min(idx.size - 1, round(fraction * idx.size)))])

        def part(sl: slice, tag: str) -> BagStats:
            return dataclasses.replace(
                self, name=f"{self.name}[{tag}]", is_tick=self.is_tick[sl],
                validity=self.validity[sl], dispersion=self.dispersion[sl],
                n_valid=self.n_valid[sl], usable=self.usable[sl], r_cross=self.r_cross[sl],
                period_ns=None if self.period_ns is None else self.period_ns[sl],
            )

        return part(slice(0, cut), f":{fraction:g}"), part(slice(cut, None), f"{fraction:g}:")


class VerdictCollector:
    """Collects, per verdict of an engine run, what the calibration replays: the geometric
    terms of each scan (validity, dispersion, valid beams), its R_cross, its stamp, and the
    scan period the gate knew at that row (a callable to hand each verdict to). Everything
    comes from the verdict itself, as the engine scored it."""

    def __init__(self, params: Params | None = None) -> None:
        self.params = params
        self.rows: list[tuple[bool, float, float, int, bool, float]] = []
        self.stamps: list[int] = []
        self.periods: list[int] = []

    def __call__(self, v: Verdict) -> None:
        self.periods.append(int(v.gate_period_ns))
        if v.kind is VerdictKind.WATCHDOG:
            self.rows.append((True, 0.0, 0.0, 0, False, math.nan))
            return
        # a scan the engine could not interpret has no valid beam, so this also leaves it out
        usable = v.n_valid >= 2
        self.rows.append((False, v.validity, v.dispersion, v.n_valid, usable, v.r_cross))
        self.stamps.append(int(v.stamp_ns))


def collect(
    bags: Sequence[str | Path],
    params: Params,
    *,
    lidar_only: bool = False,
    progress: bool | None = None,
    log: Log | None = None,
) -> list[BagStats]:
    """Score each clean bag once with `params` (online adaptation off, so the statistics are
    the scans' own) and keep what the calibration needs."""
    from .scoring import MODE_LIDAR, score_bag  # the bag layer stays out of the core path

    base = params.with_values({"adaptation.enabled": False})
    out = []
    for bag in bags:
        col = VerdictCollector(base)
        res = score_bag(bag, None, base, lidar_only=lidar_only, progress=progress,
                        on_verdict=col, log=log)
        if res.scans == 0:
            raise InputError(f"{bag}: no scans on {res.scan_topic}")
        rows = col.rows
        cross = res.mode != MODE_LIDAR
        stamps = np.asarray(col.stamps, dtype=np.int64)
        d = np.diff(stamps) * 1e-9
        out.append(BagStats(
            name=Path(bag).name,
            is_tick=np.array([r[0] for r in rows], dtype=bool),
            validity=np.array([r[1] for r in rows]),
            dispersion=np.array([r[2] for r in rows]),
            n_valid=np.array([r[3] for r in rows], dtype=np.int64),
            usable=np.array([r[4] for r in rows], dtype=bool),
            r_cross=np.array([r[5] if cross else math.nan for r in rows]),
            lidar_only=not cross,
            spacing_s=d[d > 0],
            period_ns=np.asarray(col.periods, dtype=np.int64),
        ))
    return out


# --------------------------------------------------------------------------- scoring replay


def scores(stats: BagStats, params: Params) -> np.ndarray:
    """R per row (0 for ticks) under `params`' constants, from the stored per-scan statistics;
    the engine's formulas (online adaptation not modelled)."""
    g = params.geometric
    r_geo = r_geo_rows(stats.validity, stats.dispersion, stats.n_valid, alpha=g.alpha,
                       limit=model_limit(g), validity_floor=g.validity_floor)
    r_cross = None if stats.lidar_only else np.nan_to_num(stats.r_cross, nan=0.0)
    return fuse_rows(r_geo, r_cross, params.fusion.beta, ~stats.is_tick)


def replay(stats: BagStats, params: Params) -> np.ndarray:
    """Gate state per row (as GateState values) replaying the gate over the recomputed R
    (with counts in seconds, at the period the engine knew at each row; without the periods,
    the frame counts)."""
    gp = params.gate
    counts = gate_counts(gp, stats.period_ns, stats.is_tick.shape[0])
    return GATE_VALUES[replay_gate(scores(stats, params), gp.pass_above, gp.reject_below, counts)]


def not_passed_share(stats: BagStats, params: Params) -> dict[str, float]:
    """Share of clean scans the gate does not pass: `total`, split into `score` (the scan's own
    R <= pass_above) and `hysteresis` (R passes but the gate is still in REJECT, e.g. after a
    watchdog dropout)."""
    r = scores(stats, params)
    state = replay(stats, params)
    rows = stats.scan_rows()
    n = int(np.count_nonzero(rows))
    if n == 0:
        return {"total": math.nan, "score": math.nan, "hysteresis": math.nan, "scans": 0}
    notp = state[rows] != GateState.PASS.value
    own = r[rows] <= params.gate.pass_above
    return {
        "total": float(np.count_nonzero(notp)) / n,
        "score": float(np.count_nonzero(notp & own)) / n,
        "hysteresis": float(np.count_nonzero(notp & ~own)) / n,
        "scans": n,
    }


def pooled_share(stats: Sequence[BagStats], params: Params) -> dict[str, float]:
    shares = [not_passed_share(s, params) for s in stats]
    n = sum(int(x["scans"]) for x in shares)
    out = {k: sum(x[k] * x["scans"] for x in shares) / n for k in ("total", "score",
                                                                   "hysteresis")}
    out["scans"] = float(n)
    return out


def engine_share(
    bags: Sequence[str | Path], params: Params, *, lidar_only: bool, progress: bool | None
) -> dict[str, float]:
    """Share of clean scans not passed with `params`, run through the real engine (online
    adaptation included, when the profile enables it)."""
    from .scoring import score_bag

    n = notp = own = 0
    for bag in bags:
        def on(v: Verdict) -> None:
            nonlocal n, notp, own
            if v.kind is VerdictKind.SCAN:
                n += 1
                if v.gate is not GateState.PASS:
                    notp += 1
                    own += v.r <= params.gate.pass_above
        score_bag(bag, None, params, lidar_only=lidar_only, progress=progress, on_verdict=on)
    if n == 0:
        return {}
    return {"total": notp / n, "score": own / n, "hysteresis": (notp - own) / n,
            "scans": float(n)}
