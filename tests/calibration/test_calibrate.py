"""sentinel_slam.apps.calibrate on synthetic clean statistics: the stated rules, the bound, the
file."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from sentinel_slam.apps.calibrate import (
    BagStats,
    confident_threshold,
    learn,
    not_passed_share,
    replay,
    scores,
    upper_bound,
    write_calibration,
)
from sentinel_slam.errors import InputError
from sentinel_slam.params import get_profile, load_params, params_from_yaml
from sentinel_slam.types import GateState


def _stats(v, q, ticks_after=(), name="bag", r_cross=None):
    """BagStats of scans with validity v and dispersion q; a watchdog tick after each index in
    `ticks_after`."""
    rows = []
    for i, (vi, qi) in enumerate(zip(v, q, strict=True)):
        rows.append((False, vi, qi, 180, True, math.nan if r_cross is None else r_cross[i]))
        if i in ticks_after:
            rows.append((True, 0.0, 0.0, 0, False, math.nan))
    a = list(zip(*rows, strict=True))
    return BagStats(
        name=name, is_tick=np.array(a[0]), validity=np.array(a[1], dtype=float),
        dispersion=np.array(a[2], dtype=float), n_valid=np.array(a[3]),
        usable=np.array(a[4]), r_cross=np.array(a[5], dtype=float),
        lidar_only=r_cross is None, spacing_s=np.full(len(v) - 1, 3.0),
    )


def _building(n, rng, name="bag"):
    v = np.clip(1.0 - rng.exponential(0.03, n), 0.6, 1.0)
    q = rng.lognormal(np.log(0.5), 0.35, n)  # var(ln b)-like dispersion of clean scans
    return _stats(v, q, name=name)


def test_upper_bound_is_clopper_pearson():
    # no event in n trials: 1 - (1 - c)^(1/n)
    assert upper_bound(0, 100) == pytest.approx(1 - 0.05 ** (1 / 100), rel=1e-9)
    assert upper_bound(5, 100) > 0.05
    assert upper_bound(100, 100) == 1.0


def test_confident_threshold_respects_the_bound():
    rng = np.random.default_rng(0)
    x = rng.uniform(0.0, 1.0, 2000)
    t, m, bound = confident_threshold(x, 0.05)
    assert bound <= 0.05
    assert m == np.count_nonzero(x <= t)
    # the next order statistic would break the bound: t is as high as allowed
    assert upper_bound(m + 1, x.size) > 0.05
    assert 0.03 < m / x.size < 0.05
    # a true false-alarm rate at t of about t (uniform) is below the target
    assert t < 0.05


def test_confident_threshold_with_too_few_values():
    t, m, bound = confident_threshold(np.array([0.8, 0.9, 0.95]), 0.05)
    assert m == 0
    assert t == pytest.approx(0.4)  # half the smallest value
    assert bound > 0.05
    with pytest.raises(InputError):
        confident_threshold(np.array([]), 0.05)


def test_learn_applies_the_stated_rules():
    rng = np.random.default_rng(1)
    st = _building(3000, rng)
    base = get_profile("deployment")
    fa = 0.05
    cal = learn([st], base, fa, tighten=True)
    g = cal.params.geometric
    assert g.validity_floor == pytest.approx(np.quantile(st.validity, fa / 2))
    q = st.dispersion
    assert g.rel_var_max == pytest.approx(max(8 * np.median(q), np.quantile(q, 1 - fa / 2)))
    assert g.var_max == base.geometric.var_max  # the log model's limit is rel_var_max
    r = scores(st, cal.params)
    share = np.mean(r <= cal.params.gate.pass_above)
    assert share <= fa
    assert share > 0.6 * fa  # as strict as the clean data allow, not looser
    assert cal.params.gate.reject_below <= cal.params.gate.pass_above / 2
    assert cal.params.watchdog.timeout_periods == 10.0
    assert cal.training["total"] <= fa
    assert cal.params.profile == "deployment"
    assert cal.params.profile_label == "deployment+calibrated"
    assert "1 clean bag(s)" in cal.params.calibration


def test_learn_on_a_paper_base_sets_var_max():
    rng = np.random.default_rng(2)
    v = np.ones(500)
    q = rng.lognormal(np.log(6.0), 0.5, 500)  # absolute variances of a building [m^2]
    cal = learn([_stats(v, q)], get_profile("paper"), 0.05)
    assert cal.params.geometric.var_max == pytest.approx(8 * np.median(q), rel=1e-9)
    assert cal.params.geometric.validity_floor == 1.0
    assert cal.limit_key == "var_max"
    assert cal.base_share["total"] > 0.9  # the paper distrusts these scans
    assert cal.training["total"] <= 0.05


def test_pass_above_capped_at_the_base_unless_tighten():
    rng = np.random.default_rng(3)
    st = _building(2000, rng)
    base = get_profile("deployment")
    tight = learn([st], base, 0.05, tighten=True)
    assert tight.params.gate.pass_above > base.gate.pass_above
    assert tight.tightened
    default = learn([st], base, 0.05)
    assert default.params.gate.pass_above == base.gate.pass_above
    assert not default.tightened
    assert "without --tighten" in default.report()
    assert "--tighten" in tight.report()


def test_default_may_loosen_the_gate():
    # A building whose clean scans mostly score below the base's 0.6: the cap only stops
    # tightening, the threshold still comes down to meet the target.
    rng = np.random.default_rng(9)
    v = np.clip(rng.normal(0.45, 0.05, 2000), 0.05, 1.0)
    st = _stats(v, rng.lognormal(np.log(0.5), 0.3, 2000))
    base = get_profile("deployment").with_values({"adaptation.margin": 1.0})
    cal = learn([st], base, 0.05)
    assert cal.params.gate.pass_above <= base.gate.pass_above
    assert np.mean(scores(st, cal.params) <= cal.params.gate.pass_above) <= 0.05


def test_held_out_estimate_with_two_bags():
    rng = np.random.default_rng(4)
    a = _building(800, rng, "a")
    b_v = np.clip(1.0 - rng.exponential(0.08, 800), 0.5, 1.0)  # more open space: fewer returns
    b = _stats(b_v, rng.lognormal(np.log(0.5), 0.35, 800), name="b")
    cal = learn([a, b], get_profile("deployment"), 0.05, tighten=True)
    assert set(cal.held_out) == {"a", "b"}
    # tightened on `a` alone, `b` loses more scans than the target: the estimate says so
    assert cal.held_out["b"]["total"] > 0.05
    assert cal.held_out_mean == pytest.approx(np.mean([x["total"]
                                                       for x in cal.held_out.values()]))
    assert "other building" in cal.report()
    # the default (never tighter than the base) transfers better
    default = learn([a, b], get_profile("deployment"), 0.05)
    assert default.held_out["b"]["total"] < cal.held_out["b"]["total"]


def test_one_bag_says_the_transfer_is_not_estimated():
    rng = np.random.default_rng(10)
    cal = learn([_building(400, rng)], get_profile("deployment"), 0.05)
    assert not cal.held_out
    assert math.isnan(cal.held_out_mean)
    assert "not estimated from one bag" in cal.report()
    assert "belongs to the building" in cal.report()


def test_dropouts_count_as_held_scans():
    rng = np.random.default_rng(5)
    st = _building(300, rng)
    v, q = st.validity, st.dispersion
    p = learn([st], get_profile("deployment"), 0.05).params
    one_tick = _stats(v, q, ticks_after={100})
    assert not_passed_share(one_tick, p)["hysteresis"] == 0.0
    # 6 ticks in a row (a long silence): REJECT, then 10 good frames in a row to come back
    rows = []
    for i in range(300):
        rows.append((False, v[i], q[i], 180, True, math.nan))
        if i == 100:
            rows.extend([(True, 0.0, 0.0, 0, False, math.nan)] * 6)
    a = list(zip(*rows, strict=True))
    silent = BagStats("s", np.array(a[0]), np.array(a[1]), np.array(a[2]), np.array(a[3]),
                      np.array(a[4]), np.array(a[5]), True, np.ones(1))
    states = replay(silent, p)
    assert GateState.REJECT.value in set(states)
    share = not_passed_share(silent, p)
    assert share["hysteresis"] >= 9 / 300
    assert share["total"] == pytest.approx(share["score"] + share["hysteresis"])


def test_fused_scores_use_r_cross():
    v = np.ones(50)
    q = np.full(50, 0.5)
    st = _stats(v, q, r_cross=np.full(50, 0.2))
    p = get_profile("deployment")
    r = scores(st, p)
    r_geo = 0.6 + 0.4 * (1 - 0.5 / 3.2)
    np.testing.assert_allclose(r, 0.69 * r_geo + 0.31 * 0.2)


@pytest.mark.parametrize("fa", [0.0, 0.5, -0.1, 1.0])
def test_bad_false_alarm(fa):
    rng = np.random.default_rng(6)
    with pytest.raises(InputError, match="false-alarm"):
        learn([_building(100, rng)], get_profile("deployment"), fa)


def test_split_keeps_time_order():
    rng = np.random.default_rng(7)
    st = _building(101, rng)
    first, rest = st.split(0.5)
    assert first.scans + rest.scans == 101
    assert abs(first.scans - rest.scans) <= 1
    np.testing.assert_array_equal(np.concatenate([first.validity, rest.validity]), st.validity)


def test_written_file_loads_back_and_is_atomic(tmp_path):
    rng = np.random.default_rng(8)
    cal = learn([_building(500, rng)], get_profile("deployment"), 0.05)
    out = tmp_path / "params.yaml"
    write_calibration(cal, out)
    text = out.read_text()
    assert text.startswith("# Learned by `sentinel calibrate`")
    assert "belongs to the building it was learned in" in text.splitlines()[0]
    loaded = load_params(out)
    assert loaded == cal.params
    assert params_from_yaml(text).profile_label == "deployment+calibrated"
    with pytest.raises(InputError, match="exists"):
        write_calibration(cal, out)
    write_calibration(cal, out, force=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["params.yaml"]


def test_replay_follows_the_engine_with_counts_in_seconds():
    """The calibration's gate replay uses the period the engine's watchdog knew at each row,
    so a slow recording's dropouts are held for as long as the engine holds them."""
    from sentinel_slam.apps.calibrate import VerdictCollector
    from sentinel_slam.core import Engine
    from sentinel_slam.types import Scan

    rng = np.random.default_rng(9)
    p = get_profile("deployment")
    eng = Engine(p)
    col = VerdictCollector(p)
    verdicts = []
    t = 0
    for i in range(120):
        r = rng.uniform(1.0, 6.0, 180).astype(np.float32)
        sc = Scan(ranges=r, angle_min=-math.pi / 2, angle_increment=math.pi / 180,
                  range_min=0.0, range_max=80.0, stamp_ns=t)
        for v in eng.feed_scan(sc):
            col(v)
            verdicts.append(v)
        t += 3_000_000_000 + (40_000_000_000 if i in (30, 80) else 0)  # two 43 s silences
    engine_gates = [v.gate.value for v in verdicts]
    a = list(zip(*col.rows, strict=True))
    st = BagStats("slow", np.array(a[0]), np.array(a[1], dtype=float),
                  np.array(a[2], dtype=float), np.array(a[3]), np.array(a[4]),
                  np.array(a[5], dtype=float), True, np.full(119, 3.0),
                  period_ns=np.asarray(col.periods, dtype=np.int64))
    assert replay(st, p).tolist() == engine_gates
    # ticks at +30, 33, ..., 42 s: REJECT from the 2nd, then 1 more scan held; twice
    assert engine_gates.count(GateState.REJECT.value) == 2 * (4 + 1)
    # without the periods the replay falls back to the frame counts: 10 scans held each time
    untimed = replay(dataclasses.replace(st, period_ns=None), p).tolist()
    assert untimed.count(GateState.REJECT.value) > engine_gates.count(GateState.REJECT.value)


@pytest.mark.parametrize("profile", ["paper", "deployment"])
def test_rescored_r_and_gate_are_the_engines_on_every_verdict(profile):
    """R and the gate recomputed from what the verdicts carry equal the engine's own values,
    malformed scans, scans with one valid beam and watchdog ticks included."""
    from sentinel_slam.apps.calibrate import VerdictCollector
    from sentinel_slam.core import Engine
    from sentinel_slam.types import Scan

    rng = np.random.default_rng(21)
    p = get_profile(profile).with_values({"adaptation.enabled": False})
    eng = Engine(p)
    col = VerdictCollector(p)
    verdicts = []
    t = 0
    for i in range(300):
        r = rng.uniform(0.5, 3.0 + 4.0 * (i // 50 % 2), 180).astype(np.float32)
        r[rng.random(180) < [0.0, 0.5, 0.9][i // 30 % 3]] = np.inf
        if i % 37 == 3:
            r[1:] = np.inf  # one valid beam: s = 0, R_geo = alpha v
        if i % 41 == 7:
            r = np.zeros(0, np.float32)  # cannot be interpreted: R_geo = 0
        sc = Scan(ranges=r, angle_min=-math.pi / 2, angle_increment=math.pi / 180,
                  range_min=0.1, range_max=30.0, stamp_ns=t)
        for v in eng.feed_scan(sc):
            col(v)
            verdicts.append(v)
        t += 100_000_000 if i % 90 else 2_500_000_000
    a = list(zip(*col.rows, strict=True))
    st = BagStats("mixed", np.array(a[0]), np.array(a[1], dtype=float),
                  np.array(a[2], dtype=float), np.array(a[3]), np.array(a[4]),
                  np.array(a[5], dtype=float), True, np.full(299, 0.1),
                  period_ns=np.asarray(col.periods, dtype=np.int64))
    assert any(v.kind.value == "watchdog" for v in verdicts)
    assert np.array_equal(scores(st, p), [v.r for v in verdicts])
    assert replay(st, p).tolist() == [v.gate.value for v in verdicts]
    assert len({v.gate for v in verdicts}) == 3
