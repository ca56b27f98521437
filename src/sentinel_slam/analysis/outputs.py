"""The figure set of an experiment (or of recorded bags) written as PNGs.

Composes the `figures.plot_*` primitives into the files under `DIR/figures/`:
`reliability_grid.png`, `reliability_map.png`, `timeseries_<condition>.png`, `scan_view.png`,
and `corridor_timeseries.png`. Returns the paths written, relative to the output directory.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from .aggregate import PAPER_TABLE, ConditionStats
from .figures import (
    ScanView,
    Wall,
    material_legend_handles,
    new_figure,
    plot_arena_map,
    plot_reliability_grid,
    plot_scan_view,
    plot_timeseries,
    save_figure,
    state_legend_handles,
)
from .table import VerdictTable
from .tiles import TileMap

__all__ = ["arena_walls", "write_figures"]


def arena_walls(world, tilemap: TileMap | None = None, margin_m: float = 0.3) -> list[Wall]:
    """The world's walls as figure Walls, keeping those near the tiles (drops the room around)."""
    walls = [Wall(w.p0[0], w.p0[1], w.p1[0], w.p1[1], w.material) for w in world.walls]
    if tilemap is None or not tilemap.polygons:
        return walls
    pts = np.concatenate(tilemap.polygons)
    lo, hi = pts.min(axis=0) - margin_m, pts.max(axis=0) + margin_m

    def near(w: Wall) -> bool:
        return all(lo[0] <= x <= hi[0] and lo[1] <= y <= hi[1]
                   for x, y in ((w.x0, w.y0), (w.x1, w.y1)))

    return [w for w in walls if near(w)]


def _run_series(table: VerdictTable, condition: str, trial: int, t0_ns: int):
    m = (table.condition == condition) & (table.trial == trial)
    t = table.select(m)
    return (t.stamp_ns - t0_ns) * 1e-9, t


def write_figures(
    out_dir: Path,
    stats: Mapping[str, ConditionStats],
    table: VerdictTable,
    tilemap: TileMap,
    walls: Sequence[Wall] | Mapping[str, Sequence[Wall]],
    views: Mapping[str, ScanView],
    start_ns: int | Mapping[tuple[str, int], int],
    gate_thresholds: tuple[float, float],
    corridor: tuple[VerdictTable, Mapping[str, tuple[float, float]], int] | None = None,
    path_xy: np.ndarray | None = None,
) -> list[str]:
    """Write every figure. `walls` are shared or per condition (each condition re-materials the
    obstacle); `start_ns` is the run start, shared or per (condition, trial)."""
    fig_dir = out_dir / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    written: list[str] = []
    tiles = list(tilemap.names)
    conds = list(stats)

    def walls_of(cond: str) -> Sequence[Wall]:
        if isinstance(walls, Mapping):
            return walls.get(cond, ())
        return walls

    all_walls = [w for c in conds for w in walls_of(c)]

    def start(cond: str, trial: int) -> int:
        if isinstance(start_ns, Mapping):
            return int(start_ns.get((cond, trial), 0))
        return int(start_ns)

    # 1. The paper's grid: conditions x tiles.
    fig = new_figure(1.0 + 0.75 * len(tiles), 1.2 + 0.62 * len(conds))
    ax = fig.add_subplot()
    plot_reliability_grid(ax, stats, tiles,
                          paper={c: PAPER_TABLE[c]["tiles"] for c in conds if c in PAPER_TABLE})
    ax.set_title("Per-tile R_geo by condition: ours (colour = our state); small print: the "
                 "paper's value, swatch = its state", fontsize=10)
    fig.legend(handles=state_legend_handles(), loc="outside lower center", ncol=4, fontsize=8,
               frameon=False)
    save_figure(fig, fig_dir / "reliability_grid.png")
    written.append("figures/reliability_grid.png")

    # 2. The same on the arena plan, one panel per condition.
    n = len(conds)
    fig = new_figure(2.3 * n + 0.4, 3.6)
    for i, cond in enumerate(conds):
        ax = fig.add_subplot(1, n, i + 1)
        plot_arena_map(ax, tilemap, walls_of(cond), stats[cond], path_xy=path_xy)
    fig.suptitle("Spatial reliability map: per-tile R_geo on the arena plan", fontsize=11)
    fig.legend(handles=state_legend_handles() + material_legend_handles(all_walls),
               loc="outside lower center", ncol=4, fontsize=7.5, frameon=False)
    save_figure(fig, fig_dir / "reliability_map.png")
    written.append("figures/reliability_map.png")

    # 3. One time series per condition: first trial bold, the others faint.
    for cond in conds:
        trials = sorted({int(x) for x in np.unique(table.trial[table.condition == cond])})
        if not trials:
            continue
        t_s, t = _run_series(table, cond, trials[0], start(cond, trials[0]))
        others = []
        for tr in trials[1:]:
            ts_o, to = _run_series(table, cond, tr, start(cond, tr))
            others.append((ts_o, to.r_geo))
        fig = new_figure(9.0, 3.4)
        ax = fig.add_subplot()
        plot_timeseries(ax, t_s, t.r_geo, t.r_cross, t.r, t.tile, t.watchdog,
                        gate_thresholds=gate_thresholds, others_r_geo=others)
        cs = stats[cond]
        faint = f" (faint: R_geo of the other {len(others)} trials)" if others else ""
        ax.set_title(
            f"{cond}: trial {trials[0]}{faint} — "
            f"R̄ = {_f(cs.mean)}, Min = {_f(cs.min)} ({cs.min_tile}), failure zone "
            f"{_f(cs.failure_zone_mean)}", fontsize=9, pad=14)
        _band_legend(fig, ax, gate_thresholds)
        save_figure(fig, fig_dir / f"timeseries_{cond}.png")
        written.append(f"figures/timeseries_{cond}.png")

    # 4. Scan view: one typical failure-zone scan per condition.
    order = [c for c in conds if c in views]
    if order:
        fig = new_figure(3.0 * len(order) + 0.4, 5.4)
        for i, cond in enumerate(order):
            v = views[cond]
            ax = fig.add_subplot(1, len(order), i + 1)
            plot_scan_view(ax, v, walls_of(cond))
            ax.set_title(f"{cond}, {v.tile}, t = {v.stamp_s:.1f} s\nR_geo {v.r_geo:.2f}, "
                         f"R_cross {v.r_cross:.2f}, R {v.r:.2f}"
                         + ("" if not np.isfinite(v.fail_share)
                            else f", f = {100 * v.fail_share:.0f} %"), fontsize=8)
            ax.legend(fontsize=5.5, loc="upper center", bbox_to_anchor=(0.5, -0.13),
                      markerscale=1.5, frameon=False)
        fig.suptitle("A typical failure-zone scan per condition (R_geo nearest the run's "
                     "failure-zone median): what each beam did", fontsize=10)
        fig.legend(handles=material_legend_handles(all_walls), loc="outside lower center",
                   ncol=5, fontsize=7.5, frameon=False)
        save_figure(fig, fig_dir / "scan_view.png")
        written.append("figures/scan_view.png")

    # 5. Corridor: every trial's scores against time with the phases marked.
    if corridor is not None and len(corridor[0]):
        ctable, _phases, c_start = corridor
        trial = int(ctable.trial[0])
        t = ctable.select(ctable.trial == trial)
        t_s = (t.stamp_ns - c_start) * 1e-9
        fig = new_figure(9.0, 3.4)
        ax = fig.add_subplot()
        plot_timeseries(ax, t_s, t.r_geo, t.r_cross, t.r, t.tile, t.watchdog,
                        gate_thresholds=gate_thresholds)
        ax.set_title(f"Corridor (trial {trial}): acrylic sheets around the robot, then removed",
                     fontsize=9, pad=14)
        _band_legend(fig, ax, gate_thresholds, boundary="phase boundary")
        save_figure(fig, fig_dir / "corridor_timeseries.png")
        written.append("figures/corridor_timeseries.png")
    return written


def _f(v: float | None) -> str:
    return "–" if v is None else f"{v:.3f}"


def _band_legend(fig, ax, gate_thresholds: tuple[float, float],
                 boundary: str = "tile boundary") -> None:
    from matplotlib.lines import Line2D

    handles, labels = ax.get_legend_handles_labels()
    handles += state_legend_handles()[:3]
    labels += [h.get_label() for h in state_legend_handles()[:3]]
    handles.append(Line2D([], [], color="#444444", lw=0.7, ls=":"))
    labels.append(f"gate thresholds ({', '.join(f'{t:g}' for t in gate_thresholds)})")
    handles.append(Line2D([], [], color="#555555", lw=0.6, ls="--"))
    labels.append(boundary)
    fig.legend(handles, labels, loc="outside right center", fontsize=7, frameon=False)
