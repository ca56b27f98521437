"""Map consistency and ghosts: the ray cast against brute force, the tests on synthetic scans,
robustness to pose error, deskew, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sentinel_slam.core.detectors.ghost import ghost_flags, ghost_score
from sentinel_slam.core.map_consistency import (
    LaserMotion,
    MapConsistency,
    NearestGrid,
    SegmentMap,
    cast_rays,
    cast_segments,
)

from .conftest import N_BEAMS, ROOM, room_scan, valid_of


def _check(mc, scan, motion):
    return mc.check(scan.ranges, valid_of(scan), scan.angle_min, scan.angle_increment,
                    scan.time_increment, (scan.range_min, scan.range_max), motion,
                    scan.stamp_ns)


def cast_loop(a0, inc, n, seg, step=(0.0, 0.0)):
    """Plain loop: nearest segment along each beam from its own origin."""
    t = np.full(n, np.inf)
    for i in range(n):
        th = a0 + i * inc
        o = np.array([i * step[0], i * step[1]])
        d = np.array([math.cos(th), math.sin(th)])
        for x0, y0, x1, y1 in seg:
            a, e = np.array([x0, y0]) - o, np.array([x1 - x0, y1 - y0])
            den = d[0] * e[1] - d[1] * e[0]
            if den == 0:
                continue
            tt = (a[0] * e[1] - a[1] * e[0]) / den
            u = (a[0] * d[1] - a[1] * d[0]) / den
            if tt > 1e-6 and 0 <= u <= 1 and tt < t[i]:
                t[i] = tt
    return t


@pytest.mark.parametrize("seed", range(6))
def test_angular_sweep_cast_matches_a_loop(seed):
    rng = np.random.default_rng(seed)
    n = 360
    seg = SegmentMap(rng.uniform(-3, 3, (int(rng.integers(2, 12)), 4)))
    inc = (2 * math.pi / n) * (1 if seed % 2 else -1)
    a0 = -math.pi if inc > 0 else math.pi
    th = a0 + np.arange(n) * inc
    t, sid, den = cast_segments(a0, inc, np.cos(th), np.sin(th), seg.segments, seg.events)
    ref = cast_loop(a0, inc, n, seg.segments)
    np.testing.assert_array_equal(np.isfinite(t), np.isfinite(ref))
    np.testing.assert_allclose(t[np.isfinite(t)], ref[np.isfinite(ref)], rtol=1e-9)
    assert np.all((sid >= 0) == np.isfinite(t))
    assert np.all(np.abs(den[sid >= 0]) <= 1.0 + 1e-12)


def test_cast_with_sweep_translation_matches_per_beam_origins():
    rng = np.random.default_rng(7)
    n = 720
    step = (0.2 * 0.1 / n, 0.0)   # 0.2 m/s over a 0.1 s sweep
    inc = 2 * math.pi / n + 0.8 * 0.1 / n
    seg = SegmentMap(ROOM - np.array([1.3, 1.2, 1.3, 1.2]))
    th = -math.pi + np.arange(n) * inc
    t, _, _ = cast_segments(-math.pi, inc, np.cos(th), np.sin(th), seg.segments, seg.events,
                            step)
    ref = cast_loop(-math.pi, inc, n, seg.segments, step)
    bad = ~np.isclose(t, ref, rtol=1e-9)
    assert bad.sum() <= 2  # first-order edge crossing: at most a beam at an edge
    del rng


def test_segment_map_drops_degenerate_segments_and_lists_crossings():
    m = SegmentMap([[0, 0, 1, 1], [0, 1, 1, 0], [2, 2, 2, 2], [0, 0, np.nan, 1]])
    assert m.n_segments == 2
    assert any(np.allclose(e, [0.5, 0.5]) for e in m.events)


def test_nearest_grid_names_the_nearest_wall():
    m = SegmentMap(ROOM)
    g = m.nearest_grid()
    assert isinstance(g, NearestGrid)
    assert m.nearest_grid() is g
    rng = np.random.default_rng(8)
    x, y = rng.uniform(-0.5, 4.5, 400), rng.uniform(-0.5, 3.5, 400)
    ids = g.lookup(x, y)
    seg = m.segments
    for xi, yi, k in zip(x, y, ids, strict=True):
        a, e = seg[:, :2], seg[:, 2:] - seg[:, :2]
        u = np.clip(((xi - a[:, 0]) * e[:, 0] + (yi - a[:, 1]) * e[:, 1]) / (e * e).sum(1), 0, 1)
        d = np.hypot(xi - a[:, 0] - u * e[:, 0], yi - a[:, 1] - u * e[:, 1])
        assert d[k] <= d.min() + g.cell_m * 0.75   # exact up to the cell size
    assert g.lookup(np.array([100.0]), np.array([0.0]))[0] == -1


def test_a_perfect_scan_is_consistent(det_params, room):
    mc = MapConsistency(det_params.detection, room)
    scan, _ = room_scan(1.0, 1.2, 0.4, noise=0.01, rng=np.random.default_rng(9))
    res = _check(mc, scan, LaserMotion(1.0, 1.2, 0.4))
    assert res.reason == ""
    assert not res.inconsistent.any()
    assert not res.behind.any()
    assert not res.missing.any()
    assert ghost_score(ghost_flags(res)) == 1.0


def test_ghosts_short_returns_and_holes(det_params, room):
    mc = MapConsistency(det_params.detection, room)
    scan, _t = room_scan(1.0, 1.2, 0.4, noise=0.01, rng=np.random.default_rng(10))
    r = scan.ranges.copy()
    ghosts = np.arange(300, 330)
    short = np.arange(500, 510)
    holes = np.arange(100, 120)
    r[ghosts] += 0.6                      # folded path: behind the wall
    r[short] -= 0.3                       # multipath in front
    r[holes] = np.inf                     # dropped
    scan = type(scan)(ranges=r, angle_min=scan.angle_min, angle_increment=scan.angle_increment,
                      range_min=scan.range_min, range_max=scan.range_max, stamp_ns=0)
    res = _check(mc, scan, LaserMotion(1.0, 1.2, 0.4))
    assert set(np.flatnonzero(res.inconsistent)) == set(ghosts) | set(short)
    assert set(np.flatnonzero(res.behind)) == set(ghosts)
    assert set(np.flatnonzero(res.missing)) == set(holes)
    assert ghost_score(ghost_flags(res)) == pytest.approx(1 - ghosts.size / N_BEAMS)


@pytest.mark.parametrize("err", [(0.03, -0.02, math.radians(1.5)), (-0.04, 0.03, -0.02)])
def test_pose_error_of_centimetres_is_refined_away(det_params, room, err):
    mc = MapConsistency(det_params.detection, room)
    rng = np.random.default_rng(11)
    for k in range(3):  # the correction is warm-started from scan to scan
        scan, _ = room_scan(1.4, 0.8, -0.7, noise=0.01, rng=rng, stamp_ns=k * 100_000_000)
        res = _check(mc, scan, LaserMotion(1.4 + err[0], 0.8 + err[1], -0.7 + err[2]))
        assert not res.inconsistent.any(), k
    x, y, yaw = res.pose
    assert math.hypot(x - 1.4, y - 0.8) < 0.003
    assert abs(yaw + 0.7) < math.radians(0.1)


def test_without_refinement_the_same_error_floods_the_flags(det_params, room):
    p = det_params.with_values({"detection.map.refine": False})
    mc = MapConsistency(p.detection, room)
    scan, _ = room_scan(1.4, 0.8, -0.7, noise=0.01, rng=np.random.default_rng(12))
    res = _check(mc, scan, LaserMotion(1.44, 0.77, -0.7 + math.radians(1.5)))
    assert res.inconsistent.mean() > 0.05  # 8-9 % of the beams here; 0 refined


def test_a_rotating_sweep_is_deskewed(det_params, room):
    """Beam i measured at i dt while the laser turns at w: ranges cast from the turning laser
    are consistent when the twist is given, not when it is ignored."""
    n, w, sweep = N_BEAMS, math.radians(45.0), 0.1
    dt = sweep / (n - 1)
    inc = 2 * math.pi / n
    th = -math.pi + np.arange(n) * inc
    x, y, yaw = 1.0, 1.2, 0.2
    local = ROOM - np.array([x, y, x, y])
    t, _ = cast_rays(np.cos(th + yaw + w * dt * np.arange(n)),
                      np.sin(th + yaw + w * dt * np.arange(n)), local)
    scan = type(room_scan(0, 0, 0)[0])(ranges=t.astype(np.float32), angle_min=-math.pi,
                                        angle_increment=inc, range_min=0.05, range_max=12.0,
                                        stamp_ns=0, time_increment=dt)
    p = det_params.with_values({"detection.map.refine": False})
    ok = _check(MapConsistency(p.detection, room), scan, LaserMotion(x, y, yaw, w=w))
    skewed = _check(MapConsistency(p.detection, room), scan, LaserMotion(x, y, yaw))
    assert ok.inconsistent.sum() <= 2
    assert skewed.inconsistent.sum() > 20


def test_unusable_inputs_give_a_reason_not_an_exception(det_params, room):
    scan, _ = room_scan(1.0, 1.0, 0.0)
    empty = MapConsistency(det_params.detection, SegmentMap(np.zeros((0, 4))))
    assert _check(empty, scan, LaserMotion(1.0, 1.0, 0.0)).reason == "empty map"
    mc = MapConsistency(det_params.detection, room)
    res = _check(mc, scan, LaserMotion(math.nan, 1.0, 0.0))
    assert res.reason == "bad pose"
    assert not res.inconsistent.any()
    # far outside the map: nothing matches, every return is a phantom, no exception
    res = _check(mc, scan, LaserMotion(50.0, 50.0, 0.0))
    assert res.reason == "few map matches"
