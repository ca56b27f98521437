"""R_geo: hand-computed values, strict limits, malformed scans, loop reference."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sentinel_slam.core import kernels, score_geometric
from sentinel_slam.core.geometric import geometric_rows
from sentinel_slam.params import GeometricParams, Params

from .conftest import make_scan, numba_missing
from .reference import geometric_loop

# every test here runs on the compiled kernels and on the numpy path
pytestmark = pytest.mark.usefixtures("kernel_backend")


def test_hand_computed_mixed_scan():
    # valid: 1, 2, 3; invalid: inf, nan, == r_min, == r_max, negative
    scan = make_scan([1, 2, 3, np.inf, np.nan, 0.25, 12.0, -1.0])
    res, valid = score_geometric(scan, GeometricParams())
    assert res.n_beams == 8
    assert res.n_valid == 3
    assert res.validity == 3 / 8
    assert res.variance == pytest.approx(2 / 3, rel=1e-15)
    s = 1 - (2 / 3) / 2.0
    assert res.r_geo == pytest.approx(0.6 * 3 / 8 + 0.4 * s, rel=1e-15)
    assert res.r_geo == pytest.approx(0.4916666666666667, rel=1e-15)
    assert valid.tolist() == [True, True, True, False, False, False, False, False]
    assert res.reason == ""


def test_strict_inequalities_at_limits():
    lo, hi = np.float32(0.25), np.float32(12.0)
    just_above = np.nextafter(lo, np.float32(1))
    just_below = np.nextafter(hi, np.float32(0))
    scan = make_scan([lo, just_above, just_below, hi])
    res, valid = score_geometric(scan)
    assert valid.tolist() == [False, True, True, False]
    assert res.validity == 0.5


def test_limits_compared_in_float64():
    # float32(0.15) is 0.150000006 > 0.15: valid against a float64 limit of 0.15.
    scan = make_scan([0.15, 1.0], range_min=0.15)
    _, valid = score_geometric(scan)
    assert valid.tolist() == [True, True]


def test_constant_scan_has_full_variance_score():
    res, _ = score_geometric(make_scan([2.0] * 10))
    assert res.variance == 0.0
    assert res.r_geo == 1.0


def test_large_variance_clamps_s_to_zero():
    res, _ = score_geometric(make_scan([0.5, 4.5]))  # var = 4 > var_max = 2
    assert res.variance == 4.0
    assert res.r_geo == pytest.approx(0.6)


def test_single_valid_beam_has_s_zero():
    res, _ = score_geometric(make_scan([1.0, np.inf, np.inf, np.inf]))
    assert res.n_valid == 1
    assert res.r_geo == pytest.approx(0.6 * 0.25)


def test_no_valid_beam():
    res, valid = score_geometric(make_scan([np.inf, np.nan, 0.0]))
    assert (res.r_geo, res.validity, res.variance, res.n_valid) == (0.0, 0.0, 0.0, 0)
    assert not valid.any()


def test_alpha_and_var_max_are_used():
    g = GeometricParams(alpha=0.25, var_max=8.0)
    res, _ = score_geometric(make_scan([1, 2, 3, np.inf]), g)
    assert res.r_geo == pytest.approx(0.25 * 0.75 + 0.75 * (1 - (2 / 3) / 8))


def test_override_range_limits():
    p = Params().with_values(
        {"geometric.override_range_limits": True, "geometric.r_min": 1.0, "geometric.r_max": 3.0}
    )
    res, valid = score_geometric(make_scan([0.5, 1.0, 2.0, 3.0, 5.0]), p.geometric)
    assert valid.tolist() == [False, False, True, False, False]
    # message limits are irrelevant (even broken ones) when overridden
    res, _ = score_geometric(make_scan([2.0, 2.5], range_min=5, range_max=1), p.geometric)
    assert res.reason == ""
    assert res.n_valid == 2


@pytest.mark.parametrize(
    ("kwargs", "reason"),
    [
        ({"ranges": []}, "empty scan"),
        ({"ranges": [1.0, 2.0], "angle_increment": 0.0}, "bad angle_increment"),
        ({"ranges": [1.0, 2.0], "angle_increment": math.nan}, "bad angle_increment"),
        ({"ranges": [1.0, 2.0], "angle_increment": math.inf}, "bad angle_increment"),
        ({"ranges": [1.0, 2.0], "angle_min": math.nan}, "bad angle_min"),
        ({"ranges": [1.0, 2.0], "range_min": 5.0, "range_max": 5.0}, "bad range limits"),
        ({"ranges": [1.0, 2.0], "range_min": 6.0, "range_max": 5.0}, "bad range limits"),
        ({"ranges": [1.0, 2.0], "range_max": math.inf}, "bad range limits"),
        ({"ranges": [1.0, 2.0], "range_min": math.nan}, "bad range limits"),
        ({"ranges": [1.0, 2.0], "intensities": [1.0, 2.0, 3.0]}, "intensities length mismatch"),
    ],
)
def test_malformed_scans_score_zero_with_reason(kwargs, reason):
    scan = make_scan(**kwargs)
    res, valid = score_geometric(scan)
    assert res.reason == reason
    assert res.r_geo == 0.0
    assert valid.shape == (scan.ranges.size,)
    assert not valid.any()


def test_matching_or_empty_intensities_are_fine():
    for inten in ([], [5.0, 6.0]):
        res, _ = score_geometric(make_scan([1.0, 2.0], intensities=inten))
        assert res.reason == ""


def test_two_dimensional_ranges_are_flagged():
    from sentinel_slam.types import Scan

    scan = Scan(ranges=np.ones((2, 3), np.float32), angle_min=0.0, angle_increment=0.1,
                range_min=0.1, range_max=5.0, stamp_ns=0)
    res, _ = score_geometric(scan)
    assert res.reason == "bad ranges"
    assert res.r_geo == 0.0


@pytest.mark.parametrize("seed", range(20))
def test_matches_loop_reference(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 3000))
    r = rng.uniform(-1, 15, n).astype(np.float32)
    r[rng.random(n) < 0.1] = np.inf
    r[rng.random(n) < 0.05] = np.nan
    r[rng.random(n) < 0.02] = 0.25
    res, _ = score_geometric(make_scan(r))
    ref = geometric_loop(r, 0.25, 12.0)
    assert res.n_valid == ref[3]
    assert res.validity == ref[1]
    assert res.variance == pytest.approx(ref[2], rel=1e-12, abs=1e-15)
    assert res.r_geo == pytest.approx(ref[0], rel=1e-12, abs=1e-15)


def test_rows_kernel_is_row_independent():
    # The batch scorer relies on a row's result not depending on its neighbours.
    rng = np.random.default_rng(3)
    x = rng.uniform(0, 14, (40, 1800))
    full = geometric_rows(x, 0.25, 12.0, 0.6, 2.0)
    for i in range(40):
        one = geometric_rows(x[i:i + 1], 0.25, 12.0, 0.6, 2.0)
        assert one[0][0] == full[0][i]
        assert one[2][0] == full[2][i]


def test_input_ranges_not_modified():
    r = np.array([1.0, np.nan, 3.0], np.float32)
    before = r.tobytes()
    score_geometric(make_scan(r))
    assert r.tobytes() == before


def _scans_for_scorer():
    """Scans the engine's fast path takes and every kind it hands back to score_geometric."""
    from dataclasses import replace

    rng = np.random.default_rng(7)
    r = rng.uniform(-1, 15, 1800).astype(np.float32)
    r[rng.random(1800) < 0.1] = np.inf
    r[rng.random(1800) < 0.05] = np.nan
    base = make_scan(r)
    yield base
    yield replace(base, ranges=r.astype(np.float64))
    yield replace(base, ranges=r.astype(">f4"))  # non-native byte order
    yield replace(base, ranges=np.asarray(r)[::2])  # strided view
    yield replace(base, range_min=np.float32(0.25), range_max=12)  # not plain floats
    yield replace(base, intensities=np.ones(1800, np.float32))
    yield make_scan(r[:5], intensities=[1.0, 2.0, 3.0])
    yield make_scan([])
    for field, bad in (("angle_increment", 0.0), ("angle_increment", math.inf),
                       ("angle_min", math.nan), ("range_min", 12.0), ("range_max", math.nan),
                       ("range_min", -math.inf)):
        yield replace(base, **{field: bad})


@pytest.mark.skipif(numba_missing(), reason="numba is not installed")
@pytest.mark.parametrize("override", [False, True])
@pytest.mark.parametrize("limit", [None, 0.5, 3.0])
def test_scorer_equals_score_geometric(override, limit):
    from sentinel_slam.core.geometric import GeometricScorer

    p = Params().with_values({"geometric.override_range_limits": override,
                              "geometric.r_min": 0.5, "geometric.r_max": 10.0}).geometric
    scorer = GeometricScorer(p)
    for scan in _scans_for_scorer():
        # the compiled path's quick checks hand every scan they do not take to the full
        # checks; on the numpy path every scan gets the full checks
        (fast, fv), (slow, sv) = kernels.on_both(lambda s=scan: scorer.score(s, limit))
        assert fast == slow  # every field, bit for bit (the reason of a malformed scan too)
        assert type(fast) is type(slow)
        assert np.array_equal(fv, sv)
        assert fv.dtype == np.bool_
        assert score_geometric(scan, p, limit)[0] == fast


def test_scorer_follows_the_scan_length():
    from sentinel_slam.core.geometric import GeometricScorer

    scorer = GeometricScorer()
    rng = np.random.default_rng(3)
    for n in (1800, 7, 1800, 129, 4000, 1):
        scan = make_scan(rng.uniform(0.0, 14.0, n))
        assert scorer.score(scan)[0] == score_geometric(scan)[0]
        res = scorer.score(scan)[0]
        r, v, var, k = geometric_loop(scan.ranges, scan.range_min, scan.range_max)
        assert (res.n_valid, res.validity) == (k, v)
        assert res.variance == pytest.approx(var, rel=1e-12, abs=1e-15)
        assert res.r_geo == pytest.approx(r, rel=1e-12, abs=1e-15)
