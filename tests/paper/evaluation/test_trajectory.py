"""evo's APE/RPE as used here, against a direct numpy computation."""

from __future__ import annotations

import numpy as np
import pytest

from sentinel_slam.paper.evaluation.poses import relative, wrap_angle
from sentinel_slam.paper.evaluation.trajectory import pooled_stats, trajectory_errors

T0 = 1_700_000_000_000_000_000


def _trajectories(n=120, seed=5):
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.1
    truth = np.column_stack([np.cos(t / 3), np.sin(t / 2), wrap_angle(0.8 * t)])
    est = truth + np.column_stack([rng.normal(0, 0.02, n), rng.normal(0, 0.03, n),
                                   rng.normal(0, 0.05, n)])
    est[:, 2] = wrap_angle(est[:, 2])
    stamps = T0 + np.rint(t * 1e9).astype(np.int64)
    return stamps, est, truth


def test_ape_matches_numpy():
    stamps, est, truth = _trajectories()
    e = trajectory_errors(stamps, est, truth)
    np.testing.assert_allclose(e.ape_trans_m, np.hypot(*(est[:, :2] - truth[:, :2]).T),
                               atol=1e-9)
    np.testing.assert_allclose(e.ape_rot_deg,
                               np.degrees(np.abs(wrap_angle(est[:, 2] - truth[:, 2]))),
                               atol=1e-6)


@pytest.mark.parametrize("delta", [1, 10])
def test_rpe_matches_numpy(delta):
    stamps, est, truth = _trajectories()
    e = trajectory_errors(stamps, est, truth, rpe_delta_frames=delta)
    i = np.arange(len(stamps) - delta)
    j = i + delta
    np.testing.assert_array_equal(e.rpe_start, i)
    d_ref = relative(truth[i], truth[j])
    d_est = relative(est[i], est[j])
    err = relative(d_ref, d_est)  # (ref_i^-1 ref_j)^-1 (est_i^-1 est_j)
    np.testing.assert_allclose(e.rpe_trans_m, np.hypot(err[:, 0], err[:, 1]), atol=1e-9)
    np.testing.assert_allclose(e.rpe_rot_deg, np.degrees(np.abs(err[:, 2])), atol=1e-6)


def test_pooled_and_per_tile_statistics():
    stamps, est, truth = _trajectories()
    a = trajectory_errors(stamps, est, truth)
    b = trajectory_errors(stamps, truth, truth)  # a perfect run
    tiles = np.where(np.arange(len(stamps)) < 60, "T1", "T2")
    s = pooled_stats([a, b], [tiles, tiles])
    both = np.concatenate([a.ape_trans_m, b.ape_trans_m])
    assert s["ape_trans_m"]["rmse"] == pytest.approx(np.sqrt(np.mean(both ** 2)))
    assert s["ape_trans_m"]["max"] == pytest.approx(a.ape_trans_m.max())
    t1 = np.concatenate([a.ape_trans_m[:60], b.ape_trans_m[:60]])
    assert s["tiles"]["T1"]["ape_trans_m"]["rmse"] == pytest.approx(np.sqrt(np.mean(t1 ** 2)))
    assert s["tiles"]["T2"]["ape_trans_m"]["n"] == 2 * 60
    # An RPE pair belongs to the tile it starts in.
    assert s["tiles"]["T1"]["rpe_trans_m"]["n"] == 2 * 60
    assert b.ape_trans_m.max() == 0.0


def test_mismatched_inputs_raise():
    stamps, est, truth = _trajectories()
    with pytest.raises(ValueError, match="align"):
        trajectory_errors(stamps[:-1], est, truth)
