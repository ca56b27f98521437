"""What `sentinel experiment` runs: its configuration, one task per simulated run, the worlds
they run in and the parameter sets they are scored with (:mod:`.experiment` runs and analyses
them)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError
from ..params import Params, get_profile
from .analysis.scan_view import ScanView
from .analysis.table import TaggedTable
from .analysis.tiles import TileMap

__all__ = ["ARENA", "CONDITIONS", "CORRIDOR", "ExperimentConfig", "RunOutput", "RunTask",
           "check_config", "compare_params", "load_sim_world", "plan", "sweep_families",
           "tilemap_of"]


CONDITIONS: tuple[str, ...] = ("clean", "glass", "mirror", "shining", "mixed")
ARENA = "arena"
CORRIDOR = "corridor"


@dataclass(frozen=True)
class ExperimentConfig:
    """What to run. `duration_s` None = the world's own (60 s for the arena)."""

    conditions: tuple[str, ...] = CONDITIONS
    trials: int = 10
    seed: int = 0
    duration_s: float | None = None
    corridor_trials: int = 1
    bags: bool = False
    depth_preset: str | None = None  # None = the world's own
    depth_model: str | None = None   # paper | literature; None = the world's own
    # Profiles whose R_geo is also computed on the same simulated scans and shown side
    # by side in the report (those equal to the experiment's own parameters are skipped).
    compare_profiles: tuple[str, ...] = ("paper", "deployment")
    detection: bool = True  # in-scan detection scores per arena run (a second engine)
    # The detectors cost about as much CPU as the simulation itself (the map check's ray cast),
    # so by default they are evaluated on the first 3 trials of each condition (1,800 scans per
    # condition), which keeps the full experiment inside its one-minute budget. None = all.
    detection_trials: int | None = 3
    # The map-less detectors (evidence grid, mirror symmetry, flicker) on the same detection
    # trials, against the same labels, beside the map-aware mask. On by default: with their
    # compiled kernels the whole experiment stays inside its one-minute budget on two cores.
    mapless: bool = True
    # Sensitivity of the results to alpha, the variance limit, beta and the gate thresholds:
    # one vectorised pass over the verdicts (about a second), plus real building recordings
    # (a folder of bags, LiDAR-only) for the false-alarm share when given.
    sensitivity: bool = True
    real_data: str | None = None

    def as_dict(self) -> dict[str, Any]:
        return {
            "conditions": list(self.conditions),
            "trials": self.trials,
            "seed": self.seed,
            "duration_s": self.duration_s,
            "corridor_trials": self.corridor_trials,
            "bags": self.bags,
            "depth_preset": self.depth_preset,
            "depth_model": self.depth_model,
            "compare_profiles": list(self.compare_profiles),
            "detection": self.detection,
            "detection_trials": self.detection_trials,
            "mapless": self.mapless,
            "sensitivity": self.sensitivity,
            "real_data": None if self.real_data is None else Path(self.real_data).name,
        }


@dataclass(frozen=True)
class RunTask:
    """One simulated run to score."""

    world: str
    condition: str
    trial: int
    seed: int
    duration_s: float | None
    params: Params
    want_view: bool = False
    bag_path: str | None = None
    depth_preset: str | None = None
    depth_model: str | None = None
    compare: tuple[Params, ...] = ()  # other profiles: R_geo of the same scans (arena runs)
    detection: bool = False  # also run the in-scan detectors (analysis.detection)
    mapless: bool = False  # also run the map-less detectors (analysis.mapless)
    sweep: tuple[Params, ...] = ()  # families of the sensitivity sweep (their per-row inputs)

    @property
    def label(self) -> str:
        return f"{self.world}/{self.condition}/{self.trial}"


@dataclass(frozen=True, eq=False)
class RunOutput:
    """What a worker sends back: the run's verdict table and a few facts about it."""

    task: RunTask
    table: TaggedTable
    view: ScanView | None
    info: dict[str, Any] = field(default_factory=dict)
    # R_geo of each scan row of `table` (in order) under each of `task.compare`
    compare_r_geo: tuple[np.ndarray, ...] = ()


# ------------------------------------------------------------------------------ planning


def check_config(config: ExperimentConfig) -> None:
    from ..sim import builtin_world

    if not config.conditions:
        raise InputError("no condition given")
    world = builtin_world(ARENA)
    known = tuple(world.conditions)
    for c in config.conditions:
        if c not in known:
            raise InputError(f"unknown condition '{c}' (known: {', '.join(known)})")
    if len(set(config.conditions)) != len(config.conditions):
        raise InputError("a condition is listed twice")
    if config.depth_preset is not None:
        from ..sim import DEPTH_PRESETS

        if config.depth_preset not in DEPTH_PRESETS:
            raise InputError(f"unknown depth preset '{config.depth_preset}' "
                             f"(known: {', '.join(sorted(DEPTH_PRESETS))})")
    if config.depth_model not in (None, "paper", "literature"):
        raise InputError(f"--depth-model must be paper or literature, got "
                         f"'{config.depth_model}'")
    if config.trials < 1:
        raise InputError(f"--trials must be at least 1, got {config.trials}")
    if config.corridor_trials < 0:
        raise InputError(f"--corridor-trials must be >= 0, got {config.corridor_trials}")
    for name in config.compare_profiles:
        get_profile(name)  # an unknown name is a ParameterError naming the known ones
    if config.detection_trials is not None and config.detection_trials < 1:
        raise InputError(
            f"--detection-trials must be >= 0 (0 = all trials), got {config.detection_trials}"
        )
    if config.real_data is not None and not Path(config.real_data).exists():
        raise InputError(f"real-data folder not found: {config.real_data}")
    if config.duration_s is not None and not (
        math.isfinite(config.duration_s) and config.duration_s > 0
    ):
        raise InputError(f"--duration must be > 0 s, got {config.duration_s}")


def plan(config: ExperimentConfig, params: Params, bag_dir: Path | None = None) -> list[RunTask]:
    """The runs of the experiment, in output order. Raises InputError on a bad config."""
    check_config(config)
    compare = compare_params(config, params)
    sweep = sweep_families(params) if config.sensitivity else ()
    tasks = []
    for cond in config.conditions:
        for trial in range(config.trials):
            bag = None if bag_dir is None else str(bag_dir / f"{ARENA}_{cond}_{trial:02d}")
            detect = config.detection_trials is None or trial < config.detection_trials
            tasks.append(RunTask(ARENA, cond, trial, config.seed, config.duration_s, params,
                                 want_view=trial == 0, bag_path=bag,
                                 depth_preset=config.depth_preset,
                                 depth_model=config.depth_model, compare=compare,
                                 detection=config.detection and detect,
                                 mapless=config.mapless and detect, sweep=sweep))
    for trial in range(config.corridor_trials):
        bag = None if bag_dir is None else str(bag_dir / f"{CORRIDOR}_{trial:02d}")
        tasks.append(RunTask(CORRIDOR, CORRIDOR, trial, config.seed, config.duration_s, params,
                             bag_path=bag, depth_preset=config.depth_preset,
                             depth_model=config.depth_model))
    return tasks


def sweep_families(params: Params) -> tuple[Params, ...]:
    """The profiles the sensitivity sweep varies: the experiment's own and the shipped ones
    (paper, deployment), each once; a profile with an online baseline or a validity floor is
    left out, since its R_geo is not closed-form in one scan's statistics."""
    from .analysis.sensitivity import FAMILIES

    out: list[Params] = []
    for q in (params, *(get_profile(n) for n in FAMILIES)):
        closed_form = not q.adaptation.enabled and q.geometric.validity_floor == 1.0
        if closed_form and q not in out:
            out.append(q)
    return tuple(out)


def compare_params(config: ExperimentConfig, params: Params) -> tuple[Params, ...]:
    """The profiles of `config.compare_profiles` that differ from `params` (and each other)."""
    out: list[Params] = []
    for name in config.compare_profiles:
        q = get_profile(name)
        if q != params and q not in out:
            out.append(q)
    return tuple(out)


# ------------------------------------------------------------------------------ one run


def load_sim_world(name: str, condition: str, duration_s: float | None,
                   depth_preset: str | None = None, depth_model: str | None = None):
    """A built-in world with `condition` applied. `duration_s` shortens arena runs only: the
    corridor scenario keeps its own timeline (normal, acrylic, recovery phases);
    `depth_preset` / `depth_model` replace the world's depth camera preset / material model."""
    from ..sim import builtin_world

    world = builtin_world(name, condition=None if name == CORRIDOR else condition)
    if duration_s is not None and name != CORRIDOR:
        world = world.with_duration(duration_s)
    if depth_preset is not None or depth_model is not None:
        world = world.with_sensors(depth_preset=depth_preset, depth_model=depth_model)
    return world


def tilemap_of(world) -> TileMap:
    """The world's tiles as a TileMap (same half-open edge rule as `World.tile_at`)."""
    return TileMap(tuple(t.name for t in world.tiles), tuple(t.polygon for t in world.tiles))
