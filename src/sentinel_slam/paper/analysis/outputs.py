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
    plot_gate_series,
    plot_r_geo_series,
    plot_reliability_grid,
    plot_scan_view,
    save_figure,
    state_legend_handles,
)
from .table import TaggedTable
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


def _grid_figure(path: Path, stats: Mapping[str, ConditionStats], tiles: Sequence[str]) -> None:
    conds = list(stats)
    fig = new_figure(1.0 + 0.75 * len(tiles), 1.2 + 0.62 * len(conds))
    ax = fig.add_subplot()
    plot_reliability_grid(ax, stats, tiles,
                          paper={c: PAPER_TABLE[c]["tiles"] for c in conds if c in PAPER_TABLE})
    ax.set_title("Per-tile R_geo by condition: ours (colour = our state); small print: the "
                 "paper's value, swatch = its state", fontsize=10)
    fig.legend(handles=state_legend_handles(), loc="outside lower center", ncol=4, fontsize=8,
               frameon=False)
    save_figure(fig, path)


def _map_figure(path: Path, stats: Mapping[str, ConditionStats], tilemap: TileMap,
                walls: Mapping[str, Sequence[Wall]], path_xy: np.ndarray | None) -> None:
    from matplotlib.patches import Patch

    conds = list(stats)
    n = len(conds)
    fz = next(iter(stats.values())).failure_zone if stats else ()
    fig = new_figure(2.3 * n + 0.4, 3.7)
    for i, cond in enumerate(conds):
        ax = fig.add_subplot(1, n, i + 1)
        plot_arena_map(ax, tilemap, walls.get(cond, ()), stats[cond], path_xy=path_xy,
                       highlight=fz)
    fig.suptitle("Spatial reliability map: per-tile R_geo on the arena plan", fontsize=11)
    all_walls = [w for c in conds for w in walls.get(c, ())]
    extra = []
    if fz:
        extra.append(Patch(facecolor="none", edgecolor="#222222", ls="--",
                           label=f"failure zone ({fz[0]}–{fz[-1]})"))
    handles = state_legend_handles() + material_legend_handles(all_walls) + extra
    # as many columns as fit the figure's width (an entry at 7.5 pt takes ~2 in): a wider
    # legend is cut at the figure's edges
    fig.legend(handles=handles, loc="outside lower center", fontsize=7.5, frameon=False,
               ncol=max(1, min(len(handles), int(fig.get_figwidth() / 2.0))))
    save_figure(fig, path)


def _series_figure(path: Path, title: str, t_s: np.ndarray, t: TaggedTable,
                   gate_thresholds: tuple[float, float], zone: Sequence[str], zone_label: str,
                   others: Sequence[tuple[np.ndarray, np.ndarray]] = (),
                   boundary: str = "tile boundary") -> None:
    """Two axes sharing time: R_geo with the analysis states, R with the gate thresholds."""
    from matplotlib.lines import Line2D

    fig = new_figure(9.5, 4.8)
    ax_geo, ax_gate = fig.subplots(2, 1, sharex=True)
    plot_r_geo_series(ax_geo, t_s, t.r_geo, t.tile, t.watchdog, failure_zone=zone,
                      others_r_geo=others, zone_label=zone_label)
    plot_gate_series(ax_gate, t_s, t.r, t.r_cross, t.tile, gate_thresholds, t.watchdog,
                     failure_zone=zone, zone_label=zone_label)
    ax_geo.set_title(title, fontsize=9, pad=16)
    boundary_handle = Line2D([], [], color="#555555", lw=0.6, ls="--")
    for ax in (ax_geo, ax_gate):
        h, lab = ax.get_legend_handles_labels()
        if ax is ax_geo:
            h, lab = [*h, boundary_handle], [*lab, boundary]
        # outside the axes: a legend never covers data
        ax.legend(h, lab, loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=7,
                  frameon=False)
    save_figure(fig, path)


def _timeseries_figure(path: Path, cond: str, stats: ConditionStats,
                       runs: Sequence[tuple[int, np.ndarray, TaggedTable]],
                       gate_thresholds: tuple[float, float]) -> None:
    """`runs`: (trial, time since run start [s], rows) per trial, the first drawn in full."""
    trial, t_s, t = runs[0]
    others = [(ts_o, to.r_geo) for _, ts_o, to in runs[1:]]
    faint = f" (faint: R_geo of the other {len(others)} trials)" if others else ""
    fz = stats.failure_zone
    title = (f"{cond}: trial {trial}{faint} — R̄ = {_f(stats.mean)}, Min = {_f(stats.min)} "
             f"({stats.min_tile}), failure zone {_f(stats.failure_zone_mean)}")
    _series_figure(path, title, t_s, t, gate_thresholds, fz,
                   f"failure zone ({fz[0]}–{fz[-1]})" if fz else "failure zone", others)


def _scan_view_figure(path: Path, views: Sequence[ScanView],
                      walls: Mapping[str, Sequence[Wall]]) -> None:
    fig = new_figure(3.0 * len(views) + 0.4, 5.4)
    for i, v in enumerate(views):
        ax = fig.add_subplot(1, len(views), i + 1)
        plot_scan_view(ax, v, walls.get(v.condition, ()))
        ax.set_title(f"{v.condition}, {v.tile}, t = {v.stamp_s:.1f} s\nR_geo {v.r_geo:.2f}, "
                     f"R_cross {v.r_cross:.2f}, R {v.r:.2f}"
                     + ("" if not np.isfinite(v.fail_share)
                        else f", f = {100 * v.fail_share:.0f} %"), fontsize=8)
        ax.legend(fontsize=5.5, loc="upper center", bbox_to_anchor=(0.5, -0.13),
                  markerscale=1.5, frameon=False)
    fig.suptitle("A typical failure-zone scan per condition (R_geo nearest the run's "
                 "failure-zone median): what each beam did", fontsize=10)
    all_walls = [w for v in views for w in walls.get(v.condition, ())]
    fig.legend(handles=material_legend_handles(all_walls), loc="outside lower center",
               ncol=5, fontsize=7.5, frameon=False)
    save_figure(fig, path)


def _corridor_figure(path: Path, trial: int, t_s: np.ndarray, t: TaggedTable,
                     gate_thresholds: tuple[float, float]) -> None:
    _series_figure(path, f"Corridor (trial {trial}): acrylic sheets around the robot, then "
                   "removed", t_s, t, gate_thresholds, ("acrylic",), "acrylic phase",
                   boundary="phase boundary")


def _call(job: tuple) -> None:
    fn, args = job
    fn(*args)


def write_figures(
    out_dir: Path,
    stats: Mapping[str, ConditionStats],
    table: TaggedTable,
    tilemap: TileMap,
    walls: Sequence[Wall] | Mapping[str, Sequence[Wall]],
    views: Mapping[str, ScanView],
    start_ns: int | Mapping[tuple[str, int], int],
    gate_thresholds: tuple[float, float],
    corridor: tuple[TaggedTable, int] | None = None,
    path_xy: np.ndarray | None = None,
    jobs: int = 1,
) -> list[str]:
    """Write every figure, `jobs` processes at a time. `walls` are shared or per condition
    (each condition re-materials the obstacle); `start_ns` is the run start, shared or per
    (condition, trial); `corridor` is (its table, its start stamp)."""
    fig_dir = out_dir / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    conds = list(stats)
    wall_map = dict(walls) if isinstance(walls, Mapping) else {c: list(walls) for c in conds}

    def start(cond: str, trial: int) -> int:
        if isinstance(start_ns, Mapping):
            return int(start_ns.get((cond, trial), 0))
        return int(start_ns)

    jobs_list: list[tuple[str, tuple]] = [
        ("reliability_grid.png", (_grid_figure, (fig_dir / "reliability_grid.png", dict(stats),
                                                 list(tilemap.names)))),
        ("reliability_map.png", (_map_figure, (fig_dir / "reliability_map.png", dict(stats),
                                               tilemap, wall_map, path_xy))),
    ]
    for cond in conds:
        m = table.condition == cond
        trials = sorted({int(x) for x in np.unique(table.trial[m])})
        runs = []
        for tr in trials:
            t = table.select(m & (table.trial == tr))
            runs.append((tr, (t.stamp_ns - start(cond, tr)) * 1e-9, t))
        if runs:
            name = f"timeseries_{cond}.png"
            jobs_list.append((name, (_timeseries_figure, (fig_dir / name, cond, stats[cond],
                                                          runs, gate_thresholds))))
    ordered = [views[c] for c in conds if c in views]
    if ordered:
        jobs_list.append(("scan_view.png", (_scan_view_figure, (fig_dir / "scan_view.png",
                                                                ordered, wall_map))))
    if corridor is not None and len(corridor[0]):
        ctable, c_start = corridor
        trial = int(ctable.trial[0])
        t = ctable.select(ctable.trial == trial)
        jobs_list.append(("corridor_timeseries.png", (_corridor_figure, (
            fig_dir / "corridor_timeseries.png", trial, (t.stamp_ns - c_start) * 1e-9, t,
            gate_thresholds))))
    work = [job for _, job in jobs_list]
    if jobs > 1 and len(work) > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(max_workers=min(jobs, len(work))) as pool:
            list(pool.map(_call, work))
    else:
        for job in work:
            _call(job)
    return [f"figures/{name}" for name, _ in jobs_list]


def _f(v: float | None) -> str:
    return "–" if v is None else f"{v:.3f}"
