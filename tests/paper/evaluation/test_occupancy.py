"""Counting grid, Karto's occupancy rule, wall rasterisation and the map-damage metrics."""

from __future__ import annotations

import numpy as np
import pytest

from sentinel_slam.paper.evaluation.occupancy import (
    GridSpec,
    MapCounts,
    build_counts,
    map_quality,
    rasterise_segments,
    trace_counts,
)

ARENA = np.array([[0, 0, 1.85, 0], [1.85, 0, 1.85, 2.45], [1.85, 2.45, 0, 2.45],
                  [0, 2.45, 0, 0]], dtype=float)


def _exact_cells(grid, o, e):
    """Reference: cells a segment crosses, by very dense sampling (1/200 of a cell)."""
    n = int(np.ceil(np.hypot(*(e - o)) / (grid.resolution_m / 200))) + 1
    u = np.linspace(0, 1, n)
    idx = grid.flat_index(o[0] + u * (e[0] - o[0]), o[1] + u * (e[1] - o[1]))
    return set(idx[idx >= 0].tolist())


def test_trace_counts_against_dense_reference():
    grid = GridSpec.around(ARENA, 0.05, margin_m=0.5)
    rng = np.random.default_rng(3)
    o = np.column_stack([rng.uniform(0.2, 1.6, 300), rng.uniform(0.2, 2.2, 300)])
    ang = rng.uniform(-np.pi, np.pi, 300)
    length = rng.uniform(0.0, 2.5, 300)
    e = o + np.column_stack([length * np.cos(ang), length * np.sin(ang)])
    hits, passes, off = trace_counts(grid, o, e)
    ref_pass = np.zeros_like(passes)
    ref_hits = np.zeros_like(hits)
    missed = total = 0
    for i in range(len(o)):
        cells = _exact_cells(grid, o[i], e[i])
        # Re-trace one ray alone: the cells it counts must all be crossed by the segment.
        _, p1, _ = trace_counts(grid, o[i:i + 1], e[i:i + 1])
        mine = set(np.flatnonzero(p1).tolist())
        assert p1.max() <= 1  # one pass per ray per cell
        assert mine <= cells
        if grid.flat_index(e[i:i + 1, 0], e[i:i + 1, 1])[0] >= 0:
            c0 = np.floor((o[i] - (grid.x0, grid.y0)) / grid.resolution_m)
            c1 = np.floor((e[i] - (grid.x0, grid.y0)) / grid.resolution_m)
            assert len(mine) >= int(np.abs(c1 - c0).max()) + 1  # >= Bresenham's cells
        missed += len(cells - mine)
        total += len(cells)
        for c in mine:
            ref_pass[c] += 1
        end = grid.flat_index(np.array([e[i, 0]]), np.array([e[i, 1]]))[0]
        if end >= 0:
            ref_hits[end] += 1
            assert end in mine  # the endpoint cell is passed and hit
    np.testing.assert_array_equal(passes, ref_pass)
    np.testing.assert_array_equal(hits, ref_hits)
    assert off == int(sum(grid.flat_index(e[:, 0], e[:, 1]) < 0))
    # Half-cell sampling skips only cells a ray clips at a corner (a Bresenham line, Karto's
    # ray tracer, skips more); it never skips a whole column or row (checked above).
    assert missed / total < 0.15


def test_karto_rule():
    grid = GridSpec(0.0, 0.0, 0.05, 5, 1)
    hits = np.array([[1, 2, 2, 3, 0]])
    passes = np.array([[3, 2, 20, 20, 50]])
    c = MapCounts(grid, hits, passes)
    # 1/3 > 0.1 with 3 > 2 passes; 2 passes is not enough; 2/20 is not > 0.1; 3/20 is.
    np.testing.assert_array_equal(c.occupied(), [[True, False, False, True, False]])
    np.testing.assert_array_equal(c.free(), [[False, False, True, False, True]])


def test_grid_puts_round_walls_in_cell_centres():
    grid = GridSpec.around(ARENA, 0.05)
    for v in (0.0, 1.85, 2.45):
        fx = (v - grid.x0) / grid.resolution_m
        assert abs(fx - np.floor(fx) - 0.5) < 1e-9
    truth = rasterise_segments(grid, ARENA)
    # Each wall is exactly one cell thick: 38 + 50 cells per side pair, corners shared.
    assert truth.sum() == 2 * 38 + 2 * 50 - 4


def test_map_quality_counts():
    grid = GridSpec.around(ARENA, 0.05)
    truth = rasterise_segments(grid, ARENA)
    shifted = np.roll(truth, (1, 1), axis=(0, 1))  # every wall a cell off: within tolerance
    q = map_quality(shifted, truth, tol_cells=1)
    assert (q.phantom_cells, q.lost_cells) == (0, 0)
    assert q.iou == pytest.approx((shifted & truth).sum() / (shifted | truth).sum())
    assert q.iou < 0.05
    q = map_quality(np.roll(truth, 2, axis=0), truth, tol_cells=1)
    # Shifted up two cells: the south row keeps 2 cells at each end within a cell of the
    # west/east walls (38 - 4); the north row now lies beyond the walls' ends (38).
    assert q.phantom_cells == (38 - 4) + 38
    blob = truth.copy()
    iy, ix = divmod(int(grid.flat_index(np.array([0.9]), np.array([1.2]))[0]), grid.nx)
    blob[iy:iy + 3, ix:ix + 4] = True            # a 3 x 4 phantom in free space
    q = map_quality(blob, truth)
    assert q.phantom_cells == 12
    assert q.lost_cells == 0
    assert q.iou == pytest.approx(truth.sum() / (truth.sum() + 12))
    half = truth.copy()
    south = rasterise_segments(grid, ARENA[:1])
    half[south] = False                          # the south wall lost
    q = map_quality(half, truth)
    # Two cells at each end stay within one cell of the west/east walls' remaining cells.
    assert q.lost_cells == south.sum() - 4
    assert q.phantom_cells == 0


def test_unusable_scans_add_nothing(clean_run):
    from sentinel_slam.paper.evaluation.poses import planar_mount

    run = clean_run
    grid = GridSpec.around(ARENA)
    scans = run.scans[:3]
    poses = np.array([(p.x, p.y, p.yaw) for p in run.scan_poses[:3]])
    inf = [np.full(s.ranges.shape, np.inf, np.float32) for s in scans]
    c = build_counts(grid, scans, [inf[0], None, inf[2]], poses, np.zeros((3, 3)),
                     planar_mount(run.tf_static[0]))
    assert c.hits.sum() == 0
    assert c.passes.sum() == 0
    c = build_counts(grid, scans, [s.ranges for s in scans], poses, np.zeros((3, 3)),
                     planar_mount(run.tf_static[0]))
    valid = sum(int((np.isfinite(s.ranges) & (s.ranges > s.range_min)
                     & (s.ranges < s.range_max)).sum()) for s in scans)
    assert c.hits.sum() + c.off_grid_hits == valid
