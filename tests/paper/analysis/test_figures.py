"""Every figure function draws something and writes a non-empty PNG."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sentinel_slam.paper.analysis.aggregate import PAPER_TABLE, condition_stats
from sentinel_slam.paper.analysis.figures import (
    ScanView,
    Wall,
    new_figure,
    plot_arena_map,
    plot_gate_series,
    plot_r_geo_series,
    plot_reliability_grid,
    plot_scan_view,
    save_figure,
    spans_of,
    threshold_label,
    zoom_limits,
)
from sentinel_slam.paper.analysis.tiles import FAILURE_ZONE, PAPER_TILES, TileMap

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
    fig = new_figure(8, 5)
    ax_geo, ax_gate = fig.subplots(2, 1, sharex=True)
    plot_r_geo_series(ax_geo, ts, t.r_geo, t.tile, t.watchdog, failure_zone=FAILURE_ZONE,
                      others_r_geo=[(ts, t.r_geo * 0.9)])
    plot_gate_series(ax_gate, ts, t.r, t.r_cross, t.tile, (0.6, 0.3), t.watchdog,
                     failure_zone=FAILURE_ZONE)
    assert [txt.get_text() for txt in ax_geo.texts] == list(PAPER_TILES)
    # one threshold set per axis, each labelled as what it is
    geo_labels = ax_geo.get_legend_handles_labels()[1]
    gate_labels = ax_gate.get_legend_handles_labels()[1]
    assert [x for x in geo_labels if x.startswith(("analysis", "gate"))] == [
        "analysis: pass > 0.9", "analysis: reject < 0.55"]
    assert [x.split(" (")[0] for x in gate_labels if x.startswith(("analysis", "gate"))] == [
        "gate: pass > 0.6", "gate: reject < 0.3"]
    assert "failure zone" in geo_labels
    save_figure(fig, tmp_path / "ts.png")
    assert _is_png(tmp_path / "ts.png")


def test_zoom_limits_follow_the_data():
    rng = np.random.default_rng(0)
    high = rng.uniform(0.88, 0.92, 600)
    lo, hi = zoom_limits(high)
    assert 0.8 < lo < 0.88  # zoomed in to the data (at least 0.1 wide), not the whole 0..1
    assert 0.92 < hi < 0.97
    # a flat series still gets a readable window, inside the bounds
    lo, hi = zoom_limits(np.full(50, 1.0))
    assert hi == 1.02
    assert hi - lo == pytest.approx(0.1)
    # one start-up value at 0 does not flatten the rest (it is marked at the edge instead) ...
    lo, _ = zoom_limits(np.r_[0.0, high])
    assert lo > 0.8
    # ... but a real stretch of low values is shown
    lo, _ = zoom_limits(np.r_[np.full(30, 0.2), high])
    assert lo < 0.2
    assert zoom_limits(np.array([np.nan])) == (-0.02, 1.02)


def test_failure_zone_spans_and_threshold_labels():
    t = np.arange(8, dtype=float)
    tiles = np.array(["T3", "T4", "T5", "T9", "T9", "T4", "T4", "T1"])
    assert spans_of(t, tiles, FAILURE_ZONE) == [(1.0, 3.0), (5.0, 7.0)]
    assert spans_of(t, tiles, ("T7",)) == []
    assert spans_of(t[:2], np.array(["T4", "T4"]), FAILURE_ZONE) == [(0.0, 1.0)]
    assert threshold_label("gate", "reject", 0.3, (0.5, 1.0)) == \
        "gate: reject < 0.3 (below the view)"
    assert threshold_label("analysis", "pass", 0.9, (0.5, 0.8)) == \
        "analysis: pass > 0.9 (above the view)"
    assert threshold_label("gate", "pass", 0.6, (0.5, 1.0)) == "gate: pass > 0.6"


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
