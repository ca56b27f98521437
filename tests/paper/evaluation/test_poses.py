"""SE(2) helpers, odometry sampling and motion-compensated scan points."""

from __future__ import annotations

import numpy as np

from sentinel_slam.paper.evaluation.poses import (
    compose,
    deskewed_points,
    matrix_to_pose,
    planar_mount,
    pose_to_matrix,
    relative,
    sample_track,
)


def _rand_poses(rng, n):
    return np.column_stack([rng.uniform(-3, 3, n), rng.uniform(-3, 3, n),
                            rng.uniform(-np.pi, np.pi, n)])


def test_compose_relative_match_matrices():
    rng = np.random.default_rng(1)
    a, b = _rand_poses(rng, 50), _rand_poses(rng, 50)
    ab = compose(a, b)
    for i in range(50):
        m = pose_to_matrix(a[i]) @ pose_to_matrix(b[i])
        np.testing.assert_allclose(ab[i], matrix_to_pose(m), atol=1e-12)
        rel = np.linalg.inv(pose_to_matrix(a[i])) @ pose_to_matrix(ab[i])
        np.testing.assert_allclose(relative(a[i], ab[i]), matrix_to_pose(rel), atol=1e-12)
    np.testing.assert_allclose(relative(a, ab), np.column_stack([b[:, :2], np.angle(
        np.exp(1j * b[:, 2]))]), atol=1e-12)


def test_sample_track_interpolates_yaw_across_pi():
    st = np.array([0, 1_000_000_000], dtype=np.int64) + 1_700_000_000_000_000_000
    yaw = np.array([np.pi - 0.1, -np.pi + 0.1])  # +0.2 rad through +pi
    p = sample_track(st, np.array([0.0, 1.0]), np.array([0.0, 2.0]), yaw,
                     np.array([st[0] + 500_000_000]))
    np.testing.assert_allclose(p[0, :2], [0.5, 1.0])
    assert abs(abs(p[0, 2]) - np.pi) < 1e-9


def _wall_distance(pts, world):
    segs = np.array([(*w.p0, *w.p1) for w in world.walls])
    a, b = segs[:, :2], segs[:, 2:]
    ab = b - a
    t = np.clip(((pts[:, None, :] - a) * ab).sum(-1) / (ab * ab).sum(-1), 0, 1)
    proj = a + t[..., None] * ab
    return np.linalg.norm(pts[:, None, :] - proj, axis=-1).min(axis=1)


def test_deskew_puts_a_turning_scan_on_the_walls(clean_run):
    run = clean_run
    t = (np.array([s.stamp_ns for s in run.scans]) - run.start_ns) * 1e-9
    _, _, _, _, w = run.trajectory.sample(t)
    k = int(np.argmax(np.abs(w)))  # turning in place at the yaw-rate limit
    assert abs(w[k]) > 0.5
    scan = run.scans[k]
    x0, y0, a0, _, _ = run.trajectory.sample(np.array([t[k]]))
    x1, y1, a1, _, _ = run.trajectory.sample(np.array([t[k] + scan.scan_time]))
    start = np.array([x0[0], y0[0], a0[0]])
    sweep = relative(start, np.array([x1[0], y1[0], a1[0]]))
    mount = planar_mount(run.tf_static[0])
    good = run.beam_events[k] == 1  # DIFFUSE returns only
    errs = {}
    for name, sw in (("deskewed", sweep), ("raw", np.zeros(3))):
        pts, _, idx = deskewed_points(scan, scan.ranges, mount, sw)
        keep = good[idx]
        world_pts = compose(start, np.column_stack([pts, np.zeros(len(pts))]))[keep, :2]
        errs[name] = float(np.percentile(_wall_distance(world_pts, run.world), 90))
    # Range noise is 1 cm; the uncompensated sweep smears the late beams by several cm.
    assert errs["deskewed"] < 0.02
    assert errs["raw"] > 2 * errs["deskewed"]
