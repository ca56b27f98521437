"""Sector score: local median against a loop reference, flags, sector maps, the paper statistic."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from sentinel_slam.core.detectors.sector import (
    local_inconsistency,
    local_median,
    score_sectors,
    sector_bounds,
)
from sentinel_slam.core.geometric import geometric_rows

from .conftest import median_loop, room_scan, valid_of


def test_median5_is_exact_without_missing_values():
    rng = np.random.default_rng(1)
    x = rng.uniform(0.3, 5.0, 500)
    valid = np.ones(500, bool)
    got = local_median(x, valid, 2, wrap=True)
    np.testing.assert_array_equal(got, median_loop(x, valid, 2))


def test_median5_with_missing_values_stays_among_the_middle_ones():
    rng = np.random.default_rng(2)
    x = rng.uniform(0.3, 5.0, 2000)
    valid = rng.random(2000) > 0.25
    got = local_median(x, valid, 2, wrap=True)
    n = x.size
    for i in range(n):
        vals = sorted(float(x[k % n]) for k in range(i - 2, i + 3) if valid[k % n])
        if not vals:
            assert math.isnan(got[i])
        elif len(vals) == 4:  # one missing: between the middle two of the other four
            assert vals[1] <= got[i] <= vals[2]
        else:
            assert vals[0] <= got[i] <= vals[-1]
            if len(vals) == 5:
                assert got[i] == vals[2]


@pytest.mark.parametrize("wrap", [True, False])
def test_wider_window_is_the_median_of_the_valid_neighbours(wrap):
    rng = np.random.default_rng(3)
    x = rng.uniform(0.3, 5.0, 300)
    valid = rng.random(300) > 0.2
    np.testing.assert_allclose(local_median(x, valid, 3, wrap), median_loop(x, valid, 3, wrap))


def test_spikes_on_a_smooth_wall_are_flagged_and_nothing_else(det_params):
    scan, _ = room_scan(1.2, 1.4, 0.3, noise=0.01, rng=np.random.default_rng(4))
    r = scan.ranges.astype(np.float64).copy()
    spikes = np.array([40, 200, 201, 450, 600])
    r[spikes] -= 0.4                      # multipath: 40 cm short
    d = det_params.detection
    flags = local_inconsistency(r, np.isfinite(r), scan.angle_increment, 2, d.n_sigma,
                                d.range_sigma_m, d.range_sigma_rel, d.min_error_m)
    assert set(np.flatnonzero(flags)) == set(spikes.tolist())


def test_noise_within_the_sensor_model_is_not_flagged(det_params):
    # 1 cm noise, walls at every incidence (including grazing, where 1 / cos caps at 3)
    d = det_params.detection
    for seed in range(5):
        scan, _ = room_scan(0.6, 2.5, 1.0 + seed, noise=0.01, rng=np.random.default_rng(seed))
        r = scan.ranges.astype(np.float64)
        flags = local_inconsistency(r, valid_of(scan), scan.angle_increment, 2, d.n_sigma,
                                    d.range_sigma_m, d.range_sigma_rel, d.min_error_m)
        assert flags.sum() <= 2  # occlusion-edge beams at most


def test_sector_scores_match_a_loop_reference(det_params):
    scan, _ = room_scan(1.0, 1.0, 0.0, noise=0.01, rng=np.random.default_rng(5))
    r = scan.ranges.astype(np.float64).copy()
    r[100:130] = np.inf                   # a hole in one sector
    r[500:520:2] -= 0.5                   # spikes in another
    valid = np.isfinite(r)
    d = det_params.detection
    res = score_sectors(r, valid, scan.angle_increment, (0.05, 12.0), d, det_params.geometric)
    bad = local_inconsistency(r, valid, scan.angle_increment, d.sector.window, d.n_sigma,
                              d.range_sigma_m, d.range_sigma_rel, d.min_error_m)
    bounds = sector_bounds(r.size, d.sector.sectors)
    ref = [np.mean([valid[i] and not bad[i] for i in range(a, b)])
           for a, b in itertools.pairwise(bounds)]
    np.testing.assert_allclose(res.sectors, ref)
    assert res.score == min(ref)
    worst = int(np.argmin(res.sectors))
    assert bounds[worst] <= 100 < bounds[worst + 1]   # the hole is the worst sector


def test_unequal_sectors_and_geometric_statistic(det_params):
    p = det_params.with_values({"detection.sector.statistic": "geometric",
                                "detection.sector.sectors": 7})
    scan, _ = room_scan(2.0, 2.0, 0.5)
    r = scan.ranges.astype(np.float64)
    res = score_sectors(r, valid_of(scan), scan.angle_increment, (0.05, 12.0), p.detection,
                        p.geometric)
    b = sector_bounds(r.size, 7)
    assert res.sectors.shape == (7,)
    assert np.diff(b).min() < np.diff(b).max()
    for k in range(7):
        ref = geometric_rows(r[None, b[k]:b[k + 1]], 0.05, 12.0, 0.6, 2.0)[0][0]
        assert res.sectors[k] == ref
    assert not res.inconsistent.any()


def test_more_sectors_than_beams_is_one_beam_each(det_params):
    p = det_params.with_values({"detection.sector.sectors": 50})
    r = np.array([1.0, 1.0, np.inf, 1.0, 1.0, 1.0])
    res = score_sectors(r, np.isfinite(r), 0.1, (0.05, 12.0), p.detection, p.geometric)
    np.testing.assert_array_equal(res.sectors, [1, 1, 0, 1, 1, 1])
    assert res.score == 0.0
