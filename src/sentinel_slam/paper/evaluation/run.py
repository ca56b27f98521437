"""The downstream evaluation: does gating protect localisation and the map?

    reference = build_reference(world, seed, duration)      # clean map, built once
    tasks     = plan(config, params)                        # one task per (condition, trial)
    runs      = run_tasks(tasks, reference, jobs)           # simulate, gate, localise, map
    result    = EvaluationResult(config, params, reference, runs)
    summary   = summarise(result)                           # per condition x stream tables
    write_outputs(result, out_dir)                          # summary.json, CSVs, report, figures

Each run is simulated once and fed to every stream; a stream whose input is bit-identical to an
earlier one (the gated stream when the gate passed every scan) reuses that stream's results,
since localisation and mapping are deterministic in their input. Results depend only on the
task, never on `jobs`.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ...errors import InputError
from ...params import Params
from ...types import GateState
from .localise import Localisation, LocaliserConfig, ScanToMapLocaliser, odometry_only
from .occupancy import (
    GridSpec,
    MapCounts,
    MapQuality,
    build_counts,
    dilate,
    map_quality,
    rasterise_segments,
)
from .poses import planar_mount, relative, sample_track
from .reference import ReferenceMap, build_reference
from .streams import STREAMS, StreamContext, resolve_streams
from .trajectory import TrajectoryErrors, trajectory_errors

__all__ = [
    "CONDITIONS",
    "EvaluationConfig",
    "EvaluationResult",
    "EvaluationTask",
    "RunEvaluation",
    "StreamResult",
    "evaluate_run",
    "evaluate_simulated",
    "plan",
    "run_evaluation",
    "run_tasks",
]

CONDITIONS: tuple[str, ...] = ("clean", "glass", "mirror", "shining", "mixed")


@dataclass(frozen=True)
class EvaluationConfig:
    """What to evaluate. `duration_s` None = the world's own (60 s for the arena)."""

    conditions: tuple[str, ...] = CONDITIONS
    trials: int = 3
    seed: int = 0
    duration_s: float | None = None
    streams: tuple[str, ...] = ()          # () = the default stream set
    world: str = "arena"
    localiser: LocaliserConfig = field(default_factory=LocaliserConfig)
    grid_resolution_m: float = 0.05
    tol_cells: int = 1
    rpe_delta_frames: int = 10
    map_trials: int = 1                    # runs per condition whose grids are kept (figures)

    def stream_names(self) -> tuple[str, ...]:
        return resolve_streams(self.streams or None)

    def as_dict(self) -> dict[str, Any]:
        return {
            "world": self.world, "conditions": list(self.conditions), "trials": self.trials,
            "seed": self.seed, "duration_s": self.duration_s,
            "streams": list(self.stream_names()),
            "localiser": dict(self.localiser.__dict__),
            "grid_resolution_m": self.grid_resolution_m, "tol_cells": self.tol_cells,
            "rpe_delta_frames": self.rpe_delta_frames,
        }


@dataclass(frozen=True)
class EvaluationTask:
    condition: str
    trial: int
    config: EvaluationConfig
    params: Params

    @property
    def label(self) -> str:
        return f"{self.config.world}/{self.condition}/{self.trial}"


@dataclass(frozen=True, eq=False)
class StreamResult:
    """One stream of one run: localisation, its errors, its map (grids kept for some runs)."""

    name: str
    localisation: Localisation
    errors: TrajectoryErrors
    quality: MapQuality | None         # None: nothing was mapped (odometry only)
    counts: MapCounts | None           # kept only for the first `map_trials` runs
    same_as: str | None                # an earlier stream with bit-identical input
    scans_in: int                      # scans with something published
    scans_changed: int                 # scans whose ranges differ from /scan


@dataclass(frozen=True, eq=False)
class RunEvaluation:
    task: EvaluationTask
    stamps_ns: np.ndarray
    truth: np.ndarray                  # (N, 3) ground-truth base poses at the scan stamps
    tiles: np.ndarray                  # (N,) tile of each scan ("" outside)
    gate: dict[str, int]               # gate states over the run's scan verdicts
    streams: dict[str, StreamResult]
    grid: GridSpec
    truth_map: np.ndarray
    info: dict[str, Any] = field(default_factory=dict)


# ------------------------------------------------------------------------------ planning


def check_config(config: EvaluationConfig) -> None:
    """Raise InputError naming the first bad setting."""
    from ...sim import BUILTIN_WORLDS, builtin_world

    if config.world not in BUILTIN_WORLDS:
        raise InputError(f"unknown world '{config.world}' (known: {', '.join(BUILTIN_WORLDS)})")
    if not config.conditions:
        raise InputError("no condition given")
    known = tuple(builtin_world(config.world).conditions)
    for c in config.conditions:
        if c not in known:
            raise InputError(f"unknown condition '{c}' (known: {', '.join(known)})")
    if "clean" not in known:
        raise InputError(f"world '{config.world}' has no clean condition for the reference map")
    if len(set(config.conditions)) != len(config.conditions):
        raise InputError("a condition is listed twice")
    if config.trials < 1:
        raise InputError(f"--trials must be at least 1, got {config.trials}")
    if config.seed < 0:
        raise InputError(f"--seed must be >= 0, got {config.seed}")
    if config.duration_s is not None and not (
        math.isfinite(config.duration_s) and config.duration_s > 0
    ):
        raise InputError(f"--duration must be > 0 s, got {config.duration_s}")
    config.stream_names()


def plan(config: EvaluationConfig, params: Params) -> list[EvaluationTask]:
    check_config(config)
    return [EvaluationTask(c, t, config, params)
            for c in config.conditions for t in range(config.trials)]


# ------------------------------------------------------------------------------ one run


def load_world(config: EvaluationConfig, condition: str):
    from ...sim import builtin_world

    world = builtin_world(config.world, condition=condition)
    if config.duration_s is not None:
        world = world.with_duration(config.duration_s)
    return world


def truth_map(world, reference: ReferenceMap, grid: GridSpec | None, resolution_m: float
              ) -> tuple[GridSpec, np.ndarray]:
    """The ground-truth occupancy of `world`: its walls rasterised, where the clean reference
    run saw them (within a cell of a reference point; a wall the path never faces, or the part
    of it hidden behind the obstacle, is nothing a map could lose)."""
    seen = set(reference.observed_walls)
    segs = np.array([(*w.p0, *w.p1) for w in world.walls if w.name in seen], dtype=np.float64)
    if segs.size == 0:
        raise InputError(f"the clean run of '{world.name}' sees no wall")
    grid = grid or GridSpec.around(segs, resolution_m)
    walls = rasterise_segments(grid, segs)
    pts = reference.points_xy
    idx = grid.flat_index(pts[:, 0], pts[:, 1])
    seen_cells = np.zeros(grid.nx * grid.ny, dtype=bool)
    seen_cells[idx[idx >= 0]] = True
    return grid, walls & dilate(seen_cells.reshape(grid.shape), 1)


def _laser_mount(run) -> np.ndarray:
    frame = run.scans[0].frame if run.scans else run.lidar.frame
    for t in run.tf_static:
        if t.source == frame:
            return planar_mount(t)
    raise InputError(f"no static transform to the laser frame '{frame}'")


def _same_input(a: list | None, b: list | None) -> bool:
    if a is None or b is None:
        return a is b
    if len(a) != len(b):
        return False
    for x, y in zip(a, b, strict=True):
        if x is y:
            continue
        if x is None or y is None or not np.array_equal(x, y):
            return False
    return True


def evaluate_run(task: EvaluationTask, reference: ReferenceMap,
                 keep_maps: bool | None = None) -> RunEvaluation:
    """Simulate one run and put every stream through localisation and mapping."""
    from ...sim import simulate_run

    t0 = time.perf_counter()
    world = load_world(task.config, task.condition)
    run = simulate_run(world, trial=task.trial, seed=task.config.seed)
    t_sim = time.perf_counter() - t0
    out = evaluate_simulated(task, run, reference, keep_maps)
    out.info["sim_s"] = t_sim
    out.info["total_s"] += t_sim
    return out


def evaluate_simulated(task: EvaluationTask, run, reference: ReferenceMap,
                       keep_maps: bool | None = None) -> RunEvaluation:
    """Put every stream of an already simulated run (possibly edited, e.g. with planted
    faults in its scans) through localisation and mapping."""
    from ..experiment import tilemap_of

    cfg = task.config
    t0 = time.perf_counter()
    world = run.world
    if len(run.scans) < 2:
        raise InputError(f"{task.label}: fewer than 2 scans (duration too short)")
    ctx = StreamContext(run, task.params)
    stamps = np.array([s.stamp_ns for s in run.scans], dtype=np.int64)
    sweep_ns = np.array([round((s.scan_time or 0.0) * 1e9) for s in run.scans], dtype=np.int64)
    ekf = run.odometry_filtered
    odom0 = sample_track(ekf.stamp_ns, ekf.x, ekf.y, ekf.yaw, stamps)
    odom1 = sample_track(ekf.stamp_ns, ekf.x, ekf.y, ekf.yaw, stamps + sweep_ns)
    sweeps = relative(odom0, odom1)
    truth = np.array([(p.x, p.y, p.yaw) for p in run.scan_poses], dtype=np.float64)
    mount = _laser_mount(run)
    grid, tmap = truth_map(world, reference, None, cfg.grid_resolution_m)
    localiser = ScanToMapLocaliser(reference, cfg.localiser)
    verdicts = ctx.verdicts()
    gate = {s.value: 0 for s in GateState}
    for v in verdicts:
        gate[v.gate.value] += 1
    keep = (task.trial < cfg.map_trials) if keep_maps is None else keep_maps

    results: dict[str, StreamResult] = {}
    inputs: dict[str, list | None] = {}
    t_loc = t_map = 0.0
    for name in cfg.stream_names():
        ranges = STREAMS[name].build(ctx)
        same = next((k for k, v in inputs.items() if _same_input(v, ranges)), None)
        inputs[name] = ranges
        if same is not None:
            prev = results[same]
            results[name] = StreamResult(name, prev.localisation, prev.errors, prev.quality,
                                         prev.counts, same, prev.scans_in, prev.scans_changed)
            continue
        ta = time.perf_counter()
        if ranges is None:
            loc = odometry_only(stamps, odom0, truth[0])
            counts = None
            scans_in = changed = 0
        else:
            if len(ranges) != len(run.scans):
                raise RuntimeError(f"stream {name} gave {len(ranges)} entries for "
                                   f"{len(run.scans)} scans")
            loc = localiser.run(run.scans, ranges, odom0, odom1, mount, truth[0])
            tb = time.perf_counter()
            t_loc += tb - ta
            counts = build_counts(grid, run.scans, ranges, loc.poses, sweeps, mount)
            t_map += time.perf_counter() - tb
            scans_in = sum(r is not None for r in ranges)
            changed = sum(r is None or (r is not s.ranges and not np.array_equal(r, s.ranges))
                          for r, s in zip(ranges, run.scans, strict=True))
        errors = trajectory_errors(stamps, loc.poses, truth, cfg.rpe_delta_frames)
        quality = None if counts is None else map_quality(counts.occupied(), tmap, cfg.tol_cells)
        results[name] = StreamResult(name, loc, errors, quality, counts if keep else None,
                                     None, scans_in, changed)
    tiles = tilemap_of(world).assign(truth[:, 0], truth[:, 1])
    info = {"n_scans": len(run.scans), "sim_s": 0.0, "localise_s": t_loc, "map_s": t_map,
            "total_s": time.perf_counter() - t0}
    return RunEvaluation(task, stamps, truth, tiles, gate, results, grid, tmap, info)


# ------------------------------------------------------------------------------ many runs


def _cpu_count() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def run_tasks(
    tasks: Sequence[EvaluationTask],
    reference: ReferenceMap,
    jobs: int | None = None,
    progress: Callable[[RunEvaluation], None] | None = None,
) -> list[RunEvaluation]:
    """Evaluate every task, `jobs` processes at a time (None = all cores); task order kept.

    Streams are looked up by name in the worker's registry: a stream registered at run time
    reaches workers only where processes fork (Linux); use jobs=1 otherwise.
    """
    jobs = _cpu_count() if jobs is None else int(jobs)
    if jobs < 1:
        raise InputError(f"--jobs must be at least 1, got {jobs}")
    out: list[RunEvaluation | None] = [None] * len(tasks)
    if jobs == 1 or len(tasks) <= 1:
        for i, t in enumerate(tasks):
            out[i] = evaluate_run(t, reference)
            if progress:
                progress(out[i])
        return out  # type: ignore[return-value]
    with ProcessPoolExecutor(max_workers=min(jobs, len(tasks))) as pool:
        futures = {pool.submit(evaluate_run, t, reference): i for i, t in enumerate(tasks)}
        for fut in as_completed(futures):
            i = futures[fut]
            out[i] = fut.result()
            if progress:
                progress(out[i])
    return out  # type: ignore[return-value]


@dataclass(frozen=True, eq=False)
class EvaluationResult:
    config: EvaluationConfig
    params: Params
    reference: ReferenceMap
    runs: list[RunEvaluation]


def run_evaluation(
    config: EvaluationConfig,
    params: Params,
    jobs: int | None = None,
    progress: Callable[[RunEvaluation], None] | None = None,
) -> EvaluationResult:
    """Build the reference map, evaluate every run (nothing written)."""
    tasks = plan(config, params)
    reference = build_reference(config.world, config.seed, config.duration_s)
    runs = run_tasks(tasks, reference, jobs, progress)
    return EvaluationResult(config, params, reference, runs)
