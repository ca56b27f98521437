"""Side-by-side profiles on the simulated paper arena (issue 8).

The deployment profile must separate the failure conditions from clean at least as well as the
paper profile where the paper's assumptions hold. :func:`compare_profiles_on_arena` simulates
each (condition, trial) once and scores the same scans with every profile, so differences come
from the profiles alone. Per profile and condition it reports:

- the SPEC 2.6 quantities: per-tile mean R_geo, the mean and Min over tiles, the failure-zone
  (T4..T8) mean, and the separation clean Min / condition Min (the paper's 3.8x for glass);
- AUC: the probability that a failure-zone scan of the condition scores a lower R_geo than a
  clean scan in the same tiles (ties count half). It does not depend on where a profile puts
  its numbers, so it compares profiles whose formulas differ;
- the gate: share of failure-zone scans not passed (detection), and of clean scans not passed
  (false alarms).

Usage (the experiment report can print ``result.to_markdown()``)::

    from sentinel_slam.profiles import compare_profiles_on_arena
    result = compare_profiles_on_arena(("paper", "deployment"), trials=3)
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import InputError
from ..params import Params, get_profile
from ..types import DepthFrame, GateState, Scan, VerdictKind

__all__ = ["ProfileComparison", "auc_lower", "compare_profiles_on_arena"]

CONDITIONS = ("clean", "glass", "mirror", "shining", "mixed")
FAILURE_ZONE = ("T4", "T5", "T6", "T7", "T8")


def auc_lower(failure: np.ndarray, clean: np.ndarray) -> float:
    """P(failure score < clean score) + 0.5 P(equal), over all pairs (Mann-Whitney)."""
    f = np.asarray(failure, dtype=np.float64)
    c = np.sort(np.asarray(clean, dtype=np.float64))
    if f.size == 0 or c.size == 0:
        return math.nan
    above = c.size - np.searchsorted(c, f, side="right")
    equal = np.searchsorted(c, f, side="right") - np.searchsorted(c, f, side="left")
    return float((above.sum() + 0.5 * equal.sum()) / (f.size * c.size))


def _score_run(args: tuple[str, int, int, float | None, tuple[Params, ...]]) -> dict[str, Any]:
    """Simulate one run and score its events with every profile (worker)."""
    from ..core import Engine
    from ..sim import builtin_world, simulate_run

    condition, trial, seed, duration_s, profiles = args
    world = builtin_world("arena", condition=condition)
    if duration_s is not None:
        world = world.with_duration(duration_s)
    run = simulate_run(world, trial=trial, seed=seed)
    tiles = np.array([world.tile_at(p.x, p.y) or "" for p in run.scan_poses])
    events = list(run.events())
    out: dict[str, Any] = {"condition": condition, "trial": trial, "tile": tiles, "scores": []}
    for params in profiles:
        eng = Engine(params, run.camera, run.extrinsic)
        r_geo, r, gate = [], [], []

        def keep(verdicts: list, r_geo=r_geo, r=r, gate=gate) -> None:
            for v in verdicts:
                if v.kind is VerdictKind.SCAN:
                    r_geo.append(v.r_geo)
                    r.append(v.r)
                    gate.append(v.gate is GateState.PASS)

        for _topic, stamp_ns, value in events:
            if isinstance(value, Scan):
                keep(eng.feed_scan(value))
            elif isinstance(value, DepthFrame):
                eng.advance(stamp_ns)
                eng.feed_depth(value)
            else:
                eng.advance(stamp_ns)
        out["scores"].append((np.array(r_geo), np.array(r), np.array(gate, dtype=bool)))
    return out


@dataclass
class ProfileComparison:
    """Per profile -> per condition -> metrics (see the module docstring)."""

    profiles: list[str]
    conditions: list[str]
    trials: int
    seed: int
    rows: dict[str, dict[str, dict[str, Any]]] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return {"profiles": self.profiles, "conditions": self.conditions,
                "trials": self.trials, "seed": self.seed, "results": self.rows}

    def to_markdown(self) -> str:
        """One table: a row per (condition, profile)."""

        def f(x: Any, nd: int = 2) -> str:
            return "n/a" if x is None or (isinstance(x, float) and not math.isfinite(x)) \
                else f"{x:.{nd}f}"

        lines = [
            f"Profiles side by side on the simulated arena ({self.trials} trial(s) per "
            f"condition, seed {self.seed}; the same scans scored by each profile).",
            "",
            "| condition | profile | mean R_geo | Min | T4-T8 mean | clean Min / Min | "
            "AUC vs clean (T4-T8) | T4-T8 not passed | clean not passed |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for c in self.conditions:
            for p in self.profiles:
                m = self.rows[p][c]
                lines.append(
                    f"| {c} | {p} | {f(m['mean'])} | {f(m['min'])} | {f(m['zone_mean'])} | "
                    f"{f(m['separation'])}x | {f(m['auc'], 3)} | "
                    f"{f(100 * m['zone_not_passed'], 1)}% | "
                    f"{f(100 * m['clean_not_passed'], 1)}% |"
                )
        return "\n".join(lines)


def _resolve(profiles: Sequence[str | Params]) -> tuple[list[str], list[Params]]:
    names, params = [], []
    for p in profiles:
        q = get_profile(p) if isinstance(p, str) else p
        label = q.profile_label
        if label in names:
            label = f"{label}#{len(names)}"
        names.append(label)
        params.append(q)
    return names, params


def compare_profiles_on_arena(
    profiles: Sequence[str | Params] = ("paper", "deployment"),
    *,
    trials: int = 3,
    seed: int = 0,
    conditions: Sequence[str] = CONDITIONS,
    duration_s: float | None = None,
    jobs: int | None = None,
) -> ProfileComparison:
    """Score the paper arena's runs with each profile; see the module docstring."""
    if trials < 1:
        raise InputError(f"trials must be at least 1, got {trials}")
    conditions = list(conditions)
    if "clean" not in conditions:
        raise InputError("the comparison needs the clean condition")
    names, params = _resolve(profiles)
    tasks = [(c, t, seed, duration_s, tuple(params)) for c in conditions for t in range(trials)]
    workers = min(len(tasks), jobs if jobs is not None else (os.cpu_count() or 1))
    if workers <= 1:
        runs = [_score_run(t) for t in tasks]
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            runs = list(pool.map(_score_run, tasks))
    result = ProfileComparison(names, conditions, trials, seed)
    for k, name in enumerate(names):
        per: dict[str, dict[str, Any]] = {}
        cols: dict[str, dict[str, np.ndarray]] = {}
        for c in conditions:
            sel = [r for r in runs if r["condition"] == c]
            tile = np.concatenate([r["tile"] for r in sel])
            r_geo = np.concatenate([r["scores"][k][0] for r in sel])
            passed = np.concatenate([r["scores"][k][2] for r in sel])
            cols[c] = {"tile": tile, "r_geo": r_geo, "passed": passed}
        clean = cols["clean"]
        clean_zone = clean["r_geo"][np.isin(clean["tile"], FAILURE_ZONE)]
        for c in conditions:
            d = cols[c]
            names_t = sorted({t for t in d["tile"] if t}, key=lambda s: int(s[1:]))
            tiles = {t: float(d["r_geo"][d["tile"] == t].mean()) for t in names_t}
            zone = np.isin(d["tile"], FAILURE_ZONE)
            per[c] = {
                "tiles": tiles,
                "mean": float(np.mean(list(tiles.values()))) if tiles else None,
                "min": min(tiles.values()) if tiles else None,
                "zone_mean": float(np.mean([v for t, v in tiles.items() if t in FAILURE_ZONE]))
                if any(t in FAILURE_ZONE for t in tiles) else None,
                "auc": auc_lower(d["r_geo"][zone], clean_zone) if c != "clean" else None,
                "zone_not_passed": float(np.mean(~d["passed"][zone])) if zone.any() else None,
                "clean_not_passed": float(np.mean(~clean["passed"])),
            }
        cmin = per["clean"]["min"]
        for c in conditions:
            m = per[c]["min"]
            per[c]["separation"] = cmin / m if cmin is not None and m else None
        result.rows[name] = per
    return result
