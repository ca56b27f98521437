"""Files of an evaluation: summary.json, runs.csv, pertile.csv, trajectories.csv, report.md,
figures/. Also the hook `sentinel experiment --evaluate` calls (`append_to_experiment`).

trajectories.csv holds every pose of every stream with the ground truth beside it, so any
metric can be recomputed from the files alone (columns: condition, trial, stream, stamp (s),
x, y, yaw, status, x_gt, y_gt, yaw_gt, tile).
"""

from __future__ import annotations

import csv
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from .localise import Status
from .run import EvaluationConfig, EvaluationResult, RunEvaluation, load_world, run_evaluation
from .summary import summarise

__all__ = ["append_to_experiment", "write_figures", "write_outputs"]


def _write_csv(path: Path, header: list[str], rows) -> None:
    with open(path, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)


def _g(x: Any) -> str:
    if x is None:
        return ""
    if isinstance(x, float):
        return f"{x:.6g}"
    return str(x)


def write_runs_csv(result: EvaluationResult, path: Path) -> None:
    """One row per (run, stream): the headline numbers of each run."""
    header = ["condition", "trial", "stream", "ape_trans_rmse_m", "ape_trans_max_m",
              "ape_rot_rmse_deg", "rpe_trans_rmse_m", "rpe_rot_rmse_deg", "phantom_cells",
              "lost_cells", "iou", "occupied_cells", "registered", "scans", "same_as",
              "gate_pass", "gate_degraded", "gate_reject"]
    rows = []
    for r in result.runs:
        for name, s in r.streams.items():
            e, q = s.errors, s.quality
            rows.append([
                r.task.condition, r.task.trial, name,
                _g(float(np.sqrt(np.mean(e.ape_trans_m ** 2)))), _g(float(e.ape_trans_m.max())),
                _g(float(np.sqrt(np.mean(e.ape_rot_deg ** 2)))),
                _g(float(np.sqrt(np.mean(e.rpe_trans_m ** 2))) if e.rpe_trans_m.size else None),
                _g(float(np.sqrt(np.mean(e.rpe_rot_deg ** 2))) if e.rpe_rot_deg.size else None),
                _g(q.phantom_cells if q else None), _g(q.lost_cells if q else None),
                _g(q.iou if q else None), _g(q.occupied_cells if q else None),
                int(np.count_nonzero(s.localisation.status == Status.REGISTERED)),
                len(r.stamps_ns), s.same_as or "", r.gate.get("pass", 0),
                r.gate.get("degraded", 0), r.gate.get("reject", 0),
            ])
    _write_csv(path, header, rows)


def write_pertile_csv(summary: dict[str, Any], path: Path) -> None:
    header = ["condition", "stream", "tile", "ape_trans_rmse_m", "ape_trans_max_m",
              "ape_rot_rmse_deg", "rpe_trans_rmse_m", "n_scans"]
    rows = []
    for c, cd in summary["conditions"].items():
        for name, s in cd["streams"].items():
            for tile, t in s.get("tiles", {}).items():
                rows.append([c, name, tile, _g(t["ape_trans_m"]["rmse"]),
                             _g(t["ape_trans_m"]["max"]), _g(t["ape_rot_deg"]["rmse"]),
                             _g(t["rpe_trans_m"]["rmse"]), t["ape_trans_m"]["n"]])
    _write_csv(path, header, rows)


def write_trajectories_csv(result: EvaluationResult, path: Path) -> None:
    header = ["condition", "trial", "stream", "stamp", "x", "y", "yaw", "status", "x_gt",
              "y_gt", "yaw_gt", "tile"]
    with open(path, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(header)
        for r in result.runs:
            st = r.stamps_ns
            stamp = [f"{s // 1_000_000_000}.{s % 1_000_000_000:09d}" for s in st.tolist()]
            for name, s in r.streams.items():
                p = s.localisation.poses
                codes = [Status(int(c)).name.lower() for c in s.localisation.status]
                for k in range(len(st)):
                    w.writerow([r.task.condition, r.task.trial, name, stamp[k],
                                repr(float(p[k, 0])), repr(float(p[k, 1])), repr(float(p[k, 2])),
                                codes[k], repr(float(r.truth[k, 0])), repr(float(r.truth[k, 1])),
                                repr(float(r.truth[k, 2])), r.tiles[k]])


def _map_run(result: EvaluationResult, condition: str) -> RunEvaluation | None:
    for r in result.runs:
        if r.task.condition == condition and any(
                s.counts is not None for s in r.streams.values()):
            return r
    return None


def write_figures(result: EvaluationResult, fig_dir: Path) -> list[str]:
    """trajectories_<cond>.png and maps_<cond>.png (first run of each condition)."""
    from ..analysis.figures import new_figure, save_figure
    from ..analysis.outputs import arena_walls
    from ..experiment import tilemap_of
    from .report import (
        map_legend_handles,
        plot_arena,
        plot_error_timeline,
        plot_occupancy,
        plot_trajectories,
    )

    fig_dir.mkdir(parents=True, exist_ok=True)
    labels = {n: n for n in result.config.stream_names()}
    written: list[str] = []
    for c in result.config.conditions:
        runs = [r for r in result.runs if r.task.condition == c]
        if not runs:
            continue
        r = runs[0]
        world = load_world(result.config, c)
        tm = tilemap_of(world)
        walls = arena_walls(world, tm)
        fz = tuple(world.failure_zone)
        # Trajectories over the arena, APE over time beside them.
        est = {n: s.localisation.poses for n, s in r.streams.items() if s.same_as is None}
        lab = {n: labels[n] + "".join(f" = {m}" for m, s in r.streams.items()
                                      if s.same_as == n) for n in est}
        fig = new_figure(11, 4.6)
        ax1, ax2 = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1, 1.5]})
        plot_arena(ax1, walls, tm, fz)
        plot_trajectories(ax1, r.truth, est, lab)
        ax1.set_title(f"{c}, trial {r.task.trial}: trajectories (failure zone shaded)",
                      fontsize=9)
        ax1.legend(fontsize=6, loc="upper right")
        t_s = (r.stamps_ns - r.stamps_ns[0]) * 1e-9
        plot_error_timeline(ax2, t_s, {n: r.streams[n].errors.ape_trans_m for n in est},
                            np.isin(r.tiles, fz), lab)
        ax2.set_title("translation APE; failure-zone scans shaded", fontsize=9)
        ax2.legend(fontsize=6, loc="upper left")
        name = f"figures/trajectories_{c}.png"
        save_figure(fig, fig_dir.parent / name)
        written.append(name)
        # Built maps side by side (identical inputs drawn once) and the truth.
        mr = _map_run(result, c)
        if mr is None:
            continue
        mapped = [(n, s) for n, s in mr.streams.items()
                  if s.counts is not None and s.same_as is None]
        if not mapped:
            continue
        fig = new_figure(3.0 * (len(mapped) + 1), 3.9)
        gs = fig.add_gridspec(2, len(mapped) + 1, height_ratios=[12, 1])
        axes = [fig.add_subplot(gs[0, i]) for i in range(len(mapped) + 1)]
        xs = [v for w in walls for v in (w.x0, w.x1)]
        ys = [v for w in walls for v in (w.y0, w.y1)]
        lim = (min(xs) - 0.8, max(xs) + 0.8, min(ys) - 0.8, max(ys) + 0.8)
        for ax, (n, s) in zip(axes, mapped, strict=False):
            q = s.quality
            same = [m for m, t in mr.streams.items() if t.same_as == n]
            title = (f"{n}{' = ' + ', '.join(same) if same else ''}\nphantom {q.phantom_cells}, "
                     f"lost {q.lost_cells}, IoU {q.iou:.2f}")
            plot_occupancy(ax, s.counts, mr.truth_map, result.config.tol_cells, title)
        ax = axes[len(mapped)]
        truth_img = np.ones((*mr.truth_map.shape, 3))
        truth_img[mr.truth_map] = 0.1
        ax.imshow(truth_img, origin="lower", extent=mr.grid.extent, interpolation="nearest")
        ax.set_title("ground truth (walls seen by the clean run)", fontsize=8)
        for a in axes:
            a.set_xlim(lim[0], lim[1])
            a.set_ylim(lim[2], lim[3])
            a.set_xticks([])
            a.set_yticks([])
        leg = fig.add_subplot(gs[1, :])
        leg.axis("off")
        leg.legend(handles=map_legend_handles(), loc="center", ncol=5, fontsize=7,
                   frameon=False)
        name = f"figures/maps_{c}.png"
        save_figure(fig, fig_dir.parent / name)
        written.append(name)
    return written


def write_outputs(result: EvaluationResult, out_dir: Path, heading_level: int = 1,
                  summary: dict[str, Any] | None = None) -> list[str]:
    """Write every file into the existing directory `out_dir`; returns the names written."""
    from ...params import dump_params
    from ..analysis.summary import write_json
    from .report import render_markdown

    out_dir = Path(out_dir)
    summary = summary if summary is not None else summarise(result)
    (out_dir / "params.yaml").write_text(dump_params(result.params), encoding="utf-8")
    write_runs_csv(result, out_dir / "runs.csv")
    write_pertile_csv(summary, out_dir / "pertile.csv")
    write_trajectories_csv(result, out_dir / "trajectories.csv")
    figures = write_figures(result, out_dir / "figures")
    write_json(summary, out_dir / "summary.json")
    (out_dir / "report.md").write_text(render_markdown(summary, figures, heading_level),
                                       encoding="utf-8")
    return ["summary.json", "runs.csv", "pertile.csv", "trajectories.csv", "report.md",
            "params.yaml", *figures]


def append_to_experiment(exp_dir: Path, conditions: tuple[str, ...], trials: int, seed: int,
                         duration_s: float | None, params, jobs: int | None = None,
                         progress: Callable[[RunEvaluation], None] | None = None
                         ) -> dict[str, Any]:
    """`sentinel experiment --evaluate`: evaluate the experiment's own runs (same conditions,
    trials, seed, duration and parameters; the simulator is deterministic, so these are the
    very runs the experiment scored) into `exp_dir/evaluation/`, and append the report
    section to `exp_dir/report.md` with links into that folder."""
    from .report import render_markdown

    exp_dir = Path(exp_dir)
    config = EvaluationConfig(conditions=tuple(conditions), trials=trials, seed=seed,
                              duration_s=duration_s)
    if progress is None:
        from tqdm import tqdm

        n = len(conditions) * trials
        with tqdm(total=n, desc="evaluation runs", unit="run", file=sys.stderr,
                  disable=None, dynamic_ncols=True) as bar:
            result = run_evaluation(config, params, jobs, lambda r: bar.update(1))
    else:
        result = run_evaluation(config, params, jobs, progress)
    sub = exp_dir / "evaluation"
    sub.mkdir()
    summary = summarise(result)
    figures = write_outputs(result, sub, heading_level=1, summary=summary)
    section = render_markdown(summary, [f"evaluation/{f}" for f in figures
                                        if f.startswith("figures/")], heading_level=2)
    report = exp_dir / "report.md"
    text = report.read_text(encoding="utf-8") if report.exists() else ""
    report.write_text(text.rstrip("\n") + "\n\n" + section + "\n\nFull evaluation output: "
                      "`evaluation/` (summary.json, runs.csv, pertile.csv, trajectories.csv).\n",
                      encoding="utf-8")
    return summary
