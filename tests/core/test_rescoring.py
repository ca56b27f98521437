"""The vectorised replay of R and the gate gives the core's values, step for step."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sentinel_slam.core import Engine
from sentinel_slam.core.fusion import fuse
from sentinel_slam.core.gate import Gate
from sentinel_slam.core.rescoring import (
    DEGRADED,
    GATE_VALUES,
    PASS,
    REJECT,
    fuse_rows,
    gate_codes,
    gate_counts,
    r_geo_rows,
    replay_gate,
    watchdog_periods,
)
from sentinel_slam.params import GateParams, Params, WatchdogParams, get_profile
from sentinel_slam.types import GateState

from .conftest import make_scan

CODE = {GateState.PASS: PASS, GateState.DEGRADED: DEGRADED, GateState.REJECT: REJECT}
MS = 1_000_000


def _loop(r, pass_above, reject_below, counts, group=None):
    """The reference: the core's Gate stepped frame by frame, its counts set before each step
    (as the engine's set_period_ns does), a fresh Gate where the group changes."""
    gate = None
    out = []
    for t, x in enumerate(r):
        if gate is None or (group is not None and t and group[t] != group[t - 1]):
            gate = Gate(GateParams())
            gate.pass_above, gate.reject_below = float(pass_above), float(reject_below)
        gate.reject_after, gate.restore_after = (int(c) for c in counts[t])
        out.append(CODE[gate.step(float(x))])
    return np.array(out, dtype=np.int8)


def _random_case(rng, t_n):
    kind = rng.integers(4)
    if kind == 0:  # values around both thresholds, exactly on them too
        r = rng.choice([0.0, 0.1, 0.29, 0.3, 0.31, 0.5, 0.6, 0.61, 0.9, 1.0], t_n)
    elif kind == 1:  # long runs (REJECT episodes and recoveries)
        r = np.repeat(rng.random(t_n // 7 + 1), 7)[:t_n]
    elif kind == 2:  # non-finite values count as 0
        r = rng.random(t_n)
        r[rng.random(t_n) < 0.2] = rng.choice([np.nan, np.inf, -np.inf])
    else:
        r = rng.random(t_n) ** 3
    pa = float(rng.choice([0.6, 0.5, 0.3, 0.8]))
    rb = float(rng.choice([0.3, 0.2, 0.6, 0.0]))  # rb >= pa too: the Gate allows it
    if rng.random() < 0.5:
        counts = np.tile(rng.integers(1, 7, 2), (t_n, 1))
    else:  # counts that change along the sequence (counts in seconds, a period change)
        counts = rng.integers(1, 7, (t_n, 2))
    group = np.cumsum(rng.random(t_n) < 0.02) if rng.random() < 0.5 else None
    return r, pa, rb, counts, group


@pytest.mark.parametrize("seed", range(40))
def test_replay_matches_gate_on_random_sequences(seed):
    rng = np.random.default_rng(seed)
    t_n = int(rng.integers(1, 400))
    r, pa, rb, counts, group = _random_case(rng, t_n)
    got = replay_gate(r, pa, rb, counts, group)
    np.testing.assert_array_equal(got, _loop(r, pa, rb, counts, group))


def test_many_sequences_side_by_side_with_their_own_settings():
    rng = np.random.default_rng(7)
    t_n, s_n = 300, 24
    r = np.repeat(rng.random((s_n, t_n // 5)), 5, axis=1) ** 2
    pa = rng.choice([0.5, 0.6, 0.7], s_n)
    rb = rng.choice([0.2, 0.3, 0.4], s_n)
    counts = rng.integers(1, 8, (s_n, t_n, 2))
    group = np.repeat(np.arange(6), t_n // 6)
    got = replay_gate(r, pa, rb, counts, group)
    assert {PASS, DEGRADED, REJECT} <= set(np.unique(got).tolist())
    for i in range(s_n):
        np.testing.assert_array_equal(got[i], _loop(r[i], pa[i], rb[i], counts[i], group))
    # leading axes are kept: a (2, 12, T) block gives the same states
    block = replay_gate(r.reshape(2, 12, t_n), pa.reshape(2, 12), rb.reshape(2, 12),
                        counts.reshape(2, 12, t_n, 2), group)
    np.testing.assert_array_equal(block.reshape(s_n, t_n), got)


@pytest.mark.parametrize("r", [
    [], [0.0], [1.0], [0.45], [0.0] * 4, [0.0] * 5, [0.0] * 30, [1.0] * 30,
    [0.0] * 5 + [1.0] * 9 + [0.5] + [1.0] * 10 + [0.0],
    [0.0] * 5 + [1.0] * 10 + [0.0] * 5 + [0.6] * 10,
    [0.3, 0.6, 0.2999, 0.6001] * 10,
    [math.nan] * 6 + [math.inf] * 12,
])
@pytest.mark.parametrize("counts", [(5, 10), (1, 1), (2, 1), (1, 3)])
def test_edge_sequences(r, counts):
    c = np.tile(counts, (len(r), 1))
    got = replay_gate(np.array(r, dtype=np.float64), 0.6, 0.3, c)
    np.testing.assert_array_equal(got, _loop(r, 0.6, 0.3, c))


def test_counts_below_one_act_as_one():
    r = [0.0, 0.0, 1.0, 1.0]
    got = replay_gate(np.array(r), 0.6, 0.3, np.zeros((4, 2), np.int64))
    np.testing.assert_array_equal(got, _loop(r, 0.6, 0.3, np.zeros((4, 2), np.int64)))


@pytest.mark.parametrize("profile", ["paper", "deployment"])
@pytest.mark.parametrize("period_ms", [0, 100, 250, 3000])
def test_counts_from_periods_are_the_gates(profile, period_ms):
    p = get_profile(profile).gate
    periods = np.array([0, period_ms * MS, 0, 33 * MS, period_ms * MS], dtype=np.int64)
    got = gate_counts(p, periods, periods.size)
    gate = Gate(p)
    for row, period in zip(got, periods.tolist(), strict=True):
        gate.set_period_ns(period or None)
        assert tuple(row) == (gate.reject_after, gate.restore_after)
    np.testing.assert_array_equal(gate_counts(p, None, 3),
                                  np.tile([p.reject_after, p.restore_after], (3, 1)))


def test_watchdog_periods_follow_the_engines_watchdog():
    p = get_profile("deployment")
    scans = [make_scan(np.full(90, 2.0, np.float32), stamp_ns=t * 100 * MS)
             for t in (0, 1, 2, 3, 30, 31)]
    eng = Engine(p)
    rows, seen = [], []
    for sc in scans:
        for v in eng.feed_scan(sc):
            rows.append(v.scan)
            seen.append(v.gate_period_ns)
    got = watchdog_periods(rows, p.watchdog)
    np.testing.assert_array_equal(got, seen)
    assert got[0] == 0
    assert got[-1] == 100 * MS
    assert None in rows  # watchdog ticks were replayed too
    assert watchdog_periods([], WatchdogParams()).shape == (0,)


def test_scores_are_the_core_formulas():
    rng = np.random.default_rng(3)
    n = 200
    v = rng.random(n)
    q = rng.random(n) * 4
    q[::17] = np.inf
    nv = rng.integers(0, 5, n)
    rc = rng.random(n)
    is_scan = rng.random(n) > 0.1
    for floor in (1.0, 0.9):
        rg = r_geo_rows(v, q, nv, alpha=0.6, limit=2.0, validity_floor=floor)
        for i in range(n):
            s = max(0.0, 1.0 - q[i] / 2.0) if nv[i] >= 2 else 0.0
            vt = v[i] if floor == 1.0 else min(1.0, v[i] / floor)
            assert rg[i] == min(0.6 * vt + 0.4 * s, 1.0)
        r = fuse_rows(rg, rc, 0.69, is_scan)
        for i in range(n):
            assert r[i] == (fuse(rg[i], rc[i], 0.69) if is_scan[i] else 0.0)
    np.testing.assert_array_equal(fuse_rows(rg, None, 0.69, is_scan), np.where(is_scan, rg, 0))
    grid = r_geo_rows(v, q, nv, alpha=np.array([0.3, 0.6])[:, None, None],
                      limit=np.array([1.0, 2.0, 4.0])[None, :, None])
    assert grid.shape == (2, 3, n)
    np.testing.assert_array_equal(grid[1, 1], r_geo_rows(v, q, nv, alpha=0.6, limit=2.0))


def test_gate_codes_round_trip():
    states = [GateState.PASS, GateState.REJECT, "degraded", "pass"]
    codes = gate_codes(states)
    assert codes.tolist() == [PASS, REJECT, DEGRADED, PASS]
    assert GATE_VALUES[codes].tolist() == ["pass", "reject", "degraded", "pass"]


def test_replay_of_engine_verdicts_gives_the_engines_gate():
    """The engine's own rows (R and the period it knew) replayed give its gate states."""
    rng = np.random.default_rng(11)
    p = Params().with_values({"gate.reject_after_s": 0.5, "gate.restore_after_s": 1.0})
    eng = Engine(p)
    verdicts = []
    t = 0
    for i in range(400):
        r = np.full(180, 2.0, np.float32) + rng.normal(0, 0.02, 180).astype(np.float32)
        r[rng.random(180) < [0.0, 0.9][(i // 40) % 2]] = np.inf
        verdicts += eng.feed_scan(make_scan(r, stamp_ns=t))
        t += 100 * MS if rng.random() > 0.03 else 2500 * MS
    r = np.array([v.r for v in verdicts])
    periods = np.array([v.gate_period_ns for v in verdicts])
    got = replay_gate(r, p.gate.pass_above, p.gate.reject_below,
                      gate_counts(p.gate, periods, len(verdicts)))
    assert {GateState.REJECT, GateState.PASS} <= {v.gate for v in verdicts}
    np.testing.assert_array_equal(got, gate_codes([v.gate for v in verdicts]))
