"""Offline batch scoring: vectorised R_geo over many scans, then the gate in sequence.

LiDAR-only (R = R_geo, reason "lidar-only"), and value-for-value identical to feeding the same
scans one by one into a LiDAR-only :class:`~.engine.Engine`, watchdog ticks included: R_geo is
computed by the same (S, N) kernel, and the watchdog, gate and (optional) degradation noise are
the engine's own classes stepped in the same order.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..errors import InputError
from ..params import DEFAULT_PROFILE, Params, get_profile
from ..types import GateState, Scan
from .engine import REASON_LIDAR_ONLY, REASON_TIMEOUT
from .gate import Gate, adapt_ranges
from .geometric import REASON_RANGES, effective_limits, geometric_rows_full, scan_problem
from .scale import DispersionBaseline, may_learn, model_limit, validity_term, variance_score
from .verdict_table import VerdictTable
from .watchdog import Watchdog

__all__ = ["score_batch"]

# Rows per kernel call: the float64 temporaries (~0.5 MB at 1800 beams) stay in cache and are
# recycled by the allocator; 512-row chunks were 3-4x slower per scan (page faults).
_CHUNK_ROWS = 32


def _scans_from_array(
    ranges: np.ndarray,
    stamps_ns: Sequence[int] | np.ndarray | None,
    angle_min: float,
    angle_increment: float | None,
    range_min: float | None,
    range_max: float | None,
    scan_time: float,
) -> list[Scan]:
    if ranges.ndim != 2:
        raise InputError(f"score_batch: ranges must be an (S, N) array, got shape {ranges.shape}")
    s, n = ranges.shape
    if range_min is None or range_max is None:
        raise InputError("score_batch: range_min and range_max are needed with an array input")
    if stamps_ns is None:
        stamps = np.zeros(s, dtype=np.int64)
    else:
        stamps = np.asarray(stamps_ns, dtype=np.int64)
        if stamps.shape != (s,):
            raise InputError(f"score_batch: {s} scans but {stamps.size} stamps")
    inc = angle_increment if angle_increment is not None else (2.0 * math.pi / n if n else 0.0)
    return [
        Scan(ranges=ranges[i], angle_min=angle_min, angle_increment=inc, range_min=range_min,
             range_max=range_max, stamp_ns=int(stamps[i]), scan_time=scan_time)
        for i in range(s)
    ]


def score_batch(
    scans_or_ranges: Sequence[Scan] | np.ndarray,
    params: Params | None = None,
    *,
    stamps_ns: Sequence[int] | np.ndarray | None = None,
    angle_min: float = -math.pi,
    angle_increment: float | None = None,
    range_min: float | None = None,
    range_max: float | None = None,
    scan_time: float = 0.0,
    with_adapted: bool = False,
    end_ns: int | None = None,
) -> VerdictTable:
    """Score a sequence of scans (LiDAR-only) as a LiDAR-only Engine would, but vectorised.

    Input: a list of Scans (any mix of lengths; scans of equal length are scored together), or
    an (S, N) array of ranges with the shared metadata given as keywords (`angle_increment`
    defaults to 2 pi / N; without `stamps_ns` every stamp is 0 and the watchdog never fires).
    `end_ns` adds the watchdog ticks due up to it, like ``Engine.finish(end_ns)``.
    `with_adapted` also computes the /scan_adapted ranges (same seeded noise as the engine).
    Returns one row per verdict (scans and watchdog ticks, in time order); a scan row's
    :attr:`~.verdict_table.VerdictTable.scan_index` is the index of its input scan.
    """
    p = params if params is not None else get_profile(DEFAULT_PROFILE)
    if isinstance(scans_or_ranges, np.ndarray):
        scans = _scans_from_array(scans_or_ranges, stamps_ns, angle_min, angle_increment,
                                  range_min, range_max, scan_time)
    else:
        scans = list(scans_or_ranges)
        if stamps_ns is not None:
            raise InputError("score_batch: stamps_ns is only for an array input")
    s = len(scans)
    g = p.geometric
    r_geo = np.zeros(s)
    validity = np.zeros(s)
    variance = np.zeros(s)
    n_valid = np.zeros(s, dtype=np.int64)
    n_beams = np.zeros(s, dtype=np.int64)
    dispersion = np.zeros(s)
    limit = model_limit(g)
    problems = [scan_problem(sc, g) for sc in scans]
    valid_rows: list[np.ndarray | None] = [None] * s

    groups: dict[int, list[int]] = {}
    for i, (sc, prob) in enumerate(zip(scans, problems, strict=True)):
        rng_arr = sc.ranges
        n_beams[i] = rng_arr.shape[0] if rng_arr.ndim == 1 else rng_arr.size
        if prob:
            if with_adapted:
                valid_rows[i] = np.zeros(int(n_beams[i]), dtype=bool)
        else:
            groups.setdefault(int(n_beams[i]), []).append(i)
    for idx in groups.values():
        for k in range(0, len(idx), _CHUNK_ROWS):
            rows = np.asarray(idx[k:k + _CHUNK_ROWS])
            x = np.stack([scans[i].ranges for i in rows]).astype(np.float64)
            lims = np.array([effective_limits(scans[i], g) for i in rows])
            rg, v, var, nv, valid, q = geometric_rows_full(
                x, lims[:, :1], lims[:, 1:], g.alpha, limit,
                variance_model=g.variance_model, validity_floor=g.validity_floor,
            )
            r_geo[rows], validity[rows], variance[rows], n_valid[rows] = rg, v, var, nv
            dispersion[rows] = q
            if with_adapted:
                for j, i in enumerate(rows):
                    valid_rows[i] = valid[j]

    gate = Gate(p.gate)
    watchdog = Watchdog(p.watchdog)
    # The online baseline (for real buildings) makes s depend on earlier verdicts: R_geo is
    # then finished scan by scan with the engine's own expressions on 1-element rows
    # (bit-identical).
    baseline = DispersionBaseline(p.adaptation, limit)
    v_term = validity_term(validity, g.validity_floor)
    rng = np.random.Generator(np.random.PCG64(p.gate.seed))
    out_stamp: list[int] = []
    out_index: list[int] = []
    out_gate: list[GateState] = []
    adapted: list[np.ndarray | None] = []

    timed = gate.timed  # counts in seconds follow the watchdog's period, as in the engine

    def tick(t: int) -> None:
        out_stamp.append(t)
        out_index.append(-1)
        if timed:
            gate.set_period_ns(watchdog.nominal_period_ns())
        out_gate.append(gate.step(0.0))
        adapted.append(None)

    use_watchdog = stamps_ns is not None or not isinstance(scans_or_ranges, np.ndarray)
    for i, sc in enumerate(scans):
        stamp = int(sc.stamp_ns)
        if use_watchdog:
            for t in watchdog.due(stamp, inclusive=False):
                tick(t)
        if baseline.enabled and not problems[i]:
            sl = slice(i, i + 1)
            s_i = variance_score(dispersion[sl], baseline.limit(), n_valid[sl])
            r_geo[sl] = np.minimum(g.alpha * v_term[sl] + (1.0 - g.alpha) * s_i, 1.0)
        if timed:
            gate.set_period_ns(watchdog.nominal_period_ns())
        state = gate.step(float(r_geo[i]))
        if baseline.enabled:
            learn = may_learn(
                params=p.adaptation, warming=baseline.warming,
                usable=not problems[i] and n_valid[i] >= 2, validity=float(validity[i]),
                gate=state, r_cross=None,
            )
            baseline.observe(stamp, float(dispersion[i]), learn=learn)
        out_stamp.append(stamp)
        out_index.append(i)
        out_gate.append(state)
        if with_adapted:
            if problems[i] == REASON_RANGES:
                adapted.append(None)
            else:
                adapted.append(adapt_ranges(state, sc.ranges, valid_rows[i], p.gate, rng))
        if use_watchdog or timed:
            watchdog.on_scan(sc)  # (without stamps only its period is used: no tick is due)
    if end_ns is not None and use_watchdog:
        for t in watchdog.due(int(end_ns), inclusive=True):
            tick(t)

    index = np.asarray(out_index, dtype=np.int64)
    is_scan = index >= 0
    sel = index[is_scan]

    def column(values: np.ndarray) -> np.ndarray:
        col = np.zeros(index.shape[0], dtype=values.dtype)
        col[is_scan] = values[sel]
        return col

    rg_col = column(r_geo)
    reasons = tuple(
        REASON_TIMEOUT if j < 0 else "; ".join(r for r in (problems[j], REASON_LIDAR_ONLY) if r)
        for j in out_index
    )
    return VerdictTable.from_columns(
        stamp_ns=np.asarray(out_stamp, dtype=np.int64),
        r_geo=rg_col,
        r_cross=np.zeros(index.shape[0]),
        r=rg_col.copy(),
        validity=column(validity),
        variance=column(variance),
        n_beams=column(n_beams),
        n_valid=column(n_valid),
        gate=np.asarray([g.value for g in out_gate] or np.zeros(0, np.str_)),
        reason=np.asarray(reasons or np.zeros(0, np.str_)),
        watchdog=~is_scan,
        adapted=adapted if with_adapted else None,
    )
