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
from .test_surfaces import surface_runs_loop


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
    # beam 300 is an occlusion edge (the box's corner, 1.5 m before 3.0 m): a return between
    # the two within two beams of it would be a mixed pixel, so the ghosts start past it
    ghosts = np.arange(302, 332)
    short = np.arange(500, 520, 2)        # spurious ranges: independent, beam by beam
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


def _with_ranges(scan, r):
    return type(scan)(ranges=r, angle_min=scan.angle_min, angle_increment=scan.angle_increment,
                      range_min=scan.range_min, range_max=scan.range_max, stamp_ns=0)


def test_an_unmapped_object_is_not_masked(det_params, room):
    """A person 0.5 m in front of the wall returns one surface over a dozen beams: a true
    return of an object the map lacks, which a mask would hide from the costmap. The same
    ranges scattered over every other beam (foil's spurious ranges) are flagged, and
    ``object_min_beams: 0`` flags the object too."""
    scan, _t = room_scan(1.0, 1.2, 0.4, noise=0.01, rng=np.random.default_rng(11))
    person = np.arange(500, 512)
    r = scan.ranges.copy()
    r[person] -= 0.5
    res = _check(MapConsistency(det_params.detection, room), _with_ranges(scan, r),
                 LaserMotion(1.0, 1.2, 0.4))
    assert not res.inconsistent[person].any()
    assert not res.inconsistent.any()
    off = det_params.with_values({"detection.object_min_beams": 0}).detection
    res = _check(MapConsistency(off, room), _with_ranges(scan, r), LaserMotion(1.0, 1.2, 0.4))
    assert set(np.flatnonzero(res.inconsistent)) == set(person)
    # two beams on the surface are not yet an object (three are)
    r2 = scan.ranges.copy()
    r2[[500, 501, 510, 511, 512]] -= 0.5
    res = _check(MapConsistency(det_params.detection, room), _with_ranges(scan, r2),
                 LaserMotion(1.0, 1.2, 0.4))
    assert set(np.flatnonzero(res.inconsistent)) == {500, 501}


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
    # every beam of a smeared sweep is off by a smooth amount: the short half would pass as
    # an unmapped surface, so that rule is off here to see all of the smear
    p = det_params.with_values({"detection.map.refine": False,
                                "detection.object_min_beams": 0})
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


# ------------------------------------------------------------------ the grid-aware tolerance

GRID_RES = 0.05


def _grid_room(speck=(1.0, 2.2), unknown=((3.2, 3.7), (2.2, 2.7))):
    """The room rasterised at 5 cm, with a one-cell speck (a chair leg) and a patch of
    unknown cells in the free space."""
    from sentinel_slam.core.grid_map import GridMap

    g = GridMap.from_segments(ROOM, GRID_RES)
    data = np.array(g.data)
    c, r = g.to_grid(np.array([speck[0]]), np.array([speck[1]]))
    data[int(r[0]), int(c[0])] = 100
    (x0, x1), (y0, y1) = unknown
    cc, rr = g.to_grid(np.array([x0, x1]), np.array([y0, y1]))
    data[int(rr[0]):int(rr[1]), int(cc[0]):int(cc[1])] = -1
    return GridMap(data, GRID_RES, g.origin)


def _ray_loop(x, y, ang, seg):
    """Plain loop: first segment along the ray from (x, y) at `ang`: (t, index, |cos|)."""
    best, k = math.inf, -1
    d = (math.cos(ang), math.sin(ang))
    for j, (x0, y0, x1, y1) in enumerate(seg):
        ex, ey = x1 - x0, y1 - y0
        den = d[0] * ey - d[1] * ex
        if den == 0.0:
            continue
        ax, ay = x0 - x, y0 - y
        t = (ax * ey - ay * ex) / den
        u = (ax * d[1] - ay * d[0]) / den
        if t > 1e-6 and 0.0 <= u <= 1.0 and t < best:
            best, k = t, j
    if k < 0:
        return math.inf, -1, 0.0
    x0, y0, x1, y1 = seg[k]
    length = math.hypot(x1 - x0, y1 - y0)
    return best, k, abs((-(y1 - y0) * d[0] + (x1 - x0) * d[1]) / length)


def _fits_loop(qx, qy, ang, k, seg, tol):
    """Plain loop: the point fits segment k (within tol of its line, the along-beam residual
    projected on the normal with the 1/3 cap, its foot on the segment)."""
    if k < 0:
        return False
    x0, y0, x1, y1 = seg[k]
    ex, ey = x1 - x0, y1 - y0
    length = math.hypot(ex, ey)
    nx, ny = -ey / length, ex / length
    d_line = abs(nx * (qx - x0) + ny * (qy - y0))
    den = abs(nx * math.cos(ang) + ny * math.sin(ang))
    resid = d_line * max(1.0, (1 / 3) / den) if den > 0 else math.inf
    u = ((qx - x0) * ex + (qy - y0) * ey) / (length * length)
    return resid <= tol and -tol / length <= u <= 1 + tol / length


def grid_rule_loop(p, grid, ranges, angles, pose):
    """Plain-loop reference of the map test on an occupancy grid at a fixed pose (no
    refinement, no edge windows): per beam, flagged when its return is off its expected wall
    by more than the grid-aware tolerance, and no rule of the grid's uncertainty explains it.
    """
    d, mp = p.detection, p.detection.map
    seg = grid.to_segment_map().segments
    h = 0.5 * grid.resolution_m
    x, y, yaw = pose
    occ = grid.occupied()
    unfree = [(r, c) for r in range(grid.height) for c in range(grid.width)
              if grid.data[r, c] < 0 or occ[r, c]]

    def near_unfree(qx, qy, tol):
        col, row = grid.to_grid(np.array([qx]), np.array([qy]))
        col, row = math.floor(col[0]), math.floor(row[0])
        if not (0 <= col < grid.width and 0 <= row < grid.height):
            return True
        best = min(math.hypot(row - r, col - c) for r, c in unfree) * grid.resolution_m
        return best <= tol + h

    def occupied_at(px, py):
        col, row = grid.to_grid(np.array([px]), np.array([py]))
        col, row = math.floor(col[0]), math.floor(row[0])
        return 0 <= col < grid.width and 0 <= row < grid.height and bool(occ[row, col])

    def unknown_at(px, py):
        col, row = grid.to_grid(np.array([px]), np.array([py]))
        col, row = math.floor(col[0]), math.floor(row[0])
        return not (0 <= col < grid.width and 0 <= row < grid.height) or grid.data[row, col] < 0

    def inside_band(t, r, ang):
        step = 0.5 * grid.resolution_m
        k = math.ceil((r - t) / step)
        if not 1 <= k <= 40:
            return False
        ds = [t + (j + 0.5) * step for j in range(k)] + [r]
        return all(occupied_at(x + dd * math.cos(ang), y + dd * math.sin(ang)) for dd in ds)

    flags = np.zeros(len(ranges), dtype=bool)
    n = len(ranges)
    short, qxs, qys, gaps = np.zeros(n, dtype=bool), np.zeros(n), np.zeros(n), np.zeros(n)
    inc = angles[1] - angles[0]
    lam = d.object_break_angle_rad
    for i, (r, a) in enumerate(zip(ranges, angles, strict=True)):
        r_prev = ranges[i - 1]
        gaps[i] = r_prev * math.sin(inc) / math.sin(lam - inc) \
            + d.n_sigma * max(d.range_sigma_m, d.range_sigma_rel * r)
        if not (0.05 < r < 12.0):
            continue
        ang = yaw + a
        t, k, cos_i = _ray_loop(x, y, ang, seg)
        sig = max(d.range_sigma_m, d.range_sigma_rel * r)
        sin_i = math.sqrt(max(0.0, 1.0 - cos_i * cos_i))
        tol = max(d.n_sigma * math.sqrt(sig * sig + mp.map_sigma_m ** 2) + h
                  + 0.5 * mp.beam_divergence_rad * r * sin_i, d.min_error_m)
        qx, qy = x + r * math.cos(ang), y + r * math.sin(ang)
        qxs[i], qys[i] = qx, qy
        if k >= 0 and abs(r - t) * max(cos_i, 1 / 3) <= tol:
            continue                                   # on its wall
        short[i] = k < 0 or r <= t
        behind = k >= 0 and r > t
        if not behind and near_unfree(qx, qy, tol):
            continue                                   # short, where the map is not known free
        def beside(place, t=t, r=r, ang=ang, qx=qx, qy=qy, tol=tol):
            at = min(t, r) if math.isfinite(t) else r
            alpha = math.atan2(place, at) + 0.5 * mp.beam_divergence_rad
            sides = [_ray_loop(x, y, ang + sgn * alpha, seg) for sgn in (1, -1)]
            if any(_fits_loop(qx, qy, ang, ks, seg, tol) for _, ks, _ in sides):
                return True                            # fits the wall beside the beam
            seen = [v for v in (t, sides[0][0], sides[1][0]) if math.isfinite(v)]
            if len(seen) >= 2 and max(seen) - min(seen) > tol \
                    and min(seen) - tol <= r <= max(seen) + tol:
                return True                            # a mixed pixel across an edge
            # beside the occluder, short, not free
            return any(r < ts - tol * 3 for ts, _, _ in sides) and near_unfree(qx, qy, tol)

        if beside(h):
            continue
        if behind and inside_band(t, r, ang):
            continue                                   # inside its wall's occupied cells
        if behind and unknown_at(qx, qy) and beside(2 * h):
            continue                                   # past a wall's end, into the unknown
        flags[i] = True
    # short returns on one surface with their neighbours: an object the map lacks
    obj = surface_runs_loop(short, qxs, qys, gaps, d.object_min_beams, True) \
        if d.object_min_beams > 0 else np.zeros(n, dtype=bool)
    return flags & ~obj


def _grid_scan(grid, pose, n=360, seed=0):
    """True ranges of the grid's walls (the floor plan plus the speck) from `pose`, noise,
    and faults: ghosts behind walls, short returns, mixed pixels at the box's edges."""
    x, y, yaw = pose
    rng = np.random.default_rng(seed)
    inc = 2 * math.pi / n
    th = -math.pi + np.arange(n) * inc
    sm = grid.to_segment_map()
    t = np.array([_ray_loop(x, y, yaw + a, sm.segments)[0] for a in th])
    r = t + rng.normal(0.0, 0.01, n)
    faulty = rng.choice(n, 60, replace=False)
    r[faulty[:20]] += rng.uniform(0.3, 1.5, 20)          # behind the wall
    r[faulty[20:40]] *= rng.uniform(0.2, 0.9, 20)        # in front of it
    r[faulty[40:]] += rng.uniform(-0.1, 0.1, 20)         # near the tolerance
    return np.where(np.isfinite(r), r, np.inf), th


@pytest.mark.parametrize("seed", range(4))
def test_grid_rule_matches_a_plain_loop(det_params, seed):
    grid = _grid_room()
    p = det_params.with_values({"detection.map.refine": False,
                                "detection.map.neighbourhood_beams": 0})
    rng = np.random.default_rng(100 + seed)
    pose = (float(rng.uniform(0.6, 2.0)), float(rng.uniform(0.5, 2.5)),
            float(rng.uniform(-math.pi, math.pi)))
    r, th = _grid_scan(grid, pose, seed=seed)
    mc = MapConsistency(p.detection, grid.to_segment_map())
    valid = (r > 0.05) & (r < 12.0)
    res = mc.check(r.astype(np.float32).astype(np.float64), valid, -math.pi, th[1] - th[0], 0.0,
                   (0.05, 12.0), LaserMotion(*pose), 0)
    ref = grid_rule_loop(p, grid, r.astype(np.float32).astype(np.float64), th, pose)
    assert res.inconsistent.sum() >= 15          # the ghosts and most short returns
    np.testing.assert_array_equal(res.inconsistent, ref)


def test_a_beam_past_a_one_cell_speck_is_not_a_see_through(det_params):
    """A grid cell is occupied when something in it returned: a beam crossing a one-cell
    speck may pass beside the object. Its return from the wall behind fits the wall a beam
    half a cell aside sees; the same return behind a long wall stays flagged."""
    grid = _grid_room(speck=(2.0, 2.0))
    p = det_params.with_values({"detection.map.refine": False})
    mc = MapConsistency(p.detection, grid.to_segment_map())
    x, y = 1.0, 2.0
    r = np.array([3.0, 3.0])
    # bearing 0: the beams cross the speck at 1 m and return from the east wall (3 m)
    past = mc.check(r, np.ones(2, bool), 0.0, 1e-3, 0.0, (0.05, 12.0),
                    LaserMotion(x, y, 0.0), 0)
    assert np.isclose(past.expected[0], 0.975, atol=0.03)   # the speck's cell
    assert not past.inconsistent.any()
    # bearing 90 deg: 40 cm behind the north wall (expected 1 m)
    res = mc.check(np.array([1.4, 1.4]), np.ones(2, bool), math.pi / 2, 1e-3, 0.0,
                   (0.05, 12.0), LaserMotion(x, y, 0.0), 0)
    assert res.inconsistent.all()
    assert res.behind.all()


def test_a_mixed_pixel_at_an_occlusion_edge_passes(det_params):
    """A return between the near and the far surface on a beam whose footprint straddles an
    occlusion edge (the box's corner) is a mixed pixel; between two walls away from any edge
    it is flagged."""
    grid = _grid_room()
    p = det_params.with_values({"detection.map.refine": False})
    mc = MapConsistency(p.detection, grid.to_segment_map())
    x, y = 1.0, 1.0
    # the box's west face x = 2.5, y in [1.0, 1.5], seen from (1.0, 1.0): its south-west
    # corner is at bearing 0; the east wall is 3 m away past it
    inc = math.radians(0.5)
    n = 41
    a0 = -20 * inc
    th = a0 + np.arange(n) * inc
    sm = grid.to_segment_map()
    t = np.array([_ray_loop(x, y, a, sm.segments)[0] for a in th])
    edge = int(np.flatnonzero(np.abs(np.diff(t)) > 0.5)[0])
    r = t.copy()
    mixed = edge if t[edge] < t[edge + 1] else edge + 1      # the near side of the edge
    r[mixed] = 0.5 * (t[edge] + t[edge + 1])
    far_from_edge = edge - 12 if t[edge] < t[edge + 1] else edge + 13
    r[far_from_edge] = t[far_from_edge] + 0.6               # behind the box's face
    res = mc.check(r, np.isfinite(r), a0, inc, 0.0, (0.05, 12.0), LaserMotion(x, y, 0.0), 0)
    assert not res.inconsistent[mixed]
    assert res.inconsistent[far_from_edge]


def test_short_returns_count_only_in_known_free_space(det_params):
    """A return in front of its wall is flagged where the map knows the space is free, not
    within the tolerance of an unknown or occupied cell."""
    grid = _grid_room(unknown=((3.2, 3.7), (2.2, 2.7)))
    p = det_params.with_values({"detection.map.refine": False})
    mc = MapConsistency(p.detection, grid.to_segment_map())
    x, y = 1.0, 2.45
    # east: wall at x = 4 (3 m), unknown patch at 3.2-3.7 on the way; bearing pi: wall x = 0
    th = np.array([0.0, math.pi])
    r = np.array([2.4, 0.5])        # lands in the unknown patch / in known free space
    res = mc.check(r, np.ones(2, bool), 0.0, math.pi, 0.0, (0.05, 12.0),
                   LaserMotion(x, y, 0.0), 0)
    del th
    assert not res.inconsistent[0]
    assert res.inconsistent[1]


@pytest.mark.parametrize("seed", range(5))
def test_pruned_ray_cast_equals_the_brute_force_cast(seed):
    """The lateral test's cast (rays grouped by bearing against the segments their bearings
    can reach) finds what the brute-force cast finds, also from origins a sweep moves."""
    from sentinel_slam.core.map_consistency import cast_rays_pruned

    rng = np.random.default_rng(200 + seed)
    seg = rng.uniform(-6, 6, (400, 4))
    seg[:40, 2:] = seg[:40, :2] + rng.uniform(-0.05, 0.05, (40, 2))   # specks
    n = 300
    ang = rng.uniform(-math.pi, math.pi, n)
    ox, oy = rng.uniform(-0.03, 0.03, n) * (seed % 2), rng.uniform(-0.03, 0.03, n) * (seed % 2)
    t, sid = cast_rays_pruned(np.cos(ang), np.sin(ang), seg, ox, oy)
    t_ref, sid_ref = cast_rays(np.cos(ang), np.sin(ang), seg, ox, oy)
    np.testing.assert_array_equal(sid, sid_ref)
    np.testing.assert_array_equal(t, t_ref)


def test_a_map_saved_with_a_yaw_gives_the_same_flags(det_params):
    """The same grid with its origin turned (a map_server map whose origin has a yaw) and the
    pose turned with it: the same beams are flagged, with the pose refined on the rotated
    grid's nearest-wall field."""
    from sentinel_slam.core.grid_map import GridMap

    g0 = _grid_room()
    yaw_o, tx, ty = 0.6, 2.0, -1.0
    c, s = math.cos(yaw_o), math.sin(yaw_o)
    ox0, oy0, _ = g0.origin
    g = GridMap(g0.data, g0.resolution_m, (tx + c * ox0 - s * oy0, ty + s * ox0 + c * oy0, yaw_o))
    pose0 = (1.3, 1.1, 0.4)
    pose = (tx + c * pose0[0] - s * pose0[1], ty + s * pose0[0] + c * pose0[1], pose0[2] + yaw_o)
    r, th = _grid_scan(g0, pose0, seed=7)
    valid = (r > 0.05) & (r < 12.0)
    out = []
    for grid, ps in ((g0, pose0), (g, pose)):
        sm = grid.to_segment_map()
        assert sm.nearest is not None
        mc = MapConsistency(det_params.detection, sm)
        out.append(mc.check(r, valid, -math.pi, th[1] - th[0], 0.0, (0.05, 12.0),
                            LaserMotion(*ps), 0))
    assert out[0].inconsistent.sum() >= 15
    np.testing.assert_array_equal(out[0].inconsistent, out[1].inconsistent)


def test_a_return_inside_its_walls_occupied_cells_passes(det_params):
    """A wall the grid draws three cells deep (mapped from passes a centimetre apart, or a
    recess): a return from its back lies where the map itself recorded returns and passes; a
    return beyond the band (a see-through) stays flagged."""
    from sentinel_slam.core.grid_map import GridMap

    g0 = GridMap.from_segments(ROOM, GRID_RES)
    data = np.array(g0.data)
    c, _ = g0.to_grid(np.array([4.0]), np.array([0.0]))
    c = int(c[0])
    data[:, c - 3:c + 1][(data[:, c:c + 1] == 100).repeat(4, axis=1)] = 100   # 4 cells deep
    g = GridMap(data, GRID_RES, g0.origin)
    pose = (2.0, 1.5, 0.0)
    n = 360
    th = -math.pi + np.arange(n) * (2 * math.pi / n)
    r, _ = cast_rays(np.cos(th), np.sin(th), ROOM - np.array([2.0, 1.5, 2.0, 1.5]))
    # the beams that meet the x = 4 wall (not the box), away from its corners
    face = np.flatnonzero((np.abs(r * np.cos(th) - 2.0) < 1e-9) & (np.abs(th) < 0.6))
    assert face.size >= 20
    r = r.copy()
    back, beyond = face[::2], face[1::2]
    # the band spans x 3.825-4.025 m (its front cells' centres at 3.85)
    r[back] = (1.85 + 0.1) / np.cos(th[back])                  # inside the band
    r[beyond] = (2.0 + 0.5) / np.cos(th[beyond])               # 0.5 m behind the wall
    p = det_params.with_values({"detection.map.refine": False,
                                "detection.map.neighbourhood_beams": 0})
    res = MapConsistency(p.detection, g.to_segment_map()).check(
        r, np.isfinite(r), -math.pi, th[1] - th[0], 0.0, (0.05, 12.0), LaserMotion(*pose), 0)
    assert not res.inconsistent[back].any()
    assert res.inconsistent[beyond].all()
    np.testing.assert_array_equal(res.inconsistent, grid_rule_loop(p, g, r, th, pose))
    # the returns inside lie past the tolerance behind the band's front (9.2 cm at 2 m
    # would flag them): only the band rule lets them pass
    assert np.all((r[back] - res.expected[back]) * np.cos(th[back]) > 0.095)


def _end_of_wall_grid(beyond: int):
    """A 1 m wall one cell deep (y 2.00-2.05, x 1.0-2.0) with free space in front and the
    rows behind it `beyond` (-1 unknown, 0 free)."""
    from sentinel_slam.core.grid_map import GridMap

    data = np.zeros((80, 60), np.int8)
    data[41:, :] = beyond
    data[40, 20:40] = 100
    return GridMap(data, GRID_RES)


def _one_beam(det_params, grid, aim_x):
    """Flag of one beam from (1.5, 1.0) aimed at (aim_x, 2.025) returning from y = 3.0, and
    whether the plain loop agrees on every beam."""
    x0, y0 = 1.5, 1.0
    ang = math.atan2(2.025 - y0, aim_x - x0)
    r = np.full(8, np.inf)
    r[0] = (3.0 - y0) / math.sin(ang)
    th = ang + 1e-3 * np.arange(8)
    p = det_params.with_values({"detection.map.refine": False,
                                "detection.map.neighbourhood_beams": 0})
    res = MapConsistency(p.detection, grid.to_segment_map()).check(
        r, np.isfinite(r), ang, 1e-3, 0.0, (0.05, 12.0), LaserMotion(x0, y0, 0.0), 0)
    assert np.isfinite(res.expected[0])
    assert res.expected[0] < r[0] - 0.5                  # the return is behind its wall
    ref = grid_rule_loop(p, grid, r, th, (x0, y0, 0.0))
    return bool(res.inconsistent[0]), bool(np.array_equal(res.inconsistent, ref))


def test_a_beam_past_a_walls_end_into_unknown_space_passes(det_params):
    """A grid extends a wall's free end to its last cell's outer edge (x = 2.0 here) and the
    real end lies anywhere in that cell: a beam meeting the wall 4 cm before that edge may
    have passed the real end. Returning from space the map never observed it contradicts
    nothing and passes; the same return in known-free space, or one through the middle of the
    wall, stays flagged. The plain loop agrees in each case."""
    unknown, free = _end_of_wall_grid(-1), _end_of_wall_grid(0)
    assert _one_beam(det_params, unknown, 1.96) == (False, True)
    assert _one_beam(det_params, free, 1.96) == (True, True)       # lands in known-free space
    assert _one_beam(det_params, unknown, 1.5) == (True, True)     # through the wall's middle
    assert _one_beam(det_params, unknown, 1.99) == (False, True)   # past it by half a cell
