"""Side-by-side profiles on the simulated paper arena.

The deployment profile must separate the failure conditions from clean at least as well as the
paper profile where the paper's assumptions hold. :func:`compare_profiles_on_arena` simulates
each (condition, trial) once and scores the same scans with every profile, so differences come
from the profiles alone. Per profile and condition it reports:

- the paper's evaluation quantities: per-tile mean R_geo, the mean and Min over tiles, the
  failure-zone (T4..T8) mean, and the separation clean Min / condition Min (paper: 3.8x, glass);
- AUC: the probability that a failure-zone scan of the condition scores a lower R_geo than a
  clean scan in the same tiles (ties count half). It does not depend on where a profile puts
  its numbers, so it compares profiles whose formulas differ;
- the gate: share of failure-zone scans not passed (detection), and of clean scans not passed
  (false alarms).

Usage (the experiment report can print ``result.to_markdown()``)::

    from sentinel_slam.paper.profiles import compare_profiles_on_arena
    result = compare_profiles_on_arena(("paper", "deployment"), trials=3)
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ...errors import InputError
from ...params import Params, get_profile
from ...types import GateState, VerdictKind

__all__ = ["ProfileComparison", "auc_lower", "compare_profiles_on_arena", "profile_labels",
           "render_side_by_side", "separation_metrics"]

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
    from ...sim import builtin_world, simulate_run

    condition, trial, seed, duration_s, profiles = args
    world = builtin_world("arena", condition=condition)
    if duration_s is not None:
        world = world.with_duration(duration_s)
    run = simulate_run(world, trial=trial, seed=seed)
    tiles = np.array([world.tile_at(p.x, p.y) or "" for p in run.scan_poses])
    out: dict[str, Any] = {"condition": condition, "trial": trial, "tile": tiles, "scores": []}
    for params in profiles:
        scans = [v for v in run.drive(params) if v.kind is VerdictKind.SCAN]
        r_geo = [v.r_geo for v in scans]
        r = [v.r for v in scans]
        gate = [v.gate is GateState.PASS for v in scans]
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


def profile_labels(profiles: Sequence[Params]) -> list[str]:
    """`profile_label` of each, made unique (``paper#1`` for a second, different paper)."""
    names: list[str] = []
    for q in profiles:
        label = q.profile_label
        if label in names:
            label = f"{label}#{len(names)}"
        names.append(label)
    return names


def _resolve(profiles: Sequence[str | Params]) -> tuple[list[str], list[Params]]:
    params = [get_profile(p) if isinstance(p, str) else p for p in profiles]
    return profile_labels(params), params


def render_side_by_side(doc: Mapping[str, Any] | None) -> list[str]:
    """Markdown lines of the experiment report's profile section (`doc` from
    :func:`sentinel_slam.paper.experiment.profiles_side_by_side`; nothing when None)."""
    if not doc:
        return []
    labels: list[str] = list(doc["profiles"])
    res = doc["results"]
    failures = [c for c in doc["conditions"] if c != "clean"]
    zone = doc.get("failure_zone") or list(FAILURE_ZONE)
    zone_txt = f"{zone[0]}–{zone[-1]}" if zone else "failure zone"

    def f(x: Any, nd: int) -> str:
        return "n/a" if x is None else f"{x:.{nd}f}"

    lines = [
        "## Profiles side by side", "",
        f"The same simulated scans scored by each profile (`{doc['main']}` is this report's; the "
        "others' R_geo is one more vectorised pass over the recorded scans, nothing "
        "re-simulated). Separation measures: the paper's clean Min / condition Min over the "
        f"per-tile means (higher = the condition's worst tile sits further below clean's), "
        f"and AUC = P(a {zone_txt} scan of the condition scores a lower R_geo than a "
        f"{zone_txt} scan of clean; ties count half): rank-based, so it compares profiles "
        "whose formulas put their numbers in different places (1 = perfectly ordered, "
        "0.5 = no separation).", "",
        "| condition | profile | mean R_geo | Min | " + zone_txt + " mean | clean Min / Min | "
        "AUC vs clean |",
        "|---|---|---|---|---|---|---|",
    ]
    for c in doc["conditions"]:
        for label in labels:
            m = res[label][c]
            lines.append(
                f"| {c} | {label} | {f(m['mean'], 3)} | {f(m['min'], 3)} | "
                f"{f(m['zone_mean'], 3)} | {f(m['separation'], 3)}× | "
                f"{'–' if c == 'clean' else f(m['auc'], 3)} |"
            )
    lines.append("")
    ref = "paper" if "paper" in labels else labels[0]
    for label in labels:
        if label == ref or not failures:
            continue
        parts = []
        for key, name in (("auc", "AUC"), ("separation", "clean Min / Min")):
            worse = [c for c in failures if _lower(res[label][c][key], res[ref][c][key])]
            verdict = (f"at least as high as `{ref}`'s in all {len(failures)} failure "
                       "conditions" if not worse else
                       f"at least as high in {len(failures) - len(worse)} of {len(failures)}, "
                       "lower on " + ", ".join(
                           f"{c} ({f(res[label][c][key], 3)} vs {f(res[ref][c][key], 3)})"
                           for c in worse))
            parts.append(f"{name} {verdict}")
        lines += [f"`{label}` against `{ref}`: " + "; ".join(parts) + ".", ""]
    return lines


def _lower(a: float | None, b: float | None) -> bool:
    """True when `a` is measurably below `b` (at the three decimals the table shows)."""
    if a is None or b is None:
        return a is None and b is not None
    return round(a, 3) < round(b, 3)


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
        cols: dict[str, dict[str, np.ndarray]] = {}
        for c in conditions:
            sel = [r for r in runs if r["condition"] == c]
            cols[c] = {
                "tile": np.concatenate([r["tile"] for r in sel]),
                "r_geo": np.concatenate([r["scores"][k][0] for r in sel]),
                "passed": np.concatenate([r["scores"][k][2] for r in sel]),
            }
        result.rows[name] = separation_metrics(cols)
    return result


def separation_metrics(
    cols: Mapping[str, Mapping[str, np.ndarray]], failure_zone: Sequence[str] = FAILURE_ZONE
) -> dict[str, dict[str, Any]]:
    """Per condition, from per-scan columns ``tile`` (tile name, "" outside) and ``r_geo``
    (optional ``passed``: the gate passed the scan): tile means, mean, Min, failure-zone mean,
    AUC against clean's failure-zone scans, separation clean Min / Min and, with ``passed``,
    the shares not passed. `cols` must hold "clean"."""
    if "clean" not in cols:
        raise InputError("the comparison needs the clean condition")
    zone_tiles = list(failure_zone)
    clean = cols["clean"]
    clean_zone = clean["r_geo"][np.isin(clean["tile"], zone_tiles)]
    per: dict[str, dict[str, Any]] = {}
    for c, d in cols.items():
        names_t = sorted({str(t) for t in d["tile"] if t}, key=_tile_key)
        tiles = {t: float(d["r_geo"][d["tile"] == t].mean()) for t in names_t}
        zone = np.isin(d["tile"], zone_tiles)
        m: dict[str, Any] = {
            "tiles": tiles,
            "mean": float(np.mean(list(tiles.values()))) if tiles else None,
            "min": min(tiles.values()) if tiles else None,
            "zone_mean": float(np.mean([v for t, v in tiles.items() if t in zone_tiles]))
            if any(t in zone_tiles for t in tiles) else None,
            "auc": auc_lower(d["r_geo"][zone], clean_zone) if c != "clean" else None,
        }
        if "passed" in d and "passed" in clean:
            m["zone_not_passed"] = float(np.mean(~d["passed"][zone])) if zone.any() else None
            m["clean_not_passed"] = float(np.mean(~clean["passed"]))
        per[c] = m
    cmin = per["clean"]["min"]
    for m in per.values():
        m["separation"] = cmin / m["min"] if cmin is not None and m["min"] else None
    return per


def _tile_key(name: str) -> tuple[int, str]:
    digits = "".join(ch for ch in name if ch.isdigit())
    return (int(digits) if digits else 0, name)
