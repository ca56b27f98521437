"""Scan-to-map registration with small_gicp and the odometry fallback."""

from __future__ import annotations

import numpy as np
import pytest

from sentinel_slam.errors import ConfigError
from sentinel_slam.paper.evaluation.localise import (
    LocaliserConfig,
    ScanToMapLocaliser,
    Status,
    odometry_only,
)
from sentinel_slam.paper.evaluation.poses import (
    compose,
    deskewed_points,
    planar_mount,
    relative,
    sample_track,
)


def _odom(run):
    st = np.array([s.stamp_ns for s in run.scans], dtype=np.int64)
    e = run.odometry_filtered
    o0 = sample_track(e.stamp_ns, e.x, e.y, e.yaw, st)
    o1 = sample_track(e.stamp_ns, e.x, e.y, e.yaw, st + 100_000_000)
    return st, o0, o1


def test_registration_recovers_an_offset(clean_run, reference):
    run = clean_run
    loc = ScanToMapLocaliser(reference)
    _, o0, o1 = _odom(run)
    mount = planar_mount(run.tf_static[0])
    for k in (5, 60, 95):
        truth = np.array([run.scan_poses[k].x, run.scan_poses[k].y, run.scan_poses[k].yaw])
        pts, _, _ = deskewed_points(run.scans[k], run.scans[k].ranges, mount,
                                    relative(o0[k], o1[k]))
        init = compose(truth, np.array([0.03, -0.02, np.radians(2.0)]))
        est, status = loc.register(pts, init)
        assert status is Status.REGISTERED
        d = relative(truth, est)
        assert np.hypot(d[0], d[1]) < 0.01
        assert abs(np.degrees(d[2])) < 0.5


def test_unusable_scans_fall_back_on_odometry(clean_run, reference):
    run = clean_run
    st, o0, o1 = _odom(run)
    n = 12
    truth0 = np.array([run.scan_poses[0].x, run.scan_poses[0].y, run.scan_poses[0].yaw])
    inf = np.full(run.scans[0].ranges.shape, np.inf, np.float32)
    ranges = [s.ranges for s in run.scans[:n]]
    ranges[4] = inf       # a REJECT scan: same beams, all +inf
    ranges[5] = None      # nothing published (reject_output: drop)
    res = ScanToMapLocaliser(reference).run(run.scans[:n], ranges, o0[:n], o1[:n],
                                            planar_mount(run.tf_static[0]), truth0)
    assert res.status[0] == Status.INITIAL
    np.testing.assert_allclose(res.poses[0], truth0)
    assert res.status[4] == Status.FEW_POINTS
    assert res.status[5] == Status.NO_SCAN
    for k in (4, 5):  # the pose is the previous estimate moved by the odometry increment
        np.testing.assert_allclose(res.poses[k], compose(res.poses[k - 1],
                                                         relative(o0[k - 1], o0[k])))
    assert (res.status[[1, 2, 3, 6, 7]] == Status.REGISTERED).all()
    odo = odometry_only(st[:n], o0[:n], truth0)
    np.testing.assert_allclose(odo.poses, compose(truth0, relative(o0[0], o0[:n])))
    assert res.counts()["registered"] == n - 3


@pytest.mark.parametrize("bad", [{"max_correspondence_m": 0.0}, {"min_inlier_ratio": 1.5},
                                 {"max_iterations": 0}, {"source_voxel_m": float("nan")}])
def test_config_is_validated(bad):
    with pytest.raises(ConfigError):
        LocaliserConfig(**bad)
