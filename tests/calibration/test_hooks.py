"""The issue-8 hooks in the core: variance models, validity floor, online baseline, watchdog
timeout in periods. The paper's values must leave every verdict unchanged."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sentinel_slam.core import Engine, score_batch, score_geometric
from sentinel_slam.params import Params
from sentinel_slam.types import GateState, Scan, VerdictKind

S = 1_000_000_000


def _scan(ranges, stamp_ns, range_max=80.0):
    r = np.asarray(ranges, dtype=np.float32)
    return Scan(ranges=r, angle_min=-math.pi / 2, angle_increment=math.pi / 180, range_min=0.0,
                range_max=range_max, stamp_ns=int(stamp_ns))


def _room_scans(n, scale, rng, period_s=0.1, t0=0):
    """Half-plane scans of a room whose size is `scale` times the paper arena's."""
    out = []
    for i in range(n):
        base = rng.uniform(0.4, 2.4, size=180) * scale
        base[rng.random(180) < 0.02] = np.inf
        out.append(_scan(base, t0 + round(i * period_s * S)))
    return out


def _feed(engine, scans):
    out = []
    for sc in scans:
        out.extend(engine.feed_scan(sc))
    return out


def _same(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert (x.stamp_ns, x.r_geo, x.r, x.validity, x.variance, x.gate, x.reason, x.kind) == (
            y.stamp_ns, y.r_geo, y.r, y.validity, y.variance, y.gate, y.reason, y.kind)
        if x.adapted is None:
            assert y.adapted is None
        else:
            np.testing.assert_array_equal(x.adapted, y.adapted)


def test_new_parameters_at_paper_values_change_nothing():
    rng = np.random.default_rng(0)
    scans = _room_scans(60, 3.0, rng, period_s=0.1)
    scans[30:] = [_scan(sc.ranges, sc.stamp_ns + 3 * S) for sc in scans[30:]]  # a dropout
    paper = Params()
    explicit = paper.with_values({
        "geometric.variance_model": "absolute", "geometric.validity_floor": 1.0,
        "watchdog.timeout_periods": 0.0, "adaptation.enabled": False,
    })
    a = _feed(Engine(paper), scans)
    b = _feed(Engine(explicit), scans)
    _same(a, b)
    assert any(v.kind is VerdictKind.WATCHDOG for v in a)


def _loop_rgeo(ranges, alpha, limit, model, floor, r_max=80.0):
    vals = [float(b) for b in ranges if math.isfinite(b) and 0.0 < b < r_max]
    v = len(vals) / len(ranges)
    if model == "log":
        ys = [math.log(b) for b in vals]
    else:
        ys = vals
    m = sum(ys) / len(ys)
    q = sum((y - m) ** 2 for y in ys) / len(ys)
    if model == "relative":
        q /= m * m
    s = max(0.0, 1.0 - q / limit)
    return alpha * min(1.0, v / floor) + (1 - alpha) * s


@pytest.mark.parametrize("model", ["log", "relative"])
def test_engine_scores_the_dimensionless_models(model):
    rng = np.random.default_rng(1)
    p = Params().with_values({"geometric.variance_model": model, "geometric.rel_var_max": 2.5,
                              "geometric.validity_floor": 0.9})
    eng = Engine(p)
    for sc in _room_scans(20, 10.0, rng, period_s=0.1):
        v = eng.feed_scan(sc)[-1]
        assert v.r_geo == pytest.approx(_loop_rgeo(sc.ranges, 0.6, 2.5, model, 0.9), abs=1e-12)
        # the CSV 'variance' column stays var(B_valid) in m^2 (SPEC 4.3)
        valid = sc.ranges[np.isfinite(sc.ranges)].astype(np.float64)
        assert v.variance == pytest.approx(valid.var(), rel=1e-12)


def test_log_model_trusts_a_hall_as_much_as_a_room():
    rng = np.random.default_rng(2)
    room = _room_scans(30, 1.0, rng)
    hall = [_scan(sc.ranges * 15.0, sc.stamp_ns) for sc in room]
    for params, same in ((Params(), False),
                         (Params().with_values({"geometric.variance_model": "log"}), True)):
        r_room = [score_geometric(sc, params.geometric)[0].r_geo for sc in room]
        r_hall = [score_geometric(sc, params.geometric)[0].r_geo for sc in hall]
        if same:
            np.testing.assert_allclose(r_room, r_hall, rtol=1e-9)
        else:
            assert max(r_hall) <= 0.6 < min(r_room)  # the paper's var_max distrusts the hall


def test_online_baseline_learns_a_hall_but_not_lost_beams():
    rng = np.random.default_rng(3)
    hall = _room_scans(40, 12.0, rng, period_s=0.5)
    paper = Params()
    adapt = paper.with_values({"adaptation.enabled": True, "adaptation.warmup_s": 5.0})
    assert all(v.gate is not GateState.PASS for v in _feed(Engine(paper), hall))
    eng = Engine(adapt)
    verdicts = _feed(eng, hall)
    # the first scan is scored before anything was learned; from the second on the hall is trusted
    assert verdicts[0].gate is GateState.DEGRADED
    assert all(v.gate is GateState.PASS for v in verdicts[1:])
    assert not eng.baseline.warming
    learned = eng.baseline.baseline
    # scans with most beams lost (glass) or after warm-up with a huge spread teach nothing
    glass = []
    for k in range(10):
        r = np.array(hall[k].ranges, dtype=np.float32)
        r[:120] = np.inf
        glass.append(_scan(r, hall[-1].stamp_ns + (k + 1) * S // 2))
    _feed(eng, glass)
    assert eng.baseline.baseline == learned


def test_batch_equals_engine_with_adaptation_and_new_models():
    rng = np.random.default_rng(4)
    scans = _room_scans(50, 1.0, rng, period_s=0.1) + _room_scans(
        80, 10.0, rng, period_s=0.1, t0=5 * S)
    scans.insert(20, _scan([], scans[19].stamp_ns + S // 20))  # malformed: no beams
    for k in range(90, 100):  # lost beams
        r = np.array(scans[k].ranges)
        r[:150] = np.inf
        scans[k] = _scan(r, scans[k].stamp_ns)
    p = Params().with_values({
        "adaptation.enabled": True, "adaptation.warmup_s": 2.0, "adaptation.tau_s": 3.0,
        "geometric.variance_model": "relative", "geometric.validity_floor": 0.95,
        "watchdog.timeout_periods": 10.0,
    })
    eng = Engine(p)
    ref = _feed(eng, scans) + eng.finish(scans[-1].stamp_ns + 10 * S)
    got = score_batch(scans, p, with_adapted=True, end_ns=scans[-1].stamp_ns + 10 * S)
    _same(ref, got.verdicts())
    assert len({v.gate for v in ref}) >= 2


def _ticks(verdicts):
    return [v.stamp_ns for v in verdicts if v.kind is VerdictKind.WATCHDOG]


def test_timeout_in_periods_for_a_slow_recording():
    rng = np.random.default_rng(5)
    scans = _room_scans(20, 1.0, rng, period_s=3.0)
    late = [_scan(sc.ranges, sc.stamp_ns + 100 * S) for sc in _room_scans(3, 1.0, rng, 3.0,
                                                                          t0=scans[-1].stamp_ns)]
    paper = Params()
    slow = paper.with_values({"watchdog.timeout_periods": 10.0})
    # the paper calls every 3 s spacing a dropout
    assert len(_ticks(_feed(Engine(paper), scans))) >= 19
    ticks = _ticks(_feed(Engine(slow), scans + late))
    # before the 2nd scan the period is unknown: timeout_s, ticks every timeout_s
    assert ticks[:2] == [1 * S, 2 * S]
    rest = ticks[2:]
    # then a real 100 s gap: the first tick at last + 10 periods = 30 s, then one per period
    last = scans[-1].stamp_ns
    assert rest[0] == last + 30 * S
    np.testing.assert_array_equal(np.diff(rest), 3 * S)
    assert rest[-1] < late[0].stamp_ns


def test_backward_clock_jump_keeps_the_known_period():
    rng = np.random.default_rng(6)
    a = _room_scans(10, 1.0, rng, period_s=3.0)
    t = a[-1].stamp_ns
    b = [_scan(a[0].ranges, t - S // 10), _scan(a[1].ranges, t - S // 10 + 13 * S)]
    p = Params().with_values({"watchdog.timeout_periods": 10.0})
    ticks = _ticks(_feed(Engine(p), a + b))
    assert ticks == [1 * S, 2 * S]  # only the start-up ones; the 13 s gap is no dropout
