"""The paper's experiment end to end: simulate -> score -> analyse -> write.

    tasks   = plan(config)                       # one RunTask per (world, condition, trial)
    outputs = run_tasks(tasks, jobs)             # simulate + score, spread over processes
    result  = analyse(outputs, config, params)   # tables, stats, summary document
    write_outputs(result, out_dir)               # summary.json, pertile.csv, scans.csv, ...

A run's result depends only on its task (world, condition, trial, seed, duration, parameters):
every run gets a fresh simulator and a fresh Engine, results are put back in task order, so the
outputs are identical for any `jobs`. Workers return compact numpy columns, not verdict objects.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..core import score_batch, score_geometric
from ..core.cross_modal import CrossModalScorer
from ..errors import InputError
from ..params import Params, params_to_dict
from ..ros.stream import Stream
from ..types import VerdictKind
from .analysis.aggregate import ConditionStats, condition_stats, phase_summary
from .analysis.claims import check_claims
from .analysis.reachability import reachability_columns
from .analysis.scan_view import ScanView
from .analysis.summary import build_summary
from .analysis.table import TaggedTable, concat_tables
from .analysis.tiles import interpolate_xy
from .experiment_plan import (
    ARENA,
    CONDITIONS,
    CORRIDOR,
    ExperimentConfig,
    RunOutput,
    RunTask,
    compare_params,
    load_sim_world,
    plan,
    sweep_families,
    tilemap_of,
)

__all__ = [
    "ARENA",
    "CONDITIONS",
    "CORRIDOR",
    "ExperimentConfig",
    "ExperimentResult",
    "RunOutput",
    "RunTask",
    "analyse",
    "compare_params",
    "load_sim_world",
    "plan",
    "run_experiment",
    "run_one",
    "run_tasks",
    "sweep_families",
    "tilemap_of",
    "write_outputs",
]

def _phase_at(world, t_rel_s: np.ndarray) -> np.ndarray:
    out = np.full(t_rel_s.shape, "", dtype="<U16")
    for ph in world.phases:
        out[(t_rel_s >= ph.start_s) & (t_rel_s < ph.end_s)] = ph.name
    return out


def _sensor_pose(mount, pose) -> tuple[tuple[float, float], float]:
    """World (x, y) and yaw of a sensor mounted at `mount` on the base pose `pose`."""
    mx, my, _ = mount.xyz
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    return (pose.x + c * mx - s * my, pose.y + s * mx + c * my), pose.yaw + mount.rpy[2]


def _scan_view(task: RunTask, run, world, table: TaggedTable, scan_rows: np.ndarray,
               params: Params, failure: np.ndarray) -> ScanView | None:
    """A typical failure-zone scan (R_geo closest to the run's failure-zone median)."""
    fz = np.isin(table.tile[scan_rows], list(world.failure_zone))
    if not np.any(fz):
        return None
    rows = scan_rows[fz]
    med = np.median(table.r_geo[rows])
    pick = rows[int(np.argmin(np.abs(table.r_geo[rows] - med)))]
    k = int(np.searchsorted(scan_rows, pick))
    scan = run.scans[k]
    _, valid = score_geometric(scan, params.geometric)
    compared = np.zeros(scan.ranges.shape, bool)
    agree = np.zeros(scan.ranges.shape, bool)
    frames = run.depth_frames
    if frames and run.camera is not None and run.extrinsic is not None:
        stamps = np.array([f.stamp_ns for f in frames], dtype=np.int64)
        j = int(np.argmin(np.abs(stamps - scan.stamp_ns)))
        comp = CrossModalScorer(params.cross_modal, run.camera, run.extrinsic).compare(
            scan, valid, frames[j])
        if not isinstance(comp, str):
            compared[comp.beam] = True
            agree[comp.beam] = comp.agree
    pose = run.scan_poses[k]
    xy, yaw = _sensor_pose(world.lidar.mount, pose)
    cam_xy, cam_yaw = _sensor_pose(world.depth.mount, pose)
    hfov = None
    if run.camera is not None:
        hfov = 2.0 * math.atan((run.camera.width / 2.0) / run.camera.fx)
    return ScanView(
        condition=task.condition, trial=task.trial, tile=str(table.tile[pick]),
        stamp_s=(scan.stamp_ns - run.start_ns) * 1e-9, laser_xy=xy, laser_yaw=yaw,
        angles=scan.angles(), ranges=scan.ranges.astype(np.float64), valid=valid,
        compared=compared, agree=agree, r_geo=float(table.r_geo[pick]),
        r_cross=float(table.r_cross[pick]), r=float(table.r[pick]),
        fail_share=float(table.fail_share[pick]),
        failure=failure[k], camera_xy=cam_xy, camera_yaw=cam_yaw,
        camera_hfov_rad=hfov,
    )


def run_one(task: RunTask) -> RunOutput:
    """Simulate one run, score it with a fresh Engine, tag every verdict with its tile."""
    from ..sim import simulate_run

    t0 = time.perf_counter()
    world = load_sim_world(task.world, task.condition, task.duration_s, task.depth_preset,
                           task.depth_model)
    run = simulate_run(world, trial=task.trial, seed=task.seed)
    t_sim = time.perf_counter() - t0
    if task.bag_path is not None:
        from ..sim import write_bag

        write_bag(run, task.bag_path)
    t1 = time.perf_counter()
    params = task.params
    stream = Stream(params, camera=run.camera, extrinsic=run.extrinsic)
    verdicts = run.drive(stream)
    stamps = np.fromiter((v.stamp_ns for v in verdicts), np.int64, len(verdicts))
    is_scan = np.fromiter((v.kind is VerdictKind.SCAN for v in verdicts), bool, len(verdicts))
    scan_rows = np.flatnonzero(is_scan)
    if scan_rows.size != len(run.scans):
        raise RuntimeError(f"{task.label}: {scan_rows.size} scan verdicts for "
                           f"{len(run.scans)} scans")
    # Position: ground truth at each scan stamp; watchdog ticks interpolate the ground truth.
    x = np.empty(len(verdicts))
    y = np.empty(len(verdicts))
    x[scan_rows] = [p.x for p in run.scan_poses]
    y[scan_rows] = [p.y for p in run.scan_poses]
    wd = np.flatnonzero(~is_scan)
    if wd.size:
        gt = run.ground_truth
        x[wd], y[wd] = interpolate_xy(stamps[wd], gt.stamp_ns, gt.x, gt.y)
    if task.world == CORRIDOR:
        tiles = _phase_at(world, (stamps - run.start_ns) * 1e-9)
    else:
        tiles = tilemap_of(world).assign(x, y)
    failure = run.failure_beams()
    reach = reachability_columns(run.scans, list(failure), params.geometric)
    extras = {}
    for name, col in reach.items():
        full = np.full(len(verdicts), np.nan)
        full[scan_rows] = col
        extras[name] = full
    table = TaggedTable.from_verdicts(verdicts, task.condition, task.trial, tiles, **extras)
    view = (_scan_view(task, run, world, table, scan_rows, params, failure)
            if task.want_view else None)
    # Other profiles' R_geo on the same scans: one vectorised LiDAR-only pass each (R_geo does
    # not use the camera; only online adaptation would, and its cross freeze is not modelled).
    t2 = time.perf_counter()
    compare_r_geo = []
    for q in task.compare:
        res = score_batch(run.scans, q)
        compare_r_geo.append(res.r_geo[res.is_scan])
    t_compare = time.perf_counter() - t2
    info = {
        "n_scans": int(scan_rows.size),
        "n_watchdog": int(wd.size),
        "n_depth": len(run.depth_frames),
        "sim_s": t_sim,
        "score_s": time.perf_counter() - t1 - t_compare,
        "compare_s": t_compare,
        "depth_model": run.depth_model,
        "counters": stream.engine.counters.as_dict(),
    }
    from .analysis.localizability import run_columns as localizability_columns

    info["localizability"] = localizability_columns(run.scans, params)
    if task.detection:  # a fresh engine with the detectors on, against the sim's labels
        from .analysis.detection import detect_run

        info["detection"] = detect_run(run, params, seed=task.seed)
    if task.mapless:  # the map-less detectors on the odometry alone, against the same labels
        from .analysis.mapless import score_run as mapless_run

        info["mapless"] = mapless_run(run, params)
    if task.sweep:
        from .analysis.sensitivity import sim_columns

        t3, c3 = time.perf_counter(), time.process_time()
        info["sweep"] = sim_columns(verdicts, task.sweep)
        info["sweep_s"] = time.perf_counter() - t3
        info["sweep_cpu_s"] = time.process_time() - c3
    return RunOutput(task=task, table=table, view=view, info=info,
                     compare_r_geo=tuple(compare_r_geo))


# ------------------------------------------------------------------------------ many runs


def cpu_count() -> int:
    """Cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def run_tasks(
    tasks: Sequence[RunTask],
    jobs: int | None = None,
    progress: Callable[[RunOutput], None] | None = None,
) -> list[RunOutput]:
    """Run every task, `jobs` processes at a time (None = all cores); results in task order."""
    jobs = cpu_count() if jobs is None else int(jobs)
    if jobs < 1:
        raise InputError(f"--jobs must be at least 1, got {jobs}")
    out: list[RunOutput | None] = [None] * len(tasks)
    if jobs == 1 or len(tasks) <= 1:
        for i, t in enumerate(tasks):
            out[i] = run_one(t)
            if progress:
                progress(out[i])
        return out  # type: ignore[return-value]
    with ProcessPoolExecutor(max_workers=min(jobs, len(tasks))) as pool:
        futures = {pool.submit(run_one, t): i for i, t in enumerate(tasks)}
        try:
            for fut in as_completed(futures):
                i = futures[fut]
                out[i] = fut.result()
                if progress:
                    progress(out[i])
        except BaseException:
            # Ctrl-C or a failed run: do not start the queued runs, only wait for the running.
            for fut in futures:
                fut.cancel()
            raise
    return out  # type: ignore[return-value]


# ------------------------------------------------------------------------------ analysis


@dataclass(frozen=True, eq=False)
class ExperimentResult:
    """Everything the writers need."""

    config: ExperimentConfig
    params: Params
    table: TaggedTable
    corridor_table: TaggedTable
    stats: dict[str, ConditionStats]
    summary: dict[str, Any]
    views: dict[str, ScanView]
    outputs: list[RunOutput]


def analyse(outputs: Sequence[RunOutput], config: ExperimentConfig, params: Params
            ) -> ExperimentResult:
    """Per-tile statistics, the corridor phases and the summary document."""
    arena = [o for o in outputs if o.task.world == ARENA]
    corridor = [o for o in outputs if o.task.world == CORRIDOR]
    table = concat_tables([o.table for o in arena])
    ctable = concat_tables([o.table for o in corridor])
    world = load_sim_world(ARENA, config.conditions[0], config.duration_s)
    tiles = world.tile_names
    stats = {c: condition_stats(table, c, tiles, world.failure_zone) for c in config.conditions}
    corr_doc = None
    if corridor:
        cworld = load_sim_world(CORRIDOR, CORRIDOR, config.duration_s)
        corr_doc = {
            "world": CORRIDOR,
            "trials": [o.task.trial for o in corridor],
            "phases_s": {ph.name: [ph.start_s, ph.end_s] for ph in cworld.phases},
            "phases": phase_summary(ctable, [ph.name for ph in cworld.phases]),
            "depth_model": corridor[0].info.get("depth_model"),
        }
    depth = material_behaviour(
        [load_sim_world(ARENA, c, config.duration_s, config.depth_preset, config.depth_model)
         for c in config.conditions]
        + ([load_sim_world(CORRIDOR, CORRIDOR, None, config.depth_preset, config.depth_model)]
           if corridor else [])
    )
    depth["depth_frames_per_run"] = sorted({o.info.get("n_depth") for o in arena})
    summary = build_summary(
        stats,
        config=config.as_dict() | {"duration_s_effective": world.duration_s},
        params=params_to_dict(params),
        profile=params.profile_label,
        corridor=corr_doc,
        depth_behaviour=depth,
        world=ARENA,
        n_verdicts=len(table),
    )
    summary["claims"] = check_claims(summary)
    summary["profiles"] = profiles_side_by_side(arena, params, world.failure_zone)
    det = [o.info["detection"] for o in arena if "detection" in o.info]
    if det:
        from .analysis.detection import summarise as detection_summary

        summary["detection"] = detection_summary(det)
    mapless = [o.info["mapless"] for o in arena if "mapless" in o.info]
    if mapless:
        from .analysis.mapless import summarise_mapless

        summary["mapless"] = summarise_mapless(mapless, with_cost=False)  # same on every run
    from .analysis.localizability import summarise as localizability_summary

    summary["localizability"] = localizability_summary(
        [(o.task.condition, o.info["localizability"], o.table.r_geo[~o.table.watchdog])
         for o in arena if "localizability" in o.info],
        params.detection.localizability.tolerance_m)
    if config.sensitivity and arena and arena[0].task.sweep:
        summary["sensitivity"] = sensitivity_of(arena, params, config.real_data)
    views = {o.task.condition: o.view for o in arena if o.view is not None}
    return ExperimentResult(config, params, table, ctable, stats, summary, views, list(outputs))


def profiles_side_by_side(arena: Sequence[RunOutput], params: Params,
                          failure_zone: Sequence[str]) -> dict[str, Any] | None:
    """The separation measures of the experiment's profile beside those of the compared ones,
    on the same scans (see :func:`sentinel_slam.paper.profiles.separation_metrics`); None when
    nothing is compared or the clean condition is missing."""
    from .profiles import profile_labels, separation_metrics

    if not arena or not arena[0].task.compare:
        return None
    conditions = list(dict.fromkeys(o.task.condition for o in arena))
    if "clean" not in conditions:
        return None
    profiles = [params, *arena[0].task.compare]
    labels = profile_labels(profiles)
    results: dict[str, Any] = {}
    for k, label in enumerate(labels):
        cols = {}
        for c in conditions:
            sel = [o for o in arena if o.task.condition == c]
            tiles, r_geo = [], []
            for o in sel:
                rows = ~o.table.watchdog
                tiles.append(o.table.tile[rows])
                r_geo.append(o.table.r_geo[rows] if k == 0 else o.compare_r_geo[k - 1])
            cols[c] = {"tile": np.concatenate(tiles), "r_geo": np.concatenate(r_geo)}
        results[label] = separation_metrics(cols, failure_zone)
    return {"profiles": labels, "main": labels[0], "conditions": conditions,
            "failure_zone": list(failure_zone), "results": results}


def sensitivity_of(arena: Sequence[RunOutput], params: Params, real_data: str | None
                   ) -> dict[str, Any]:
    """The sensitivity sweep over the arena runs' verdicts (and the real recordings under
    `real_data`, LiDAR-only), one family per profile of the runs' `sweep`."""
    from .analysis import sensitivity as sens
    from .profiles import profile_labels

    table = concat_tables([o.table for o in arena])
    labels = profile_labels(arena[0].task.sweep)
    real_paths = sens.real_recordings(real_data) if real_data else {}
    families = {}
    compare = arena[0].task.compare
    for i, (label, q) in enumerate(zip(labels, arena[0].task.sweep, strict=True)):
        cols = {key: np.concatenate([o.info["sweep"][i][key] for o in arena])
                for key in ("q", "n_valid", "counts")}
        ref = None
        if q != params and q in compare:
            k = compare.index(q)
            ref = np.full(len(table), np.nan)
            ref[~table.watchdog] = np.concatenate([o.compare_r_geo[k] for o in arena])
        rows = sens.rows_from_experiment(table, cols, q, engine_r_geo=ref, own_run=q == params)
        real = {b: sens.rows_from_bag(path, q, b) for b, path in real_paths.items()}
        families[label] = (q, rows, real)
    doc = sens.sweep(families)
    if not real_data:
        doc["real_note"] = ("No real building recordings were given (--real-data DIR, or the "
                            "SENTINEL_REAL_DATA environment variable): the false-alarm share is "
                            "not computed.")
    elif not real_paths:
        doc["real_note"] = f"No recording found in the real-data folder '{Path(real_data).name}'."
    return doc


_INCIDENCE_DEG = (0.0, 30.0, 60.0)


def material_behaviour(worlds: Sequence[Any]) -> dict[str, Any]:
    """Which optics the simulated sensors used for each failure material of `worlds`: outcome
    probabilities (diffuse, transmit, specular, scatter, drop) at 0, 30 and 60 deg incidence,
    for the LiDAR band and the depth camera's band in the run's depth model."""
    from ..sim import DEPTH_PRESETS, LIDAR_PRESETS
    from ..sim.materials import OUTCOMES

    models = sorted({w.depth.model for w in worlds})
    mats: dict[str, Any] = {}
    for w in worlds:
        lidar_band = LIDAR_PRESETS[w.lidar.preset].band
        depth_band = DEPTH_PRESETS[w.depth.preset].band
        variant = "paper" if w.depth.model == "paper" else ""
        for wall in w.walls:
            m = w.materials[wall.material]
            if not m.failure_surface or m.name in mats:
                continue
            theta = np.radians(_INCIDENCE_DEG)
            entry = {}
            for sensor, band, var in (("lidar", lidar_band, ""), ("depth", depth_band, variant)):
                p = m.band(band, var).probabilities(theta)
                entry[sensor] = {"band": band + (f"@{var}" if var and f"{band}@{var}" in
                                                 m.variants else ""),
                                 **{o: [round(float(x), 3) for x in p[:, k]]
                                    for k, o in enumerate(OUTCOMES)}}
            mats[m.name] = {"description": m.description, **entry}
    presets = []
    for w in worlds:
        d = DEPTH_PRESETS[w.depth.preset]
        label = (f"{w.name}: {w.depth.preset} ({d.width}x{d.height}, {w.depth.rate_hz:g} Hz "
                 f"recorded, band {d.band})")
        if label not in presets:
            presets.append(label)
    return {
        "model": ", ".join(models),
        "presets": presets,
        "meaning": "paper: the depth camera measures mirror and foil correctly (the paper's "
        "claim); literature: ghosts and holes on mirror and foil (librealsense reports); glass "
        "and acrylic are seen through at 850 nm in both",
        "incidence_deg": list(_INCIDENCE_DEG),
        "materials": mats,
    }


def run_experiment(
    config: ExperimentConfig,
    params: Params,
    jobs: int | None = None,
    bag_dir: Path | None = None,
    progress: Callable[[RunOutput], None] | None = None,
) -> ExperimentResult:
    """Plan, run and analyse (nothing written)."""
    tasks = plan(config, params, bag_dir)
    outputs = run_tasks(tasks, jobs, progress)
    return analyse(outputs, config, params)


# ------------------------------------------------------------------------------ writing


def write_outputs(result: ExperimentResult, out_dir: Path, jobs: int = 1) -> list[str]:
    """Write every output file into the (existing, empty) directory `out_dir`; the figures
    are rendered `jobs` processes at a time."""
    from ..params import dump_params
    from .analysis.outputs import arena_walls, write_figures
    from .analysis.report import render_report
    from .analysis.summary import write_json, write_pertile_csv

    out_dir = Path(out_dir)
    cfg = result.config
    world = load_sim_world(ARENA, cfg.conditions[0], cfg.duration_s)
    tm = tilemap_of(world)
    walls = {c: arena_walls(load_sim_world(ARENA, c, cfg.duration_s), tm)
             for c in cfg.conditions}
    corridor = None
    if len(result.corridor_table):
        corridor = (result.corridor_table, load_sim_world(CORRIDOR, CORRIDOR, None).start_stamp_ns)
    figures = write_figures(
        out_dir, result.stats, result.table, tm, walls, result.views, world.start_stamp_ns,
        (result.params.gate.pass_above, result.params.gate.reject_below),
        corridor=corridor, path_xy=np.asarray(world.path.waypoints), jobs=jobs,
    )
    det = [o.info["detection"] for o in result.outputs if "detection" in o.info]
    if det and result.summary.get("detection"):
        from .analysis.detection_report import write_figures as detection_figures

        figures = [*figures, *detection_figures(det, result.summary["detection"], out_dir)]
    if result.summary.get("sensitivity"):
        from .analysis.sensitivity import write_figure as sensitivity_figure

        figures = [*figures, sensitivity_figure(result.summary["sensitivity"], out_dir)]
    (out_dir / "params.yaml").write_text(dump_params(result.params), encoding="utf-8")
    result.table.write_csv(out_dir / "scans.csv")
    if len(result.corridor_table):
        result.corridor_table.write_csv(out_dir / "corridor_scans.csv")
    write_pertile_csv(result.stats, out_dir / "pertile.csv")
    write_json(result.summary, out_dir / "summary.json")
    (out_dir / "report.md").write_text(render_report(result.summary, figures), encoding="utf-8")
    return ["summary.json", "pertile.csv", "scans.csv", "report.md", "params.yaml", *figures]
