"""GridMap: rasterising walls, the centre-line vectorisation and its ray cast against a plain
cell-by-cell march, the distance field, unknown cells."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sentinel_slam.core.grid_map import GridMap, march_ray
from sentinel_slam.core.map_consistency import cast_rays, cast_segments

RES = 0.05
BOX = np.array([[0, 0, 4, 0], [4, 0, 4, 3], [4, 3, 0, 3], [0, 3, 0, 0],
                [1.5, 1.0, 2.5, 1.0], [2.5, 1.0, 2.5, 2.0], [2.5, 2.0, 1.5, 2.0],
                [1.5, 2.0, 1.5, 1.0]], dtype=float)


def _cast(sm, x, y, angles):
    seg = sm.segments - np.array([x, y, x, y])
    ev = sm.events - np.array([x, y])
    inc = float(angles[1] - angles[0])
    return cast_segments(float(angles[0]), inc, np.cos(angles), np.sin(angles), seg, ev)


def test_rasterised_walls_run_through_cell_centres():
    g = GridMap.from_segments(BOX, RES)
    # the cell containing each wall point is occupied; cell centres sit on multiples of RES
    col, row = g.to_grid(np.array([0.0, 4.0, 2.0, 1.5]), np.array([1.0, 2.0, 3.0, 1.5]))
    assert np.allclose(col % 1.0, 0.5)
    assert np.allclose(row % 1.0, 0.5)
    assert all(g.data[int(r), int(c)] == 100 for c, r in zip(col, row, strict=True))
    assert g.data[int(row[0]), int(col[0]) + 2] == 0      # 10 cm inside: free


@pytest.mark.parametrize(("x", "y"), [(0.7, 0.6), (3.3, 2.4), (1.0, 1.5)])
def test_axis_aligned_cast_equals_distance_to_cell_centres(x, y):
    """For walls along the grid axes the expected range is the distance to the wall cells'
    centre line, i.e. to the true wall here (walls on cell centres)."""
    g = GridMap.from_segments(BOX, RES)
    sm = g.to_segment_map()
    angles = np.arange(720) * (2 * math.pi / 720)
    t, _, _ = _cast(sm, x, y, angles)
    t_true, _ = cast_rays(np.cos(angles), np.sin(angles), BOX - np.array([x, y, x, y]))
    # away from corners (where the rasterised corner fills the cell) the two agree exactly
    assert np.median(np.abs(t - t_true)) < 1e-9
    assert np.mean(np.abs(t - t_true) < 1e-6) > 0.97


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_cast_agrees_with_a_plain_cell_march(seed):
    """Reference: march along the ray in 0.5 mm steps until it enters an occupied cell. The
    centre-line rule never hits before that entry, hits within one cell (along the ray) of it
    for at least 90 % of rays, and where it hits later (a ray grazing a wall, or clipping the
    outer quadrant of a corner cell, outside the centre lines) the entry point still lies
    within half a cell's diagonal of a wall line."""
    rng = np.random.default_rng(seed)
    g = GridMap.from_segments(BOX, RES)
    sm = g.to_segment_map()
    x, y = rng.uniform(0.3, 1.2), rng.uniform(0.3, 2.7)
    angles = np.sort(rng.uniform(0, 2 * math.pi, 40))
    t, _ = cast_rays(np.cos(angles), np.sin(angles), sm.segments - np.array([x, y, x, y]))
    ref = np.array([march_ray(g, x, y, a, 6.0) for a in angles])
    assert np.all(np.isfinite(ref))
    assert np.all(np.isfinite(t))
    d = t - ref
    assert np.all(d > -1e-6)
    near = d < RES / np.maximum(np.abs(np.cos(angles)), np.abs(np.sin(angles))) + 1e-6
    assert near.mean() >= 0.9
    seg = sm.segments
    for a, r0 in zip(angles[~near], ref[~near], strict=True):
        px, py = x + r0 * math.cos(a), y + r0 * math.sin(a)
        e = seg[:, 2:] - seg[:, :2]
        u = np.clip(((px - seg[:, 0]) * e[:, 0] + (py - seg[:, 1]) * e[:, 1])
                    / (e * e).sum(axis=1), 0, 1)
        dist = np.hypot(px - seg[:, 0] - u * e[:, 0], py - seg[:, 1] - u * e[:, 1]).min()
        assert dist <= RES / math.sqrt(2) + 1e-9


def test_slanted_wall_within_half_a_cell_of_the_occupied_cells():
    seg = np.array([[0.0, 0.0, 2.0, 1.3]])
    g = GridMap.from_segments(seg, RES)
    sm = g.to_segment_map()
    # every vectorised segment end lies on an occupied cell centre or a free end's outer edge
    pts = np.vstack([sm.segments[:, :2], sm.segments[:, 2:]])
    col, row = g.to_grid(pts[:, 0], pts[:, 1])
    assert np.all(g.data[np.floor(row - 1e-9).astype(int).clip(0),
                         np.floor(col - 1e-9).astype(int).clip(0)] >= 0)
    # rays from below hit the staircase within one cell (perpendicular) of the true line
    n = np.array([-1.3, 2.0]) / math.hypot(1.3, 2.0)
    for u in np.linspace(0.2, 1.8, 9):
        x0, y0 = u, 0.65 * u - 0.5
        t, _ = cast_rays(np.array([0.0]), np.array([1.0]), sm.segments - [x0, y0, x0, y0])
        hx, hy = x0, y0 + t[0]
        assert abs(n @ np.array([hx, hy])) < RES


def test_thick_walls_give_boundary_segments_only_and_specks_a_cross():
    data = np.zeros((40, 40), np.int8)
    data[10:14, 5:35] = 100          # a 4-cell-thick wall
    data[30, 20] = 100               # a speck
    g = GridMap(data, RES)
    sm = g.to_segment_map()
    ys = np.unique(np.round(sm.segments[np.isclose(sm.segments[:, 1], sm.segments[:, 3]), 1], 6))
    # rows 10 and 13 (the faces) carry long segments, rows 11-12 (interior) none
    assert {round((10 + 0.5) * RES, 6), round((13 + 0.5) * RES, 6)} <= set(ys)
    assert round((11 + 0.5) * RES, 6) not in set(ys)
    speck = np.isclose(sm.segments, [20.0 * RES, 30.5 * RES, 21.0 * RES, 30.5 * RES]).all(axis=1)
    assert speck.any()


def test_distance_field_names_a_segment_through_the_nearest_wall_cell():
    g = GridMap.from_segments(BOX, RES)
    sm = g.to_segment_map()
    grid = sm.nearest_grid()
    pts = np.array([[0.3, 1.5], [3.8, 0.5], [2.0, 1.2], [2.0, 2.9]])
    ids = grid.lookup(pts[:, 0], pts[:, 1])
    s = sm.segments[ids]
    # plain loop: distance from each point to its segment equals the distance to the nearest
    # occupied cell centre (within a cell)
    for (px, py), (x0, y0, x1, y1) in zip(pts, s, strict=True):
        e = np.array([x1 - x0, y1 - y0])
        u = np.clip(((px - x0) * e[0] + (py - y0) * e[1]) / (e @ e), 0, 1)
        d_seg = math.hypot(px - (x0 + u * e[0]), py - (y0 + u * e[1]))
        rr, cc = np.nonzero(g.data == 100)
        cx, cy = g.to_map(cc + 0.5, rr + 0.5)
        d_cell = np.min(np.hypot(cx - px, cy - py))
        assert abs(d_seg - d_cell) <= RES


def test_unknown_cells_and_outside():
    data = np.zeros((10, 10), np.int8)
    data[:, 5:] = -1
    g = GridMap(data, 0.1, (1.0, 2.0, 0.0))
    sm = g.to_segment_map()
    u = sm.unknown_at(np.array([1.25, 1.75, 0.5, 3.0]), np.array([2.5, 2.5, 2.5, 2.5]))
    assert u.tolist() == [False, True, True, True]


def test_rotated_origin_maps_cells_with_the_yaw():
    g = GridMap(np.zeros((4, 4), np.int8), 0.5, (1.0, 1.0, math.pi / 2))
    x, y = g.to_map(np.array([1.0]), np.array([0.0]))
    assert np.allclose([x[0], y[0]], [1.0, 1.5])
    col, row = g.to_grid(x, y)
    assert np.allclose([col[0], row[0]], [1.0, 0.0])


def test_bad_grids_are_refused():
    with pytest.raises(ValueError):
        GridMap(np.zeros((2, 2), np.int8), 0.0)
    with pytest.raises(ValueError):
        GridMap(np.zeros(4, np.int8), 0.05)
    with pytest.raises(ValueError):
        GridMap(np.zeros((2, 2), np.int8), 0.05, (math.nan, 0.0, 0.0))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_compiled_cast_agrees_with_a_plain_cell_march(seed, kernel_backend):
    """The map test's cast as the detector runs it (compiled cell march through the grid's
    wall index, or the numpy sweep), against the plain march: the rule of the test above."""
    from sentinel_slam.core.map_kernels import cast_compiled

    rng = np.random.default_rng(seed)
    g = GridMap.from_segments(np.vstack([BOX, [[0.5, 0.5, 1.2, 2.6], [3.0, 0.3, 3.7, 2.2]]]), RES)
    sm = g.to_segment_map()
    x, y, yaw = rng.uniform(0.3, 1.2), rng.uniform(0.3, 2.7), rng.uniform(-3, 3)
    n = 1800
    inc = 2 * math.pi / n
    th = -math.pi + np.arange(n) * inc
    cb, sb = np.cos(th), np.sin(th)
    fast = cast_compiled(sm, (x, y, yaw), -math.pi, inc, cb, sb, (0.0, 0.0), 1e-6)
    if kernel_backend == "numpy":
        assert fast is None
        t, _, _ = _cast(sm, x, y, th + yaw)
    else:
        assert sm.n_segments > 48   # the cell march, not the test of every wall
        t = fast[1]
    pick = np.sort(rng.choice(n, 40, replace=False))
    a = th[pick] + yaw
    ref = np.array([march_ray(g, x, y, ai, 6.0) for ai in a])
    d = t[pick] - ref
    assert np.all(np.isfinite(ref))
    # a staircase link of a slanted wall cuts the corner between two diagonal cells: a ray may
    # meet it up to half a cell's diagonal before it enters an occupied cell
    assert np.all(d > -RES / math.sqrt(2) / np.maximum(np.abs(np.cos(a)), np.abs(np.sin(a))))
    near = np.abs(d) < RES / np.maximum(np.abs(np.cos(a)), np.abs(np.sin(a))) + 1e-6
    assert near.mean() >= 0.85


@pytest.mark.parametrize("yaw", [0.3, -2.0, math.pi / 2])
def test_a_rotated_grid_gets_the_same_nearest_walls_as_its_unrotated_twin(yaw):
    """A map saved with a yaw in its origin: its nearest-wall lookup is the distance field
    (not the brute-force grid over all segments), and a point names a wall as near as the
    unrotated twin's answer for the same point in grid coordinates (within a cell)."""
    g0 = GridMap.from_segments(BOX, RES)
    g = GridMap(g0.data, RES, (0.7, -0.4, yaw))
    sm, sm0 = g.to_segment_map(), g0.to_segment_map()
    assert sm.nearest is not None
    rng = np.random.default_rng(5)
    col = rng.uniform(-10, g0.width + 10, 300)
    row = rng.uniform(-10, g0.height + 10, 300)
    x, y = g.to_map(col, row)
    x0, y0 = g0.to_map(col, row)

    def dist(segmap, px, py, ids):
        s = segmap.segments[ids]
        e = s[:, 2:] - s[:, :2]
        u = np.clip(((px - s[:, 0]) * e[:, 0] + (py - s[:, 1]) * e[:, 1])
                    / (e * e).sum(axis=1), 0, 1)
        return np.hypot(px - (s[:, 0] + u * e[:, 0]), py - (s[:, 1] + u * e[:, 1]))

    ids = sm.nearest_grid().lookup(x, y)
    ids0 = sm0.nearest_grid().lookup(x0, y0)
    assert np.all(ids >= 0)
    assert np.all(ids0 >= 0)
    d, d0 = dist(sm, x, y, ids), dist(sm0, x0, y0, ids0)
    assert np.all(np.abs(d - d0) <= 1.5 * RES)


def test_the_nearest_wall_lookup_names_only_faces_seen_from_free_space():
    """A wall mapped three cells deep with unknown space behind it (a building's outer wall):
    a return that lands inside the band, nearer its back, is matched to the front face, the
    only one a beam from the free room can have met (the back face never returned a beam)."""
    res = 0.05
    data = np.full((40, 40), -1, np.int8)
    data[:, :20] = 0                      # the free room, x < 1.0 m
    data[:, 20:23] = 100                  # the wall band, x 1.00-1.15 m; unknown beyond
    g = GridMap(data, res)
    sm = g.to_segment_map()
    ids = sm.nearest_grid().lookup(np.array([1.12, 1.13]), np.array([1.0, 1.0]))
    s = sm.segments[ids]
    # the front face runs through the first band column's centres (x = 1.025)
    assert np.allclose(s[:, 0], 1.025)
    assert np.allclose(s[:, 2], 1.025)
