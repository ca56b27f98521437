"""Tile assignment: rectangles partition the plane, polygons match a reference, interpolation."""

from __future__ import annotations

import numpy as np
from matplotlib.path import Path

from sentinel_slam.paper.analysis.tiles import TileMap, interpolate_xy


def _grid():
    # 3 x 4 cells of 0.6 m with the two central cells of the middle column removed.
    rects = {}
    k = 0
    for j in range(4):
        for i in range(3):
            if i == 1 and j in (1, 2):
                continue
            k += 1
            rects[f"T{k}"] = (i * 0.6, j * 0.6, (i + 1) * 0.6, (j + 1) * 0.6)
    return TileMap.from_rects(rects)


def test_shared_edges_belong_to_exactly_one_tile():
    tm = _grid()
    xs, ys = np.meshgrid(np.linspace(0, 1.79, 180), np.linspace(0, 2.39, 240))
    xs, ys = xs.ravel(), ys.ravel()
    names = tm.assign(xs, ys)
    hole = (xs >= 0.6) & (xs < 1.2) & (ys >= 0.6) & (ys < 1.8)
    assert np.all(names[hole] == "")
    assert np.all(names[~hole] != "")
    # Each point is in exactly one rectangle under half-open [x0, x1) x [y0, y1).
    for name, poly in zip(tm.names, tm.polygons, strict=True):
        x0, y0 = poly.min(axis=0)
        x1, y1 = poly.max(axis=0)
        inside = (xs >= x0) & (xs < x1) & (ys >= y0) & (ys < y1)
        assert np.array_equal(names == name, inside), name


def test_outside_and_nan_are_unassigned():
    tm = _grid()
    out = tm.assign(np.array([-0.1, 5.0, np.nan, 0.3]), np.array([0.3, 0.3, 0.3, np.nan]))
    assert out.tolist() == ["", "", "", ""]


def test_polygon_matches_matplotlib_reference():
    rng = np.random.default_rng(4)
    poly = np.array([[0, 0], [2, 0], [2.5, 1.5], [1, 2.5], [-0.5, 1.0]])
    tm = TileMap(("A",), (poly,))
    pts = rng.uniform(-1, 3, size=(4000, 2))
    ref = Path(poly).contains_points(pts)
    got = tm.assign(pts[:, 0], pts[:, 1]) == "A"
    # Only points within 1e-9 of an edge may differ; random points never are.
    assert np.array_equal(got, ref)


def test_interpolate_xy():
    t = np.array([0, 1_000_000_000, 2_000_000_000]) + 1_700_000_000_000_000_000
    x = np.array([0.0, 1.0, 3.0])
    y = np.array([0.0, -1.0, -1.0])
    q = t[0] + np.array([-1, 0, 500_000_000, 1_500_000_000, 2_000_000_000, 2_000_000_001])
    xi, yi = interpolate_xy(q, t, x, y)
    assert np.isnan(xi[0])
    assert np.isnan(xi[-1])
    np.testing.assert_allclose(xi[1:-1], [0.0, 0.5, 2.0, 3.0])
    np.testing.assert_allclose(yi[1:-1], [0.0, -0.5, -1.0, -1.0])
    e, _ = interpolate_xy(q, np.zeros(0, np.int64), x[:0], y[:0])
    assert np.isnan(e).all()
