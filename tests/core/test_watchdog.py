"""Watchdog timing (SPEC 2.1) through the Engine and on its own."""

from __future__ import annotations

import numpy as np
import pytest

from sentinel_slam.core import Engine
from sentinel_slam.core.watchdog import Watchdog
from sentinel_slam.params import Params, WatchdogParams
from sentinel_slam.types import GateState, VerdictKind

from .conftest import make_scan

MS = 1_000_000
SEC = 1_000_000_000
GOOD = np.full(360, 2.0, np.float32)


def _scan(t_ns, scan_time=0.1):
    return make_scan(GOOD, stamp_ns=t_ns, scan_time=scan_time)


def _engine(**values):
    return Engine(Params().with_values(values) if values else Params())


def test_no_ticks_before_first_scan():
    eng = _engine()
    assert eng.advance(10**12) == []


def test_ticks_at_timeout_then_every_scan_time():
    eng = _engine()
    for i in range(5):
        eng.feed_scan(_scan(i * 100 * MS))
    last = 400 * MS
    assert eng.advance(last + 999 * MS) == []
    ticks = eng.advance(last + 1000 * MS)  # inclusive: a gap of exactly timeout_s is a timeout
    assert [v.stamp_ns for v in ticks] == [last + 1000 * MS]
    ticks = eng.advance(last + 1350 * MS)
    assert [v.stamp_ns for v in ticks] == [last + 1100 * MS, last + 1200 * MS, last + 1300 * MS]
    v = ticks[0]
    assert v.kind is VerdictKind.WATCHDOG
    assert v.reason == "timeout"
    assert (v.r_geo, v.r_cross, v.r, v.validity, v.variance) == (0.0,) * 5
    assert (v.n_beams, v.n_valid, v.n_compare, v.n_agree) == (0,) * 4
    assert v.adapted is None
    assert v.scan is None
    assert v.is_timeout


def test_feed_scan_emits_ticks_strictly_before_its_stamp():
    eng = _engine()
    eng.feed_scan(_scan(0))
    out = eng.feed_scan(_scan(1000 * MS))  # exactly at L + timeout: no tick
    assert [v.kind for v in out] == [VerdictKind.SCAN]
    out = eng.feed_scan(_scan(2250 * MS))
    assert [v.stamp_ns for v in out[:-1]] == [2000 * MS, 2100 * MS, 2200 * MS]
    assert out[-1].kind is VerdictKind.SCAN
    assert out[-1].stamp_ns == 2250 * MS


def test_advance_then_scan_does_not_repeat_ticks():
    eng = _engine()
    eng.feed_scan(_scan(0))
    assert len(eng.advance(1150 * MS)) == 2  # 1.0, 1.1
    out = eng.feed_scan(_scan(1250 * MS))
    assert [v.stamp_ns for v in out] == [1200 * MS, 1250 * MS]


def test_period_parameter_wins():
    eng = _engine(**{"watchdog.period_s": 0.25})
    eng.feed_scan(_scan(0))
    ticks = eng.advance(1600 * MS)
    assert [v.stamp_ns for v in ticks] == [1000 * MS, 1250 * MS, 1500 * MS]


def test_median_spacing_without_scan_time():
    eng = _engine()
    stamps = [0, 50, 100, 150, 210, 250, 300]  # spacing median 50 ms
    for t in stamps:
        eng.feed_scan(_scan(t * MS, scan_time=0.0))
    ticks = eng.advance((300 + 1000 + 120) * MS)
    assert [v.stamp_ns for v in ticks] == [1300 * MS, 1350 * MS, 1400 * MS]


def test_single_scan_without_scan_time_ticks_at_timeout_period():
    eng = _engine()
    eng.feed_scan(_scan(0, scan_time=0.0))
    assert [v.stamp_ns for v in eng.advance(3000 * MS)] == [1000 * MS, 2000 * MS, 3000 * MS]


def test_bogus_scan_time_is_floored():
    eng = _engine()
    eng.feed_scan(_scan(0, scan_time=1e-9))
    assert len(eng.advance(1000 * MS + 10 * MS)) == 11  # 1 ms floor


def test_stamps_going_backwards_rearm_without_ticks():
    eng = _engine()
    for t in (5000, 5100, 5200):
        eng.feed_scan(_scan(t * MS, scan_time=0.0))
    out = eng.feed_scan(_scan(100 * MS, scan_time=0.0))  # bag loop
    assert [v.kind for v in out] == [VerdictKind.SCAN]
    out = eng.feed_scan(_scan(200 * MS, scan_time=0.0))
    assert [v.kind for v in out] == [VerdictKind.SCAN]
    assert eng.advance(1100 * MS) == []
    ticks = eng.advance(1200 * MS)
    assert [v.stamp_ns for v in ticks] == [1200 * MS]
    # the backwards jump did not pollute the spacing estimate (100 ms from 100 -> 200)
    assert [v.stamp_ns for v in eng.advance(1300 * MS)] == [1300 * MS]


def test_advance_backwards_in_time_emits_nothing():
    eng = _engine()
    eng.feed_scan(_scan(5000 * MS))
    assert eng.advance(0) == []


def test_disabled_watchdog_never_ticks():
    eng = _engine(**{"watchdog.enabled": False})
    eng.feed_scan(_scan(0))
    assert eng.advance(100 * 10**9) == []
    assert [v.kind for v in eng.feed_scan(_scan(200 * 10**9))] == [VerdictKind.SCAN]


def test_long_dropout_ends_in_reject_and_needs_ten_good_scans():
    eng = _engine()
    for i in range(10):
        assert eng.feed_scan(_scan(i * 100 * MS))[-1].gate is GateState.PASS
    last = 900 * MS
    ticks = eng.advance(last + 1400 * MS)  # ticks at +1.0 .. +1.4: five frames with R = 0
    assert [v.gate for v in ticks] == [GateState.DEGRADED] * 4 + [GateState.REJECT]
    t0 = last + 1450 * MS
    gates = [eng.feed_scan(_scan(t0 + i * 100 * MS))[-1].gate for i in range(10)]
    assert gates == [GateState.REJECT] * 9 + [GateState.PASS]
    c = eng.counters
    assert c.watchdog_ticks == 5
    assert c.scans == 20
    assert c.gate == {"pass": 11, "degraded": 4, "reject": 10}


def test_short_dropout_does_not_reject():
    eng = _engine()
    eng.feed_scan(_scan(0))
    out = eng.feed_scan(_scan(1350 * MS))  # ticks at 1.0, 1.1, 1.2, 1.3
    assert [v.gate for v in out] == [GateState.DEGRADED] * 4 + [GateState.PASS]


def test_finish_emits_trailing_ticks():
    eng = _engine()
    eng.feed_scan(_scan(0))
    assert eng.finish() == []
    assert [v.stamp_ns for v in eng.finish(1100 * MS)] == [1000 * MS, 1100 * MS]


@pytest.mark.parametrize("timeout_s", [0.3, 2.5])
def test_timeout_parameter(timeout_s):
    w = Watchdog(WatchdogParams(timeout_s=timeout_s))
    w.on_scan(_scan(0))
    t = round(timeout_s * 1e9)
    assert w.due(t - 1, inclusive=True) == []
    assert w.due(t, inclusive=True) == [t]


def test_clock_jump_ahead_is_bounded_by_max_gap():
    # A scan stamped a day after the previous one is a clock jump: ticks stop max_gap_s after
    # the last scan instead of filling the day (864,000 verdicts at 10 Hz).
    eng = _engine(**{"watchdog.max_gap_s": 60.0})
    eng.feed_scan(_scan(0))
    out = eng.feed_scan(_scan(86_400 * SEC))
    ticks = [v for v in out if v.kind is VerdictKind.WATCHDOG]
    assert len(ticks) == 591  # 1.0 s .. 60.0 s at 0.1 s
    assert ticks[-1].stamp_ns <= 60 * SEC
    assert eng.watchdog.truncated_gaps == 1
    # The watchdog re-arms on the late scan and behaves normally afterwards.
    more = eng.advance(86_400 * SEC + 2 * SEC)
    assert [v.stamp_ns - 86_400 * SEC for v in more][:2] == [SEC, SEC + SEC // 10]


def test_gap_within_max_gap_keeps_every_tick():
    eng = _engine()
    eng.feed_scan(_scan(0))
    out = eng.feed_scan(_scan(600 * SEC))  # a 10-minute USB outage: all ticks kept
    assert sum(v.kind is VerdictKind.WATCHDOG for v in out) == 5990  # 1.0 s .. 599.9 s at 0.1 s
    assert eng.watchdog.truncated_gaps == 0
