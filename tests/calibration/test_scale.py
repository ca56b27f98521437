"""core.scale: dispersion models against plain loops, the validity floor, the online baseline."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sentinel_slam.core.scale import (
    DispersionBaseline,
    dispersion_rows,
    may_learn,
    model_limit,
    validity_term,
    variance_score,
)
from sentinel_slam.params import AdaptationParams, GeometricParams
from sentinel_slam.types import GateState

S = 1_000_000_000


def _loop_q(row, lo, hi, model):
    vals = [float(b) for b in row if math.isfinite(b) and lo < b < hi]
    if model == "absolute":
        if not vals:
            return 0.0
        m = sum(vals) / len(vals)
        return sum((b - m) ** 2 for b in vals) / len(vals)
    vals = [b for b in vals if b > 0]
    if len(vals) < 2:
        return math.inf
    if model == "log":
        ys = [math.log(b) for b in vals]
        m = sum(ys) / len(ys)
        return sum((y - m) ** 2 for y in ys) / len(ys)
    m = sum(vals) / len(vals)
    return (sum((b - m) ** 2 for b in vals) / len(vals)) / (m * m)


def _rows(x, lo, hi):
    valid = (x > lo) & (x < hi)
    n = np.maximum(np.count_nonzero(valid, axis=1), 1)
    mean = np.where(valid, x, 0.0).sum(axis=1) / n
    d = np.where(valid, x - mean[:, None], 0.0)
    return valid, (d * d).sum(axis=1) / n


@pytest.mark.parametrize("model", ["absolute", "log", "relative"])
def test_dispersion_matches_plain_loop(model):
    rng = np.random.default_rng(3)
    x = rng.uniform(0.1, 30.0, size=(40, 181))
    x[rng.random(x.shape) < 0.1] = np.inf
    x[rng.random(x.shape) < 0.05] = np.nan
    x[5, :] = np.inf  # no valid beam
    x[6, 1:] = np.inf  # one valid beam
    valid, var = _rows(x, 0.0, 25.0)
    q = dispersion_rows(x, valid, var, model)
    ref = np.array([_loop_q(r, 0.0, 25.0, model) for r in x])
    if model != "absolute":
        assert np.isinf(q[5])
        assert np.isinf(q[6])
    np.testing.assert_allclose(q, ref, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("model", ["log", "relative"])
def test_dimensionless_models_ignore_the_scale_of_the_room(model):
    rng = np.random.default_rng(4)
    x = rng.uniform(0.3, 2.5, size=(10, 360))
    big = x * 12.5  # the same shapes in a room 12.5 times larger
    q_small = dispersion_rows(x, *_rows(x, 0.0, 100.0), model)
    q_big = dispersion_rows(big, *_rows(big, 0.0, 100.0), model)
    np.testing.assert_allclose(q_small, q_big, rtol=1e-9)
    # ...while the paper's absolute variance grows with the square of the scale.
    v_small = dispersion_rows(x, *_rows(x, 0.0, 100.0), "absolute")
    v_big = dispersion_rows(big, *_rows(big, 0.0, 100.0), "absolute")
    np.testing.assert_allclose(v_big, v_small * 12.5**2, rtol=1e-9)


def test_log_and_relative_agree_for_small_dispersion():
    rng = np.random.default_rng(5)
    x = 3.0 + rng.normal(0.0, 0.03, size=(5, 500))
    valid, var = _rows(x, 0.0, 10.0)
    ql = dispersion_rows(x, valid, var, "log")
    qr = dispersion_rows(x, valid, var, "relative")
    np.testing.assert_allclose(ql, qr, rtol=0.01)


def test_unknown_model_raises():
    x = np.ones((1, 3))
    with pytest.raises(ValueError, match="variance model"):
        dispersion_rows(x, x > 0, np.zeros(1), "cubic")


def test_variance_score_is_the_paper_formula():
    q = np.array([0.0, 1.0, 2.0, 3.0, 0.5])
    n = np.array([5, 5, 5, 5, 1])
    s = variance_score(q, 2.0, n)
    np.testing.assert_array_equal(s, [1.0, 0.5, 0.0, 0.0, 0.0])
    assert variance_score(np.array([np.inf]), 3.0, np.array([9]))[0] == 0.0


def test_validity_term():
    v = np.array([0.2, 0.9, 1.0])
    assert validity_term(v, 1.0) is v
    np.testing.assert_allclose(validity_term(v, 0.9), [0.2 / 0.9, 1.0, 1.0])


def test_model_limit():
    g = GeometricParams()
    assert model_limit(g) == 2.0
    import dataclasses

    assert model_limit(dataclasses.replace(g, variance_model="log", rel_var_max=2.5)) == 2.5


# ---------------------------------------------------------------------- guard


def _learn(**kw):
    args = {"params": AdaptationParams(enabled=True), "warming": False, "usable": True,
            "validity": 0.95, "gate": GateState.PASS, "r_cross": None}
    args.update(kw)
    return may_learn(**args)


def test_may_learn_from_a_normal_scan():
    assert _learn()
    assert _learn(r_cross=0.9)


@pytest.mark.parametrize(
    "kw",
    [
        {"usable": False},
        {"validity": 0.3},  # glass: beams lost
        {"validity": math.nan},
        {"gate": GateState.REJECT},
        {"gate": GateState.REJECT, "warming": True},
        {"r_cross": 0.4},  # the camera disagrees: reflective failure
        {"r_cross": 0.0},  # stale camera
        {"gate": GateState.DEGRADED},  # after warm-up only passed scans teach
    ],
)
def test_may_learn_is_frozen_when_something_is_wrong(kw):
    assert not _learn(**kw)


def test_degraded_scans_teach_during_warmup_or_when_allowed():
    assert _learn(gate=GateState.DEGRADED, warming=True)
    p = AdaptationParams(enabled=True, freeze_when_degraded=False)
    assert _learn(gate=GateState.DEGRADED, params=p)


# ---------------------------------------------------------------------- baseline


def test_disabled_baseline_is_the_configured_limit():
    b = DispersionBaseline(AdaptationParams(enabled=False), 2.0)
    for i in range(50):
        b.observe(i * S, 40.0, learn=True)
    assert b.limit() == 2.0
    assert b.baseline is None


def test_warmup_median_then_frozen():
    b = DispersionBaseline(AdaptationParams(enabled=True, warmup_s=10.0, margin=8.0), 2.0)
    assert b.limit() == 2.0
    b.observe(0, 5.0, learn=True)
    assert b.limit() == 40.0  # from the very first accepted scan
    for i, q in enumerate([7.0, 3.0, 100.0, 6.0], start=1):
        b.observe(i * S, q, learn=True)
    assert b.baseline == 6.0  # the median resists the outlier
    b.observe(5 * S, 1000.0, learn=False)  # frozen scans teach nothing
    assert b.baseline == 6.0
    assert b.warming
    b.observe(10 * S, 6.0, learn=True)
    assert not b.warming
    b.observe(11 * S, 500.0, learn=True)  # tau = 0: frozen after warm-up
    assert b.baseline == 6.0
    assert b.limit() == 48.0


def test_learned_limit_never_tightens_the_configured_one():
    b = DispersionBaseline(AdaptationParams(enabled=True, warmup_s=1.0, margin=8.0), 2.0)
    b.observe(0, 0.1, learn=True)
    assert b.limit() == 2.0


def test_warmup_needs_a_sample_and_ignores_backward_stamps():
    b = DispersionBaseline(AdaptationParams(enabled=True, warmup_s=10.0), 2.0)
    b.observe(100 * S, 4.0, learn=False)
    b.observe(200 * S, 4.0, learn=False)  # warm-up time is over, but nothing learned yet
    assert b.warming
    assert b.baseline is None
    b.observe(201 * S, 4.0, learn=True)
    assert not b.warming
    c = DispersionBaseline(AdaptationParams(enabled=True, warmup_s=10.0), 2.0)
    c.observe(100 * S, 4.0, learn=True)
    c.observe(95 * S, 4.0, learn=True)  # backwards: elapsed stays 0, not -5 or +5
    c.observe(105 * S, 4.0, learn=True)
    assert c.warming
    c.observe(110 * S, 4.0, learn=True)
    assert not c.warming


def test_running_baseline_follows_a_lasting_change_with_bounded_steps():
    p = AdaptationParams(enabled=True, warmup_s=1.0, tau_s=20.0, margin=8.0)
    b = DispersionBaseline(p, 2.0)
    b.observe(0, 1.0, learn=True)
    b.observe(1 * S, 1.0, learn=True)
    assert not b.warming
    assert b.baseline == 1.0
    # one scan of a huge value moves the baseline by at most a factor 2 ** (1 - e^(-dt/tau))
    b.observe(2 * S, 1e6, learn=True)
    w = -math.expm1(-1 / 20)
    assert b.baseline == pytest.approx(2.0**w)
    # a hall: dispersion 10 at 10 Hz. The clipped steps make the approach linear in the log
    # (ln 2 per tau) while far away: ~1 minute to get within a factor 1.5, 3 minutes to settle.
    t = 2 * S
    for _ in range(600):
        t += S // 10
        b.observe(t, 10.0, learn=True)
    assert 10.0 / 1.5 < b.baseline < 10.0
    for _ in range(1200):
        t += S // 10
        b.observe(t, 10.0, learn=True)
    assert b.baseline == pytest.approx(10.0, rel=0.05)
    # a scan stamped before the last learned one carries no weight
    before = b.baseline
    b.observe(t - 5 * S, 0.01, learn=True)
    assert b.baseline == before
