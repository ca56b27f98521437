"""Every figure function draws something and writes a non-empty PNG."""

from __future__ import annotations

import math

import numpy as np

from sentinel_slam.analysis.aggregate import PAPER_TABLE, condition_stats
from sentinel_slam.analysis.figures import (
    ScanView,
    Wall,
    new_figure,
    plot_arena_map,
    plot_reliability_grid,
    plot_scan_view,
    plot_timeseries,
    save_figure,
)
from sentinel_slam.analysis.tiles import PAPER_TILES, TileMap

from .conftest import synthetic_run

WALLS = [Wall(0, 0, 1.85, 0, "opaque"), Wall(1.85, 0, 1.85, 2.45), Wall(1.85, 2.45, 0, 2.45),
         Wall(0, 2.45, 0, 0), Wall(0.62, 0.62, 1.23, 0.62, "glass")]


def _is_png(path):
    data = path.read_bytes()
    return data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000


def test_grid_and_map(tmp_path):
    t = synthetic_run("glass", 0, PAPER_TABLE["glass"]["tiles"])
    cs = condition_stats(t, "glass")
    fig = new_figure(8, 3)
    ax = fig.add_subplot(1, 2, 1)
    plot_reliability_grid(ax, {"glass": cs}, PAPER_TILES,
                          paper={"glass": PAPER_TABLE["glass"]["tiles"]})
    assert len(ax.patches) == 20  # a cell and a paper-state swatch per tile
    assert any(txt.get_text() == ".24" or txt.get_text().startswith("paper")
               for txt in ax.texts)
    tm = TileMap.from_rects({f"T{i + 1}": (0.62 * (i % 3), 0.62 * (i // 3),
                                           0.62 * (i % 3 + 1), 0.62 * (i // 3 + 1))
                             for i in range(10)})
    ax2 = fig.add_subplot(1, 2, 2)
    plot_arena_map(ax2, tm, WALLS, cs)
    assert len(ax2.patches) == 10
    save_figure(fig, tmp_path / "map.png")
    assert _is_png(tmp_path / "map.png")


def test_timeseries(tmp_path):
    t = synthetic_run("glass", 0, PAPER_TABLE["glass"]["tiles"], watchdog_in="T6")
    ts = (t.stamp_ns - t.stamp_ns[0]) * 1e-9
    fig = new_figure(8, 3)
    ax = fig.add_subplot()
    plot_timeseries(ax, ts, t.r_geo, t.r_cross, t.r, t.tile, t.watchdog, (0.6, 0.3),
                    others_r_geo=[(ts, t.r_geo * 0.9)])
    labels = [txt.get_text() for txt in ax.texts]
    assert labels == list(PAPER_TILES)
    save_figure(fig, tmp_path / "ts.png")
    assert _is_png(tmp_path / "ts.png")


def test_scan_view(tmp_path):
    n = 360
    ang = -math.pi + np.arange(n) * 2 * math.pi / n
    rng = np.full(n, 1.0)
    valid = np.ones(n, bool)
    valid[:40] = False
    compared = np.zeros(n, bool)
    compared[150:210] = True
    agree = compared.copy()
    agree[150:170] = False
    view = ScanView("glass", 0, "T5", 12.3, (0.9, 0.3), 0.0, ang, rng, valid, compared, agree,
                    0.7, 0.5, 0.64)
    fig = new_figure(4, 5)
    ax = fig.add_subplot()
    plot_scan_view(ax, view, WALLS)
    legend = [h.get_label() for h in ax.get_legend_handles_labels()[0]]
    assert any(s.endswith(": 40") for s in legend)   # invalid
    assert any(s.endswith(": 20") for s in legend)   # disagree
    save_figure(fig, tmp_path / "scan.png")
    assert _is_png(tmp_path / "scan.png")
