"""Gate hysteresis given in seconds (issue 8): the paper's 5 / 10 frames as 0.5 s / 1.0 s, in
frames of the nominal scan period the watchdog knows. The paper profile is untouched."""

from __future__ import annotations

import numpy as np
import pytest

from sentinel_slam.core import Engine, score_batch
from sentinel_slam.core.gate import Gate, frames_for
from sentinel_slam.params import GateParams, Params, get_profile
from sentinel_slam.types import GateState, VerdictKind

from .conftest import make_scan

P, D, X = GateState.PASS, GateState.DEGRADED, GateState.REJECT
MS = 1_000_000
SEC = 1_000_000_000
GOOD = np.full(360, 2.0, np.float32)
TIMED = {"gate.reject_after_s": 0.5, "gate.restore_after_s": 1.0}
FIELDS = ("stamp_ns", "r_geo", "r", "validity", "variance", "n_valid", "gate", "reason", "kind")


def _ns(seconds):
    return round(float(seconds) * 1e9)


@pytest.mark.parametrize(
    ("period_ns", "expected"),
    [
        (100 * MS, (5, 10)),                          # the paper's 10 Hz: its own counts
        (_ns(np.float32(0.1)), (5, 10)),              # scan_time as a LaserScan carries it
        (99_900_000, (5, 10)),                        # a measured spacing a hair under 100 ms
        (50 * MS, (10, 20)),                          # 20 Hz: the same 0.5 s / 1.0 s
        (200 * MS, (3, 5)),                           # 5 Hz: 0.6 s and 1.0 s
        (3 * SEC, (2, 2)),                            # one scan every 3 s: the 2-frame floor
    ],
)
def test_frames_for_the_paper_time_constants(period_ns, expected):
    assert (frames_for(500 * MS, period_ns, 2), frames_for(SEC, period_ns, 2)) == expected


def test_frames_for_floor_and_bad_period():
    assert frames_for(500 * MS, 3 * SEC, 1) == 1
    assert frames_for(500 * MS, 3 * SEC, 4) == 4
    with pytest.raises(ValueError):
        frames_for(500 * MS, 0, 2)


def test_frame_counts_until_a_period_is_known():
    g = Gate(GateParams(reject_after_s=0.5, restore_after_s=1.0))
    assert g.timed
    assert (g.reject_after, g.restore_after) == (5, 10)
    g.set_period_ns(3 * SEC)
    assert (g.reject_after, g.restore_after) == (2, 2)
    g.set_period_ns(None)
    assert (g.reject_after, g.restore_after) == (5, 10)


def test_only_the_count_given_in_seconds_follows_the_period():
    g = Gate(GateParams(restore_after_s=1.0))
    g.set_period_ns(3 * SEC)
    assert (g.reject_after, g.restore_after) == (5, 2)


def test_untimed_gate_ignores_the_period():
    g = Gate(GateParams())
    assert not g.timed
    g.set_period_ns(3 * SEC)
    assert (g.reject_after, g.restore_after) == (5, 10)


def test_slow_gate_sequence():
    g = Gate(GateParams(reject_after_s=0.5, restore_after_s=1.0))
    g.set_period_ns(3 * SEC)
    assert [g.step(r) for r in (0.1, 0.1, 0.9, 0.5, 0.9, 0.9, 0.1)] == [D, X, X, X, X, P, D]


def test_profiles():
    assert (Params().gate.reject_after_s, Params().gate.restore_after_s) == (0.0, 0.0)
    d = get_profile("deployment").gate
    assert (d.reject_after_s, d.restore_after_s, d.min_frames) == (0.5, 1.0, 2)
    assert (d.reject_after, d.restore_after) == (5, 10)  # the fallback before a period is known


# ----------------------------------------------------------------------------- engine


def _stream(period_ns, n, rng, scan_time, gaps=()):
    """n scans `period_ns` apart with a few bad stretches and silences after the indices in
    `gaps` (index -> extra silence in ns)."""
    out, t = [], 0
    for i in range(n):
        r = GOOD + rng.normal(0.0, 0.02, GOOD.size).astype(np.float32)
        phase = (i // 15) % 4
        if phase == 2:
            r[rng.random(r.size) < 0.9] = np.inf  # validity ~0.1: DEGRADED
        elif phase == 3:
            r[:] = np.inf  # nothing valid: R = 0
        out.append(make_scan(r, stamp_ns=t, scan_time=scan_time))
        t += period_ns + gaps.get(i, 0)
    return out


def _feed(eng, scans, end_ns=None):
    out = [v for s in scans for v in eng.feed_scan(s)]
    return out + eng.finish(end_ns)


def _same(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        for f in FIELDS:
            assert getattr(x, f) == getattr(y, f), f
        if x.adapted is None or y.adapted is None:
            assert x.adapted is None
            assert y.adapted is None
        else:
            np.testing.assert_array_equal(x.adapted, y.adapted)


@pytest.mark.parametrize("scan_time", [0.1, 0.0])
def test_at_10_hz_seconds_are_the_paper_frames(scan_time):
    rng = np.random.default_rng(1)
    scans = _stream(100 * MS, 200, rng, scan_time, gaps={40: 2 * SEC, 120: 1200 * MS})
    paper = _feed(Engine(Params()), scans, scans[-1].stamp_ns + 3 * SEC)
    timed = _feed(Engine(Params().with_values(TIMED)), scans, scans[-1].stamp_ns + 3 * SEC)
    _same(paper, timed)
    assert {v.gate for v in paper} == {P, D, X}
    assert any(v.kind is VerdictKind.WATCHDOG for v in paper)


def test_slow_scanner_dropout_rejects_after_two_ticks_restores_after_two_scans():
    p = get_profile("deployment")
    eng = Engine(p)
    gates = [eng.feed_scan(make_scan(GOOD, stamp_ns=i * 3 * SEC))[-1].gate for i in range(10)]
    assert gates == [P] * 10
    last = 27 * SEC
    # timeout = 10 periods = 30 s, then one tick per 3 s period: two frames of R = 0 reject
    ticks = eng.advance(last + 33 * SEC)
    assert [(v.stamp_ns - last, v.gate) for v in ticks] == [(30 * SEC, D), (33 * SEC, X)]
    t0 = last + 34 * SEC
    back = [eng.feed_scan(make_scan(GOOD, stamp_ns=t0 + i * 3 * SEC))[-1].gate for i in range(3)]
    assert back == [X, P, P]
    # the paper's frame counts with the same watchdog: 10 scans (30 s) held in REJECT
    frames = Engine(p.with_values({"gate.reject_after_s": 0.0, "gate.restore_after_s": 0.0}))
    for i in range(10):
        frames.feed_scan(make_scan(GOOD, stamp_ns=i * 3 * SEC))
    assert [v.gate for v in frames.advance(last + 42 * SEC)] == [D] * 4 + [X]
    t0 = last + 43 * SEC
    back = [frames.feed_scan(make_scan(GOOD, stamp_ns=t0 + i * 3 * SEC))[-1].gate
            for i in range(11)]
    assert back == [X] * 9 + [P, P]


def test_counts_follow_a_changing_scan_time():
    eng = Engine(Params().with_values(TIMED))
    t = 0
    for _ in range(5):
        eng.feed_scan(make_scan(GOOD, stamp_ns=t, scan_time=0.1))
        t += 100 * MS
    eng.feed_scan(make_scan(GOOD, stamp_ns=t, scan_time=0.1))
    assert (eng.gate.reject_after, eng.gate.restore_after) == (5, 10)
    t += SEC
    eng.feed_scan(make_scan(GOOD, stamp_ns=t, scan_time=1.0))  # the sensor slows to 1 Hz
    t += SEC
    eng.feed_scan(make_scan(GOOD, stamp_ns=t, scan_time=1.0))
    assert (eng.gate.reject_after, eng.gate.restore_after) == (2, 2)


def test_period_from_stamps_without_scan_time():
    eng = Engine(Params().with_values(TIMED))
    eng.feed_scan(make_scan(GOOD, stamp_ns=0))
    eng.feed_scan(make_scan(GOOD, stamp_ns=3 * SEC))
    assert (eng.gate.reject_after, eng.gate.restore_after) == (5, 10)  # period not yet known
    eng.feed_scan(make_scan(GOOD, stamp_ns=6 * SEC))
    assert (eng.gate.reject_after, eng.gate.restore_after) == (2, 2)


def test_equal_stamps_give_no_period():
    eng = Engine(Params().with_values(TIMED))
    for _ in range(5):
        eng.feed_scan(make_scan(GOOD, stamp_ns=0))
    assert eng.watchdog.nominal_period_ns() is None
    assert (eng.gate.reject_after, eng.gate.restore_after) == (5, 10)


# ----------------------------------------------------------------------------- batch


@pytest.mark.parametrize(("period_ns", "scan_time"),
                         [(3 * SEC, 0.0), (3 * SEC, 3.0), (100 * MS, 0.1), (200 * MS, 0.0)])
def test_batch_identical_to_engine_with_counts_in_seconds(period_ns, scan_time):
    rng = np.random.default_rng(2)
    p = get_profile("deployment").with_values({"gate.seed": 3})
    gaps = {30: 40 * period_ns, 70: 12 * period_ns, 100: 3 * period_ns}
    scans = _stream(period_ns, 140, rng, scan_time, gaps=gaps)
    end = scans[-1].stamp_ns + 50 * period_ns
    ref = _feed(Engine(p), scans, end)
    got = score_batch(scans, p, with_adapted=True, end_ns=end).verdicts(scans)
    _same(ref, got)
    assert {v.gate for v in ref} == {P, D, X}
    assert any(v.kind is VerdictKind.WATCHDOG for v in ref)


def test_batch_array_input_without_stamps_uses_scan_time():
    rng = np.random.default_rng(3)
    ranges = np.tile(GOOD, (40, 1))
    ranges[10:12] = np.inf  # two low frames: REJECT at 3 s per scan, not at 10 Hz
    ranges += rng.normal(0.0, 0.01, ranges.shape).astype(np.float32)
    p = get_profile("deployment")
    res = score_batch(ranges, p, range_min=0.25, range_max=12.0, scan_time=3.0)
    scans = [make_scan(r, stamp_ns=0, scan_time=3.0) for r in ranges]
    ref = _feed(Engine(p), scans)
    assert list(res.gate) == [v.gate for v in ref]
    assert res.gate[10:14].tolist() == [D, X, X, P]
