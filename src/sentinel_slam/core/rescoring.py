"""R and the gate replayed over tables of per-scan scores, vectorised.

What calibration, the batch scorer and the sensitivity sweep share: once the engine has scored a
stream, the quantities its constants act on are fixed per verdict row (the validity v, the
variance model's dispersion q, the number of valid beams, the held R_cross, the scan period the
gate knew). R_geo, R and the gate's states under other constants follow from those columns
without scoring a scan again:

    s     = max(0, 1 - q / limit)                  (0 with fewer than two valid beams)
    R_geo = min(alpha * min(1, v / f) + (1 - alpha) * s, 1)
    R     = min(beta * R_geo + (1 - beta) * R_cross, 1)   (R = R_geo LiDAR-only; 0 for a tick)

with the core's own expressions (:mod:`.scale`), so the values are the engine's bit for bit. A
scan the engine could not interpret has v = 0 and no valid beam, hence R_geo = 0, as in the
engine.

The gate (:func:`replay_gate`) applies the rules of :class:`.gate.Gate` to whole sequences at
once, for many settings side by side: every array of R (..., T) is one sequence per leading
index, each with its own thresholds and with the counts in force at each step. Instead of
stepping frame by frame it jumps from one REJECT episode to the next: with the run length of
consecutive low (R < reject_below) and high (R > pass_above) frames known for every row, the
frame that enters REJECT after a point i0 is the first j with ``lowrun[j] >= reject_after[j]``
that counts only frames from i0 on (``j - reject_after[j] + 1 >= i0``), and the frame that
leaves REJECT entered at e the first k with ``highrun[k] >= restore_after[k]`` and
``k - restore_after[k] >= e``. A prefix maximum of those bounds turns each search into a binary
search, so the Python loop runs once per REJECT episode, not once per frame.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..params import GateParams, WatchdogParams
from ..types import GateState, Scan
from .gate import Gate
from .scale import validity_term, variance_score
from .watchdog import Watchdog

__all__ = [
    "DEGRADED",
    "GATE_VALUES",
    "PASS",
    "REJECT",
    "fuse_rows",
    "gate_codes",
    "gate_counts",
    "r_geo_rows",
    "replay_gate",
    "watchdog_periods",
]

# Gate states as small integers (int8 arrays), in the order of GATE_VALUES.
PASS, DEGRADED, REJECT = 0, 1, 2
GATE_VALUES = np.array([GateState.PASS.value, GateState.DEGRADED.value, GateState.REJECT.value])
_CODE = {GateState.PASS: PASS, GateState.DEGRADED: DEGRADED, GateState.REJECT: REJECT,
         GateState.PASS.value: PASS, GateState.DEGRADED.value: DEGRADED,
         GateState.REJECT.value: REJECT}


def gate_codes(states: Sequence[GateState | str] | np.ndarray) -> np.ndarray:
    """int8 codes (PASS, DEGRADED, REJECT) of GateStates or their values."""
    return np.array([_CODE[s if isinstance(s, GateState) else str(s)] for s in states],
                    dtype=np.int8)


# ------------------------------------------------------------------------------ scores


def r_geo_rows(
    validity: np.ndarray,
    dispersion: np.ndarray,
    n_valid: np.ndarray,
    *,
    alpha: float | np.ndarray,
    limit: float | np.ndarray,
    validity_floor: float = 1.0,
    scored: np.ndarray | None = None,
) -> np.ndarray:
    """R_geo per row from the rows' v, q and valid-beam counts (arrays broadcast, so `alpha`
    and `limit` may be grids). `scored` (optional) marks the rows that score at all; the others
    (watchdog ticks, scans that could not be interpreted) are 0, which their v = 0 already
    gives."""
    s = variance_score(dispersion, limit, n_valid)
    r = np.minimum(alpha * validity_term(validity, validity_floor) + (1.0 - alpha) * s, 1.0)
    return r if scored is None else np.where(scored, r, 0.0)


def fuse_rows(r_geo: np.ndarray, r_cross: np.ndarray | None, beta: float | np.ndarray,
              is_scan: np.ndarray) -> np.ndarray:
    """R per row: beta R_geo + (1 - beta) R_cross capped at 1 (R_geo itself when `r_cross` is
    None: LiDAR-only), and 0 on watchdog rows (`is_scan` False)."""
    if r_cross is None:
        r = r_geo
    else:
        r = np.minimum(beta * r_geo + (1.0 - beta) * r_cross, 1.0)
    return np.where(is_scan, r, 0.0)


# ------------------------------------------------------------------------------ counts


def gate_counts(params: GateParams, period_ns: np.ndarray | None, n: int) -> np.ndarray:
    """(n, 2) reject_after / restore_after in force at each of n rows, given the scan period
    the gate knew at each (0 = none known yet); None or counts in frames: the frame counts on
    every row. The counts come from :meth:`Gate.set_period_ns` itself."""
    gate = Gate(params)
    out = np.empty((n, 2), dtype=np.int64)
    if not gate.timed or period_ns is None:
        out[:] = gate.reject_after, gate.restore_after
        return out
    periods = np.asarray(period_ns, dtype=np.int64)
    if periods.shape != (n,):
        raise ValueError(f"{n} rows but {periods.size} periods")
    uniq, inverse = np.unique(periods, return_inverse=True)
    table = np.empty((uniq.size, 2), dtype=np.int64)
    for i, p in enumerate(uniq.tolist()):
        gate.set_period_ns(p if p > 0 else None)
        table[i] = gate.reject_after, gate.restore_after
    out[:] = table[inverse.reshape(-1)]
    return out


def watchdog_periods(scans_or_none: Sequence[Scan | None], params: WatchdogParams) -> np.ndarray:
    """The nominal scan period (ns, 0 = unknown) a watchdog with `params` knows before each row
    of a verdict sequence (None = a watchdog tick): what an engine with these watchdog settings
    would set a gate with counts in seconds from. For rows scored under other settings; an
    engine's own rows carry it (``Verdict.gate_period_ns``)."""
    wd = Watchdog(params)
    out = np.empty(len(scans_or_none), dtype=np.int64)
    for i, sc in enumerate(scans_or_none):
        out[i] = wd.nominal_period_ns() or 0
        if sc is not None:
            wd.on_scan(sc)
    return out


# ------------------------------------------------------------------------------ the gate


def _runs(mask: np.ndarray, start: np.ndarray) -> np.ndarray:
    """(S, T) length of the run of True ending at each row, restarted where `start` (T,)."""
    idx = np.arange(mask.shape[1], dtype=np.int64)
    marker = np.where(mask, np.where(start, idx - 1, -1), idx)
    return idx - np.maximum.accumulate(marker, axis=1)


def _first_reaching(bound: np.ndarray) -> tuple[np.ndarray, int]:
    """(flattened prefix maxima of `bound` (S, T) with each row offset, the offset): the first
    j with bound[s, j] >= i is ``searchsorted(flat, i + s * offset) - s * T`` (T: none)."""
    s_n, t_n = bound.shape
    off = t_n + 2
    pm = np.maximum.accumulate(bound, axis=1)
    return (pm + (np.arange(s_n, dtype=np.int64) * off)[:, None]).ravel(), off


def replay_gate(
    r: np.ndarray,
    pass_above: float | np.ndarray,
    reject_below: float | np.ndarray,
    counts: np.ndarray,
    group: np.ndarray | None = None,
) -> np.ndarray:
    """The gate's states for every sequence of R at once.

    `r` is (..., T): one sequence per leading index (a non-finite R counts as 0).
    `pass_above` / `reject_below` broadcast to ``r.shape[:-1]``; `counts` (..., T, 2) holds
    reject_after / restore_after in force at each step and broadcasts to ``r.shape + (2,)``
    (e.g. (T, 2) for all sequences alike; counts below 1 act as 1, as in the Gate). `group`
    (T,) restarts the gate (PASS, counts cleared) where its value changes. Returns int8
    states of r's shape (PASS, DEGRADED, REJECT), step for step those of
    :class:`.gate.Gate`.
    """
    r = np.asarray(r, dtype=np.float64)
    if r.ndim == 0:
        raise ValueError("r must have a time axis")
    shape = r.shape
    t_n = shape[-1]
    if r.size == 0:
        return np.empty(shape, dtype=np.int8)
    x = np.where(np.isfinite(r), r, 0.0).reshape(-1, t_n)
    s_n = x.shape[0]
    out = np.empty((s_n, t_n), dtype=np.int8)
    lead = shape[:-1]
    pa = np.broadcast_to(np.asarray(pass_above, dtype=np.float64), lead).reshape(s_n, 1)
    rb = np.broadcast_to(np.asarray(reject_below, dtype=np.float64), lead).reshape(s_n, 1)
    c = np.maximum(np.asarray(counts, dtype=np.int64), 1)
    rej = np.broadcast_to(c[..., 0], shape).reshape(s_n, t_n)
    rest = np.broadcast_to(c[..., 1], shape).reshape(s_n, t_n)
    if group is None:
        start = np.zeros(t_n, dtype=bool)
    else:
        g = np.asarray(group)
        start = np.concatenate([[False], g[1:] != g[:-1]])
    start[0] = True
    # first row of the group after each row's group (T past the last)
    starts = np.flatnonzero(start)
    group_end = np.append(starts[1:], t_n)[np.cumsum(start) - 1]

    hi = x > pa
    lo = x < rb
    idx = np.arange(t_n, dtype=np.int64)
    # row j enters REJECT from a clear start at i0 iff i0 <= enter_from[j]; leaves a REJECT
    # entered at e iff e <= leave_from[j] (-1: never)
    enter_from = np.where(lo & (_runs(lo, start) >= rej), idx - rej + 1, -1)
    leave_from = np.where(hi & (_runs(hi, start) >= rest), idx - rest, -1)
    enter_pm, off = _first_reaching(enter_from)
    leave_pm, _ = _first_reaching(leave_from)

    # REJECT episodes [begin, end) found sequence by sequence, all sequences in lockstep
    begins: list[np.ndarray] = []
    ends: list[np.ndarray] = []
    exits: list[np.ndarray] = []  # the frame that leaves is PASS whatever else it is
    seq = np.arange(s_n, dtype=np.int64)
    cur = np.zeros(s_n, dtype=np.int64)  # where each sequence is clear of REJECT, counts 0
    while seq.size:
        base = seq * off
        row0 = seq * t_n
        ge = group_end[cur]
        e = np.searchsorted(enter_pm, cur + base) - row0
        entered = e < ge
        k = np.searchsorted(leave_pm, np.where(entered, e, 0) + base) - row0
        left = entered & (k < ge)
        sel = np.flatnonzero(entered)
        begins.append(row0[sel] + e[sel])
        ends.append(row0[sel] + np.where(left[sel], k[sel], ge[sel]))
        exits.append((row0 + k)[left])
        cur = np.where(left, k + 1, ge)
        more = cur < t_n
        seq, cur = seq[more], cur[more]

    in_reject = np.zeros(s_n * t_n + 1, dtype=np.int64)
    if begins:
        np.add.at(in_reject, np.concatenate(begins), 1)
        np.add.at(in_reject, np.concatenate(ends), -1)
    rejecting = np.cumsum(in_reject[:-1]).reshape(s_n, t_n) > 0
    out[:] = np.where(rejecting, REJECT, np.where(hi & ~lo, PASS, DEGRADED))
    if exits:
        out.reshape(-1)[np.concatenate(exits)] = PASS
    return out.reshape(shape)
