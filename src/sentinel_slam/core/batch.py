"""Offline batch scoring: vectorised R_geo over many scans, then the gate over the rows.

LiDAR-only (R = R_geo, reason "lidar-only"), and value-for-value identical to feeding the same
scans one by one into a LiDAR-only :class:`~.engine.Engine`, watchdog ticks included: R_geo is
computed by the same (S, N) kernel, the rows (scans and the watchdog's ticks) follow the
engine's own Watchdog, and the gate is replayed over them by :mod:`.rescoring` (the Gate's
rules) with the counts the engine would have in force. With the online dispersion baseline R_geo
depends on earlier gate states, so then the engine's Gate and baseline are stepped row by row in
the engine's order. The degradation noise is the engine's (same seed, same draws).

Scope: whole-scan scores only. The per-beam detectors do not run (no mask, no detector results,
`n_masked` 0); where they would change a whole-scan column, the settings are refused with a
:class:`~..errors.ConfigError` instead of being ignored: ``detection.localizability.degrade``
with the localizability detector on (it caps the gate), and ``gate.mode: mask`` with a masking
detector that runs without a map when the published ranges are asked for. Score those with the
Engine (``sentinel score``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..errors import ConfigError, InputError
from ..params import DEFAULT_PROFILE, Params, get_profile
from ..types import GateState, Scan
from .detectors import build_detectors
from .engine import REASON_LIDAR_ONLY, REASON_TIMEOUT
from .gate import Gate, adapt_ranges
from .geometric import REASON_RANGES, effective_limits, geometric_rows_full, scan_problem
from .rescoring import GATE_VALUES, gate_codes, gate_counts, r_geo_rows, replay_gate
from .scale import DispersionBaseline, may_learn, model_limit
from .verdict_table import VerdictTable
from .watchdog import Watchdog

__all__ = ["score_batch", "unimplemented"]

# Rows per kernel call: the float64 temporaries (~0.5 MB at 1800 beams) stay in cache and are
# recycled by the allocator; 512-row chunks were 3-4x slower per scan (page faults).
_CHUNK_ROWS = 32
_STATES = (GateState.PASS, GateState.DEGRADED, GateState.REJECT)  # by rescoring code


def unimplemented(params: Params, with_adapted: bool = False) -> str:
    """Why `params` cannot be scored by :func:`score_batch` as the Engine would ("" if it
    can): a detector that runs without a map and would change the gate state or, with
    `with_adapted`, the published ranges."""
    degrade = bool(params.detection.localizability.degrade)
    mask = with_adapted and params.gate.mode == "mask"
    if not (degrade or mask):
        return ""
    running = [d for d in build_detectors(params) if not getattr(d, "needs_map", False)]
    if degrade and any(d.name == "localizability" for d in running):
        return ("detection.localizability.degrade caps the gate by the localizability "
                "detector, which score_batch does not run")
    masking = [d.name for d in running if d.masks]
    if mask and masking:
        return (f"gate.mode: mask publishes the scan less the beams of {', '.join(masking)}, "
                "detectors score_batch does not run")
    return ""


def _schedule(scans: Sequence[Scan], p: Params, use_watchdog: bool, end_ns: int | None
              ) -> tuple[list[int], list[int], list[int]]:
    """The verdict rows in the engine's order: (scan index, -1 for a watchdog tick; stamp;
    the scan period a gate with counts in seconds is set from before the row, else 0)."""
    watchdog = Watchdog(p.watchdog)
    timed = Gate(p.gate).timed
    index: list[int] = []
    stamps: list[int] = []
    periods: list[int] = []

    def row(i: int, t: int) -> None:
        index.append(i)
        stamps.append(t)
        periods.append((watchdog.nominal_period_ns() or 0) if timed else 0)

    for i, sc in enumerate(scans):
        stamp = int(sc.stamp_ns)
        if use_watchdog:
            for t in watchdog.due(stamp, inclusive=False):
                row(-1, t)
        row(i, stamp)
        if use_watchdog or timed:
            watchdog.on_scan(sc)  # (without stamps only its period is used: no tick is due)
    if end_ns is not None and use_watchdog:
        for t in watchdog.due(int(end_ns), inclusive=True):
            row(-1, t)
    return index, stamps, periods


def _gate_with_baseline(
    scans: Sequence[Scan], p: Params, index: np.ndarray, periods: list[int],
    problems: list[str], baseline: DispersionBaseline, r_geo: np.ndarray,
    validity: np.ndarray, dispersion: np.ndarray, n_valid: np.ndarray,
) -> np.ndarray:
    """Gate codes per row with the online baseline: R_geo of each scan is finished with the
    limit learned so far (in place, by the core's expressions on 1-element rows, so
    bit-identical), then the gate steps and the baseline learns, as in the engine."""
    g = p.geometric
    gate = Gate(p.gate)
    timed = gate.timed
    states: list[GateState] = []
    for i, period in zip(index.tolist(), periods, strict=True):
        if timed:
            gate.set_period_ns(period or None)
        if i < 0:
            states.append(gate.step(0.0))
            continue
        if not problems[i]:
            sl = slice(i, i + 1)
            r_geo[sl] = r_geo_rows(validity[sl], dispersion[sl], n_valid[sl], alpha=g.alpha,
                                   limit=baseline.limit(), validity_floor=g.validity_floor)
        state = gate.step(float(r_geo[i]))
        learn = may_learn(
            params=p.adaptation, warming=baseline.warming,
            usable=not problems[i] and n_valid[i] >= 2, validity=float(validity[i]),
            gate=state, r_cross=None,
        )
        baseline.observe(int(scans[i].stamp_ns), float(dispersion[i]), learn=learn)
        states.append(state)
    return gate_codes(states)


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
    :attr:`~.verdict_table.VerdictTable.scan_index` is the index of its input scan. Raises
    ConfigError for the detector settings it does not implement (module docstring).
    """
    p = params if params is not None else get_profile(DEFAULT_PROFILE)
    why = unimplemented(p, with_adapted)
    if why:
        raise ConfigError(f"score_batch: {why}; score with the Engine (sentinel score) or "
                          "switch it off")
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

    use_watchdog = stamps_ns is not None or not isinstance(scans_or_ranges, np.ndarray)
    out_index, out_stamp, periods = _schedule(scans, p, use_watchdog, end_ns)
    index = np.asarray(out_index, dtype=np.int64)
    baseline = DispersionBaseline(p.adaptation, limit)
    if baseline.enabled:
        codes = _gate_with_baseline(scans, p, index, periods, problems, baseline, r_geo,
                                    validity, dispersion, n_valid)
    else:
        r_rows = np.where(index >= 0, r_geo[np.maximum(index, 0)], 0.0)
        counts = gate_counts(p.gate, periods if Gate(p.gate).timed else None, index.size)
        codes = replay_gate(r_rows, p.gate.pass_above, p.gate.reject_below, counts)
    adapted: list[np.ndarray | None] = []
    if with_adapted:
        rng = np.random.Generator(np.random.PCG64(p.gate.seed))
        mask_mode = p.gate.mode == "mask"
        for j, c in zip(out_index, codes.tolist(), strict=True):
            state = _STATES[c]
            if j < 0 or problems[j] == REASON_RANGES:
                adapted.append(None)
            elif mask_mode and state is not GateState.REJECT:
                adapted.append(scans[j].ranges)  # no detector runs: nothing is masked
            else:
                adapted.append(adapt_ranges(state, scans[j].ranges, valid_rows[j], p.gate, rng))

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
        gate=GATE_VALUES[codes],
        reason=np.asarray(reasons or np.zeros(0, np.str_)),
        watchdog=~is_scan,
        adapted=adapted if with_adapted else None,
    )
