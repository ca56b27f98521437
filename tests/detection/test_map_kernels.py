"""The map test's compiled ray cast and pose refinement against the numpy path and the loop
references: bit for bit where the operations are the same, within the stated bounds where
they are not (the event bearings' atan2, the normal equations' summation order)."""

from __future__ import annotations

import importlib.util
import math

import numpy as np
import pytest

from sentinel_slam.core import kernels
from sentinel_slam.core.grid_map import GridMap
from sentinel_slam.core.map_consistency import (
    LaserMotion,
    MapConsistency,
    SegmentMap,
    cast_rays,
    cast_segments,
)
from sentinel_slam.core.map_kernels import INDEX_MIN_SEGMENTS, cast_compiled, cast_rays_compiled

from .conftest import ROOM, room_scan, valid_of
from .test_map_consistency import cast_loop


def _numba_missing() -> bool:
    return importlib.util.find_spec("numba") is None


needs_numba = pytest.mark.skipif(_numba_missing(), reason="numba is not installed")
EPS_T = 1e-6
POSE_TOL = 1e-9   # m and rad: the refinement's bound between the two summation orders


def _to_laser(points, x, y, yaw):
    """(K, 2m) map-frame x, y pairs in the laser frame at (x, y, yaw): the rotation the map
    test applies (the same products and sums, so the same bits)."""
    c, s = math.cos(yaw), math.sin(yaw)
    p = points.reshape(-1, 2) - np.array([x, y])
    rotated = np.column_stack([c * p[:, 0] + s * p[:, 1], -s * p[:, 0] + c * p[:, 1]])
    return rotated.reshape(points.shape)


def numpy_cast(m: SegmentMap, pose, a0, inc, cb, sb, step=(0.0, 0.0)):
    seg = _to_laser(m.segments, *pose)
    return cast_segments(a0, inc, cb, sb, seg, _to_laser(m.events, *pose), step)


def near_cut_beams(m: SegmentMap, pose, a0, inc, n, step=(0.0, 0.0), tol=1e-9):
    """Beams next to a run boundary that lies within `tol` of a whole beam index: where a
    1-ulp bearing difference (libm's atan2 against numpy's) can move the boundary."""
    ev = _to_laser(m.events, *pose)
    b = np.mod(np.arctan2(ev[:, 1], ev[:, 0]) - a0, 2 * math.pi)
    g = (ev[:, 1] * step[0] - ev[:, 0] * step[1]) / np.maximum((ev * ev).sum(axis=1), 1e-12)
    rate = inc - g
    cuts = np.concatenate([b / rate, b / rate + 2 * math.pi / rate])
    close = cuts[np.abs(cuts - np.round(cuts)) < tol]
    k = np.round(close).astype(np.intp)
    out = np.zeros(n, dtype=bool)
    for d in (-1, 0):
        i = k + d
        out[i[(i >= 0) & (i < n)]] = True
    return out


def random_walls(rng, k):
    """k random walls in a 6 m x 5 m area, some crossing each other."""
    a = rng.uniform([0, 0], [6, 5], (k, 2))
    d = rng.normal(0.0, 1.0, (k, 2))
    d *= rng.uniform(0.2, 2.0, (k, 1)) / np.linalg.norm(d, axis=1, keepdims=True)
    return SegmentMap(np.hstack([a, a + d]))


def assert_same_cast(fast, slow, excused):
    _, t, sid, den = fast
    t0, sid0, den0 = slow
    same = sid == sid0
    assert np.all(same | excused)
    np.testing.assert_array_equal(t[same], t0[same])
    np.testing.assert_array_equal(den[same], den0[same])


@needs_numba
@pytest.mark.parametrize("seed", range(10))
@pytest.mark.parametrize("walls", [6, 80])
def test_compiled_cast_equals_numpy_and_the_loop(seed, walls):
    """Few walls: every ray tests them all; 80 walls: the cell march (INDEX_MIN_SEGMENTS)."""
    assert (walls >= INDEX_MIN_SEGMENTS) == (walls == 80)
    rng = np.random.default_rng(seed)
    m = random_walls(rng, walls)
    n = int(rng.choice([180, 360, 1800]))
    inc = 2 * math.pi / n * rng.uniform(0.2, 1.0)   # a 72-360 deg sweep
    a0 = rng.uniform(-math.pi, math.pi)
    pose = (rng.uniform(1, 5), rng.uniform(1, 4), rng.uniform(-math.pi, math.pi))
    th = a0 + np.arange(n) * inc
    cb, sb = np.cos(th), np.sin(th)
    with kernels.use("numba"):
        fast = cast_compiled(m, pose, a0, inc, cb, sb, (0.0, 0.0), EPS_T)
    assert fast is not None
    np.testing.assert_array_equal(fast[0], _to_laser(m.segments, *pose))
    assert_same_cast(fast, numpy_cast(m, pose, a0, inc, cb, sb),
                     near_cut_beams(m, pose, a0, inc, n))
    ref = cast_loop(a0 + pose[2], inc, n, m.segments - np.array(pose[:2] * 2))
    t = fast[1]
    np.testing.assert_array_equal(np.isfinite(t), np.isfinite(ref))
    np.testing.assert_allclose(t[np.isfinite(t)], ref[np.isfinite(ref)], rtol=1e-9)


@needs_numba
@pytest.mark.parametrize("seed", range(6))
def test_cell_march_finds_what_testing_every_wall_finds(seed):
    """The same kernel with and without the wall-per-cell index: identical to the bit,
    including rays from outside the walls' box, rays along the cell lines and walls through
    cell corners (axis-aligned walls on multiples of the cell size)."""
    rng = np.random.default_rng(100 + seed)
    grid_walls = np.array([[x, 0.0, x, 4.0] for x in np.arange(0.0, 4.01, 0.5)]
                          + [[0.0, y, 4.0, y] for y in np.arange(0.0, 4.01, 0.5)])
    n = 720
    th = -math.pi + np.arange(n) * (2 * math.pi / n)
    h = 0.25
    with kernels.use("numba"):
        k = kernels.compiled()
        for m in (random_walls(rng, 120), SegmentMap(grid_walls)):
            seg = m.segments
            ox, oy = float(seg[:, [0, 2]].min()) - h, float(seg[:, [1, 3]].min()) - h
            nx = int(np.ceil((seg[:, [0, 2]].max() - ox) / h)) + 2
            ny = int(np.ceil((seg[:, [1, 3]].max() - oy) / h)) + 2
            start, items = k.segment_cells(seg, ox, oy, h, nx, ny, 1e-6)
            for pose in ((2.0, 2.0, 0.3), (-3.0, 1.0, 0.0), (1.0, 1.0, 0.0), (2.25, 2.25, 0.0)):
                args = (seg, m.events, *pose, -math.pi, 2 * math.pi / n, np.cos(th),
                        np.sin(th), 0.0, 0.0, EPS_T)
                marched = k.map_cast(*args, start, items, ox, oy, h, nx, ny, 1e-6)
                brute = k.map_cast(*args, np.zeros(1, np.int64), np.zeros(0, np.int32), 0.0,
                                   0.0, 1.0, 0, 0, 1e-6)
                assert np.isfinite(brute[1]).mean() > 0.1  # rays hit walls, also from outside
                for a, b in zip(marched, brute, strict=True):
                    np.testing.assert_array_equal(a, b)


@needs_numba
def test_compiled_cast_with_sweep_translation_and_turn():
    """The deskewed sweep (per-beam origins, turning directions) on both paths and against
    the per-beam loop (first order at the edges, as the numpy path)."""
    n = 720
    step = (0.2 * 0.1 / n, 0.05 * 0.1 / n)
    inc = 2 * math.pi / n + 0.8 * 0.1 / n
    m = SegmentMap(ROOM)
    pose = (1.3, 1.2, 0.2)
    th = -math.pi + np.arange(n) * inc
    cb, sb = np.cos(th), np.sin(th)
    with kernels.use("numba"):
        fast = cast_compiled(m, pose, -math.pi, inc, cb, sb, step, EPS_T)
    slow = numpy_cast(m, pose, -math.pi, inc, cb, sb, step)
    assert_same_cast(fast, slow, near_cut_beams(m, pose, -math.pi, inc, n, step))
    local = _to_laser(m.segments, *pose)
    ref = cast_loop(-math.pi, inc, n, local, step)
    assert np.count_nonzero(~np.isclose(fast[1], ref, rtol=1e-9)) <= 2


def test_clockwise_scans_and_empty_inputs_take_the_numpy_path():
    m = SegmentMap(ROOM)
    th = math.pi - np.arange(8) * 0.1
    with kernels.use("numba" if not _numba_missing() else "numpy"):
        assert cast_compiled(m, (1, 1, 0), math.pi, -0.1, np.cos(th), np.sin(th), (0, 0),
                             EPS_T) is None
        assert cast_compiled(SegmentMap(np.zeros((0, 4))), (1, 1, 0), 0.0, 0.1, np.cos(th),
                             np.sin(th), (0, 0), EPS_T) is None
    with kernels.use("numpy"):
        assert cast_compiled(m, (1, 1, 0), 0.0, 0.1, np.cos(th), np.sin(th), (0, 0),
                             EPS_T) is None


def _checks(mc_args, scans, motions):
    mc = MapConsistency(*mc_args)
    return [mc.check(s.ranges, valid_of(s), s.angle_min, s.angle_increment, s.time_increment,
                     (s.range_min, s.range_max), mo, s.stamp_ns)
            for s, mo in zip(scans, motions, strict=True)]


def assert_same_results(fast, slow):
    for f, s in zip(fast, slow, strict=True):
        assert f.reason == s.reason
        assert f.n_inliers == s.n_inliers
        if s.reason == "":
            assert max(abs(a - b) for a, b in zip(f.pose, s.pose, strict=True)) < POSE_TOL
        np.testing.assert_array_equal(f.inconsistent, s.inconsistent)
        np.testing.assert_array_equal(f.behind, s.behind)
        np.testing.assert_array_equal(f.missing, s.missing)
        fin = np.isfinite(s.expected)
        np.testing.assert_array_equal(np.isfinite(f.expected), fin)
        np.testing.assert_allclose(f.expected[fin], s.expected[fin], rtol=0, atol=1e-9)


@needs_numba
@pytest.mark.parametrize("seed", range(4))
def test_map_check_on_both_paths(det_params, seed):
    """Whole checks, warm-started from scan to scan, with pose errors, ghosts behind walls,
    short returns and holes, standing and driving: the same flags and inliers, the refined
    pose within POSE_TOL."""
    rng = np.random.default_rng(200 + seed)
    room = SegmentMap(ROOM)
    scans, motions = [], []
    for k in range(6):
        x, y, yaw = rng.uniform(0.7, 2.0), rng.uniform(0.6, 2.4), rng.uniform(-3, 3)
        scan, _ = room_scan(x, y, yaw, noise=0.01, rng=rng, stamp_ns=k * 100_000_000)
        r = scan.ranges.copy()
        i = rng.integers(0, r.size, 40)
        r[i[:15]] += 0.5
        r[i[15:30]] -= 0.3
        r[i[30:]] = np.inf
        scans.append(type(scan)(ranges=r, angle_min=scan.angle_min,
                                angle_increment=scan.angle_increment,
                                range_min=scan.range_min, range_max=scan.range_max,
                                stamp_ns=scan.stamp_ns, time_increment=1e-4))
        e = rng.normal(0.0, [0.02, 0.02, 0.015])
        moving = k % 2 == 1
        motions.append(LaserMotion(x + e[0], y + e[1], yaw + e[2], 0.3 if moving else 0.0,
                                   0.0, 0.5 if moving else 0.0))
    fast, slow = kernels.on_both(lambda: _checks((det_params.detection, room), scans, motions))
    assert_same_results(fast, slow)
    assert sum(f.inconsistent.sum() for f in fast) > 0


@needs_numba
def test_map_check_failure_reasons_on_both_paths(det_params):
    room = SegmentMap(ROOM)
    scan, _ = room_scan(1.0, 1.0, 0.0)
    motions = [LaserMotion(50.0, 50.0, 0.0), LaserMotion(1.0, 1.0, 0.0)]
    fast, slow = kernels.on_both(lambda: _checks((det_params.detection, room), [scan] * 2,
                                                 motions))
    assert fast[0].reason == slow[0].reason == "few map matches"
    assert_same_results(fast, slow)


@needs_numba
@pytest.mark.parametrize("seed", range(4))
def test_scattered_rays_by_cell_march_equal_brute_force(seed):
    """The lateral rays of the map test (scattered bearings, origins a few cm off the laser)
    cast by the cell march equal testing every wall (cast_rays), to the bit; on an indexed
    grid map and on a few walls (no index)."""
    rng = np.random.default_rng(500 + seed)
    grid = random_grid(rng)
    for m in (grid.to_segment_map(), random_walls(rng, 6)):
        free_r, free_c = np.nonzero(grid.data == 0)
        j = rng.integers(0, free_r.size)
        x, y = grid.to_map(np.array([free_c[j] + 0.5]), np.array([free_r[j] + 0.5]))
        pose = (float(x[0]), float(y[0]), rng.uniform(-3, 3))
        seg = _to_laser(m.segments, *pose)
        a = rng.uniform(-math.pi, math.pi, 400)
        c, s = np.cos(a), np.sin(a)
        ox, oy = rng.normal(0.0, 0.03, 400), rng.normal(0.0, 0.03, 400)
        with kernels.use("numba"):
            t, sid = cast_rays_compiled(m, pose, seg, c, s, ox, oy, EPS_T)
        t0, sid0 = cast_rays(c, s, seg, ox, oy)
        assert np.isfinite(t0).mean() > 0.05   # the rays meet walls
        np.testing.assert_array_equal(sid, sid0)
        np.testing.assert_array_equal(t, t0)
        with kernels.use("numpy"):
            assert cast_rays_compiled(m, pose, seg, c, s, ox, oy, EPS_T) is None


def random_grid(rng) -> GridMap:
    """An occupancy grid with rooms' outlines, slanted walls, specks and unknown patches."""
    data = np.zeros((90, 120), np.int8)
    for _ in range(4):
        r0, c0 = rng.integers(2, 60), rng.integers(2, 90)
        h, w = rng.integers(8, 28), rng.integers(8, 28)
        data[r0, c0:c0 + w] = data[r0 + h, c0:c0 + w] = 100
        data[r0:r0 + h + 1, c0] = data[r0:r0 + h + 1, c0 + w] = 100
    for _ in range(3):
        r0, c0, k = rng.integers(5, 60), rng.integers(5, 80), rng.integers(10, 30)
        slope = rng.uniform(-2, 2)
        for i in range(k):
            data[int(r0 + slope * i) % 90, c0 + i] = 100
    data[rng.integers(0, 90, 30), rng.integers(0, 120, 30)] = 100
    data[rng.integers(0, 80):, :rng.integers(1, 20)] = -1
    return GridMap(data, 0.05, (rng.uniform(-2, 2), rng.uniform(-2, 2), 0.0))


def grid_scans(rng, sm: SegmentMap, grid: GridMap, k: int, n: int = 1800):
    """Scans cast against the grid's walls from free cells, with noise, ghosts and holes,
    and their poses a little off."""
    free_r, free_c = np.nonzero(grid.data == 0)
    scans, motions = [], []
    for i in range(k):
        j = rng.integers(0, free_r.size)
        x, y = grid.to_map(np.array([free_c[j] + 0.5]), np.array([free_r[j] + 0.5]))
        x, y, yaw = float(x[0]), float(y[0]), rng.uniform(-3, 3)
        scan, _ = room_scan(x, y, yaw, n=n, noise=0.01, rng=rng, stamp_ns=i * 100_000_000,
                            segments=sm.segments)
        r = scan.ranges.copy()
        idx = rng.integers(0, n, 60)
        r[idx[:20]] += 0.4
        r[idx[20:40]] = np.inf
        scans.append(type(scan)(ranges=r, angle_min=scan.angle_min,
                                angle_increment=scan.angle_increment, range_min=0.05,
                                range_max=12.0, stamp_ns=scan.stamp_ns, time_increment=5e-5))
        e = rng.normal(0.0, [0.01, 0.01, 0.01])
        motions.append(LaserMotion(x + e[0], y + e[1], yaw + e[2], 0.2 * (i % 2), 0.0,
                                   0.4 * (i % 2)))
    return scans, motions


@needs_numba
@pytest.mark.parametrize("seed", range(4))
def test_random_grids_on_both_paths(det_params, seed):
    """Occupancy grids' centre-line walls (hundreds, so the compiled path marches cells): the
    cast bit for bit apart from the stated atan2 boundary beams, and whole checks alike."""
    rng = np.random.default_rng(300 + seed)
    grid = random_grid(rng)
    sm = grid.to_segment_map()
    assert sm.n_segments >= INDEX_MIN_SEGMENTS
    n = 1800
    inc = 2 * math.pi / n
    th = -math.pi + np.arange(n) * inc
    scans, motions = grid_scans(rng, sm, grid, 4, n)
    for mo in motions:
        pose = (mo.x, mo.y, mo.yaw)
        with kernels.use("numba"):
            fast = cast_compiled(sm, pose, -math.pi, inc, np.cos(th), np.sin(th), (0.0, 0.0),
                                 EPS_T)
        assert_same_cast(fast, numpy_cast(sm, pose, -math.pi, inc, np.cos(th), np.sin(th)),
                         near_cut_beams(sm, pose, -math.pi, inc, n))
    fast, slow = kernels.on_both(lambda: _checks((det_params.detection, sm), scans, motions))
    assert_same_results(fast, slow)


@needs_numba
def test_the_simulators_map_on_both_paths(det_params):
    """The map the simulated bags carry (the paper arena's walls at 5 cm)."""
    from sentinel_slam.sim import builtin_world
    from sentinel_slam.sim.localisation import rasterised_map

    grid = rasterised_map(builtin_world("arena", condition="glass"))
    sm = grid.to_segment_map()
    rng = np.random.default_rng(400)
    scans, motions = grid_scans(rng, sm, grid, 6)
    fast, slow = kernels.on_both(lambda: _checks((det_params.detection, sm), scans, motions))
    assert_same_results(fast, slow)
    assert sum(f.inconsistent.sum() for f in fast) > 0


@pytest.mark.parametrize(("extra", "expected"), [([], "numpy"), (["--map", "/map"],
                                                                   "background")])
def test_score_keeps_the_compiled_map_test(monkeypatch, tmp_path, extra, expected):
    """`sentinel score` with the paper profile (no map-less detectors) runs the numpy path
    (bag I/O dominates) unless a reference map is set: the map test against a building's map
    is a part of bag scoring numba pays for, so its kernels load (beside the numpy path,
    which scores the first scans)."""
    from sentinel_slam.apps import scoring
    from sentinel_slam.cli import main

    seen = {}

    class _Stop(Exception):
        pass

    class _Bag:  # what the policy reads of an open bag: its metadata
        @staticmethod
        def message_counts():
            return {"/scan": 10}

    def fake_score_bag(*args, **kwargs):
        assert kwargs["kernel_policy"] is True
        seen["choice"] = scoring.kernels_for_bag(args[2], _Bag(),
                                                 map_given=kwargs["map_spec"] is not None)
        raise _Stop

    monkeypatch.delenv("SENTINEL_KERNELS", raising=False)
    monkeypatch.setattr(scoring, "score_bag", fake_score_bag)
    try:
        with pytest.raises(_Stop):
            main(["score", str(tmp_path / "in.mcap"), "--csv", str(tmp_path / "out.csv"),
                  "--quiet", "--profile", "paper", *extra])
    finally:
        kernels.set_default("auto")
    assert seen["choice"] == expected


@needs_numba
@pytest.mark.parametrize("fov_deg", [90.0, 180.0, 270.0, 359.0])
def test_partial_sweeps_skip_only_events_outside_them(fov_deg):
    """A scanner short of a full turn (SICK 180 deg, Hokuyo 270 deg): events behind it cannot
    cut its sweep and are skipped; the result stays the numpy path's, also with the laser
    standing exactly on an event (a wall's end point) and walls ending on the sweep's edges."""
    rng = np.random.default_rng(int(fov_deg))
    walls = random_walls(rng, 60).segments
    ends = np.array([[2.0, 2.0, 3.0, 2.5], [2.0, 2.0, 2.0, 4.0], [1.0, 2.0, 3.0, 2.0]])
    m = SegmentMap(np.vstack([walls, ends]))
    n = 541
    inc = math.radians(fov_deg) / n
    for pose in ((2.0, 2.0, 0.0), (2.0, 2.0, 1.0), (3.1, 1.7, -2.0)):
        a0 = -math.radians(fov_deg) / 2
        th = a0 + np.arange(n) * inc
        cb, sb = np.cos(th), np.sin(th)
        with kernels.use("numba"):
            fast = cast_compiled(m, pose, a0, inc, cb, sb, (0.0, 0.0), EPS_T)
        assert_same_cast(fast, numpy_cast(m, pose, a0, inc, cb, sb),
                         near_cut_beams(m, pose, a0, inc, n))


@needs_numba
@pytest.mark.parametrize("seed", range(4))
def test_compiled_edge_fit_equals_the_numpy_path(det_params, seed):
    """The occlusion-edge test (windows widened on a grid, neighbours' walls, the span
    between their ranges) compiled against ``_edge_windows`` + ``_edge_fit``, on a grid's
    hundreds of walls (edges every few beams) with many beams flagged, standing and with
    per-beam origins: the same beams cleared."""
    from sentinel_slam.core.map_kernels import edge_fit_compiled

    rng = np.random.default_rng(700 + seed)
    grid = random_grid(rng)
    sm = grid.to_segment_map()
    mc = MapConsistency(det_params.detection, sm)
    n = 1800
    inc = 2 * math.pi / n
    th = -math.pi + np.arange(n) * inc
    cb, sb = np.cos(th), np.sin(th)
    scans, motions = grid_scans(rng, sm, grid, 2, n)
    for moving, (scan, mo) in zip((False, True), zip(scans, motions, strict=True),
                                  strict=True):
        pose = (mo.x, mo.y, mo.yaw)
        seg = _to_laser(sm.segments, *pose)
        t, sid, _ = numpy_cast(sm, pose, -math.pi, inc, cb, sb)
        r = scan.ranges.astype(np.float64) + rng.normal(0.0, 0.05, n)
        ox = oy = 0.0
        if moving:
            ox, oy = 1e-5 * np.arange(n), -2e-5 * np.arange(n)
        tol = rng.uniform(0.02, 0.08, n)
        off = (rng.random(n) < 0.5) & np.isfinite(r)   # flagged: valid returns
        inconsistent = off | (rng.random(n) < 0.1)
        behind = off & (rng.random(n) < 0.5)
        ok = mc._edge_fit(off, sid, t, r, cb, sb, ox, oy, seg, tol, 2, n,
                          mc._edge_windows(sid, t, inc, 2))
        assert 0 < ok.sum() < off.sum()   # some beams pass, not all
        inc_f, beh_f = inconsistent.copy(), behind.copy()
        with kernels.use("numba"):
            left = edge_fit_compiled(off, sid, t, r, cb, sb, ox, oy, seg, tol, 2,
                                     mc._place_m, inc, 32, 1.0 / 3.0, inc_f, beh_f)
        np.testing.assert_array_equal(inc_f, inconsistent & ~ok)
        np.testing.assert_array_equal(beh_f, behind & ~ok)
        assert left == np.count_nonzero(inconsistent & ~ok)


@needs_numba
@pytest.mark.parametrize("seed", range(3))
def test_compiled_noise_and_tolerance_equal_the_numpy_lines(det_params, seed):
    """The compiled noise and per-beam tests against the numpy path's expressions, bit for
    bit: sigma_r, noise2, the tolerance (``_tolerance``) and the signed residual e, on a
    grid's cast with holes, ghosts and short returns."""
    from sentinel_slam.core.map_kernels import noise_compiled, tests_compiled

    rng = np.random.default_rng(900 + seed)
    grid = random_grid(rng)
    sm = grid.to_segment_map()
    mc = MapConsistency(det_params.detection, sm)
    p = det_params.detection
    scans, motions = grid_scans(rng, sm, grid, 1)
    scan, mo = scans[0], motions[0]
    n = scan.ranges.size
    th = scan.angle_min + np.arange(n) * scan.angle_increment
    cb, sb = np.cos(th), np.sin(th)
    pose = (mo.x, mo.y, mo.yaw)
    t, sid, den = numpy_cast(sm, pose, scan.angle_min, scan.angle_increment, cb, sb)
    r = scan.ranges.astype(np.float64)
    valid = valid_of(scan)
    with kernels.use("numba"):
        sig_r, noise2 = noise_compiled(r, valid, p)
        e, tol, off, _, inc, missing, any_off, flagged = tests_compiled(
            r, valid, t, sid, den, noise2, cb, sb, 0.0, 0.0, (0.05, 12.0), p, mc._place_m,
            1.0 / 3.0, pose, mc._grid, mc._free_dist)
    sig0 = np.maximum(p.range_sigma_m, p.range_sigma_rel * np.where(valid, r, 0.0))
    np.testing.assert_array_equal(sig_r, sig0)
    np.testing.assert_array_equal(noise2, sig0 * sig0 + p.map.map_sigma_m ** 2)
    np.testing.assert_array_equal(tol, mc._tolerance(r, valid, den, noise2))
    usable = valid & (sid >= 0)
    with np.errstate(invalid="ignore"):   # inf - inf where neither a return nor a wall
        np.testing.assert_array_equal(e, np.where(usable, (r - t) * den, 0.0))
    assert any_off == off.any()
    assert flagged == inc.any()
    assert off.any()   # the test flags beams
    np.testing.assert_array_equal(missing, ~valid & (sid >= 0) & (t > 0.05) & (t < 12.0))


@needs_numba
@pytest.mark.parametrize("seed", range(4))
def test_compiled_lateral_test_equals_the_numpy_path(det_params, seed):
    """The lateral test (the rays either side of a flagged beam, the walls they meet, the span
    between, short returns near space the map does not know to be free) compiled against
    ``_lateral_fit``, at the map's placement and at twice it, standing and with per-beam
    origins: the same beams cleared."""
    from sentinel_slam.core.map_kernels import lateral_compiled

    rng = np.random.default_rng(800 + seed)
    grid = random_grid(rng)
    sm = grid.to_segment_map()
    mc = MapConsistency(det_params.detection, sm)
    n = 1800
    inc = 2 * math.pi / n
    th = -math.pi + np.arange(n) * inc
    cb, sb = np.cos(th), np.sin(th)
    scans, motions = grid_scans(rng, sm, grid, 2, n)
    for moving, (scan, mo) in zip((False, True), zip(scans, motions, strict=True),
                                  strict=True):
        pose = (mo.x, mo.y, mo.yaw)
        seg = _to_laser(sm.segments, *pose)
        t, _, _ = numpy_cast(sm, pose, -math.pi, inc, cb, sb)
        r = scan.ranges.astype(np.float64) + rng.normal(0.0, 0.05, n)
        ox = oy = 0.0
        if moving:
            ox, oy = 1e-5 * np.arange(n), -2e-5 * np.arange(n)
        tol = rng.uniform(0.02, 0.08, n)
        flagged = (rng.random(n) < 0.3) & np.isfinite(r)   # flagged: valid returns
        behind = flagged & (rng.random(n) < 0.5)
        for place in (None, 2.0 * mc._place_m):
            ok = mc._lateral_fit(flagged, pose, t, r, cb, sb, ox, oy, seg, tol, place)
            assert 0 < ok.sum() < flagged.sum()   # some beams pass, not all
            cand = np.flatnonzero(flagged)
            alpha = mc._lateral_angles(cand, t, r, place)
            inc_f, beh_f = flagged.copy(), behind.copy()
            with kernels.use("numba"):
                left = lateral_compiled(mc, cand, np.cos(alpha), np.sin(alpha), pose, t, r, cb,
                                        sb, ox, oy, seg, tol, EPS_T, 1.0 / 3.0, inc_f, beh_f)
            np.testing.assert_array_equal(inc_f, flagged & ~ok)
            np.testing.assert_array_equal(beh_f, behind & ~ok)
            assert left == np.count_nonzero(flagged & ~ok)
