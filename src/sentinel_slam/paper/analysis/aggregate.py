"""Per-tile and per-condition numbers of the paper's evaluation, and its reference table.

Definitions (the paper's evaluation quantities):
- per-tile R_geo = mean of R_geo over the *scans* in the tile, over all trials of a condition
  (watchdog ticks are not scans: they are counted per tile as `n_watchdog` but not averaged);
- R-bar = mean of the tile values, Min = the smallest, failure-zone mean = mean over T4..T8;
  computed over the tiles that received at least one scan (`n_tiles` says how many);
- state: pass R_geo > 0.90, noise 0.55 <= R_geo <= 0.90, reject R_geo < 0.55, applied to the
  unrounded tile mean (the paper's own states are derived from its two-decimal table);
- separation = clean Min / glass Min (paper 0.91 / 0.24 = 3.8x).

Besides the paper's R_geo, each tile also gets the mean R_cross and R and the share of its scans
the gate passed, degraded and rejected.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .table import TaggedTable
from .tiles import FAILURE_ZONE, PAPER_TILES

__all__ = [
    "NOISE_BELOW",
    "PAPER_CORRIDOR",
    "PAPER_SEPARATION",
    "PAPER_TABLE",
    "PASS_ABOVE",
    "REJECT_BELOW",
    "STATES",
    "ConditionStats",
    "TileStats",
    "condition_stats",
    "distribution",
    "phase_summary",
    "separation",
    "state_of",
    "zone_distributions",
]

PASS_ABOVE = 0.90
NOISE_BELOW = PASS_ABOVE
REJECT_BELOW = 0.55
STATES: tuple[str, ...] = ("pass", "noise", "reject")
GATE_STATES: tuple[str, ...] = ("pass", "degraded", "reject")

# The paper's per-tile R_geo (its Table IV), means and minima as printed.
_PAPER_ROWS = {
    "clean": ((0.97, 0.97, 0.95, 0.96, 0.95, 0.96, 0.96, 0.91, 0.93, 0.95), 0.951, 0.91),
    "glass": ((0.95, 0.94, 0.94, 0.34, 0.24, 0.26, 0.28, 0.27, 0.89, 0.92), 0.651, 0.24),
    "mirror": ((0.97, 0.96, 0.94, 0.75, 0.74, 0.72, 0.72, 0.91, 0.94, 0.93), 0.857, 0.72),
    "shining": ((0.95, 0.93, 0.92, 0.72, 0.67, 0.66, 0.58, 0.85, 0.92, 0.95), 0.823, 0.58),
    "mixed": ((0.94, 0.94, 0.93, 0.74, 0.65, 0.65, 0.68, 0.73, 0.91, 0.93), 0.809, 0.65),
}
PAPER_TABLE: dict[str, dict[str, Any]] = {
    cond: {"tiles": dict(zip(PAPER_TILES, vals, strict=True)), "mean": mean, "min": mn}
    for cond, (vals, mean, mn) in _PAPER_ROWS.items()
}
PAPER_SEPARATION = 3.8
# The paper's corridor validation (its Table III): (low, high) per phase.
PAPER_CORRIDOR: dict[str, dict[str, tuple[float, float]]] = {
    "normal": {"r_geo": (0.82, 0.82), "r_cross": (1.00, 1.00), "r": (0.91, 0.91)},
    "acrylic": {"r_geo": (0.28, 0.35), "r_cross": (0.25, 0.67), "r": (0.34, 0.45)},
    "recovery": {"r_geo": (0.82, 0.82), "r_cross": (1.00, 1.00), "r": (0.91, 0.91)},
}


def state_of(r_geo: float | None) -> str | None:
    """Analysis state of a tile value (the paper's evaluation bands); None without scans."""
    if r_geo is None or not math.isfinite(r_geo):
        return None
    if r_geo > PASS_ABOVE:
        return "pass"
    if r_geo >= REJECT_BELOW:
        return "noise"
    return "reject"


def _mean(a: np.ndarray) -> float | None:
    a = a[np.isfinite(a)]
    return float(a.mean()) if a.size else None


@dataclass(frozen=True)
class TileStats:
    """One (condition, tile) cell. Scores are None for a tile without scans."""

    tile: str
    n_scans: int
    n_watchdog: int
    r_geo: float | None
    r_cross: float | None
    r: float | None
    gate_share: dict[str, float | None]
    fail_share: float | None = None
    fail_lost: float | None = None
    r_geo_loss: float | None = None
    r_geo_floor: float | None = None
    r_geo_sector: float | None = None

    @property
    def state(self) -> str | None:
        return state_of(self.r_geo)

    def as_dict(self) -> dict[str, Any]:
        return {
            "r_geo": self.r_geo,
            "r_cross": self.r_cross,
            "r": self.r,
            "n_scans": self.n_scans,
            "n_watchdog": self.n_watchdog,
            "state": self.state,
            "gate": dict(self.gate_share),
            "reachability": {
                "fail_share": self.fail_share,
                "fail_lost": self.fail_lost,
                "r_geo_if_failure_beams_lost": self.r_geo_loss,
                "r_geo_floor": self.r_geo_floor,
                "r_geo_worst_sector": self.r_geo_sector,
            },
        }


@dataclass(frozen=True)
class ConditionStats:
    """All tiles of one condition plus the aggregates (mean, Min, failure-zone mean)."""

    condition: str
    tiles: dict[str, TileStats]
    failure_zone: tuple[str, ...] = FAILURE_ZONE
    trials: tuple[int, ...] = ()
    n_unassigned: int = 0
    extra: dict[str, Any] = field(default_factory=dict)

    def values(self) -> dict[str, float]:
        """Tile -> R_geo for tiles with scans, in tile order."""
        return {n: t.r_geo for n, t in self.tiles.items() if t.r_geo is not None}

    @property
    def mean(self) -> float | None:
        v = list(self.values().values())
        return float(np.mean(v)) if v else None

    @property
    def min(self) -> float | None:
        v = list(self.values().values())
        return float(min(v)) if v else None

    @property
    def min_tile(self) -> str | None:
        v = self.values()
        return min(v, key=lambda n: v[n]) if v else None

    @property
    def failure_zone_mean(self) -> float | None:
        v = [val for n, val in self.values().items() if n in self.failure_zone]
        return float(np.mean(v)) if v else None

    def states(self) -> dict[str, list[str]]:
        """State -> tiles in that state (tiles without scans are in none)."""
        out: dict[str, list[str]] = {s: [] for s in STATES}
        for n, t in self.tiles.items():
            if t.state is not None:
                out[t.state].append(n)
        return out

    @property
    def n_scans(self) -> int:
        return sum(t.n_scans for t in self.tiles.values())

    def as_dict(self) -> dict[str, Any]:
        vals = self.values()
        return {
            "tiles": {n: vals.get(n) for n in self.tiles},
            "mean": self.mean,
            "min": self.min,
            "min_tile": self.min_tile,
            "failure_zone_mean": self.failure_zone_mean,
            "states": self.states(),
            "n_tiles": len(vals),
            "n_scans": self.n_scans,
            "n_watchdog": sum(t.n_watchdog for t in self.tiles.values()),
            "n_unassigned": self.n_unassigned,
            "trials": list(self.trials),
            "pertile": {n: t.as_dict() for n, t in self.tiles.items()},
            **self.extra,
        }


def condition_stats(
    table: TaggedTable,
    condition: str,
    tiles: Sequence[str] = PAPER_TILES,
    failure_zone: Sequence[str] = FAILURE_ZONE,
) -> ConditionStats:
    """Aggregate the rows of one condition into per-tile cells; `extra["zones"]` holds the
    per-scan distributions in the failure zone and in the other ("away") tiles."""
    t = table.select(table.condition == condition)
    scan = t.is_scan
    cells: dict[str, TileStats] = {}
    for name in tiles:
        in_tile = t.tile == name
        m = in_tile & scan
        n = int(np.count_nonzero(m))
        gates = t.gate[m]
        cells[name] = TileStats(
            tile=name,
            n_scans=n,
            n_watchdog=int(np.count_nonzero(in_tile & ~scan)),
            r_geo=float(t.r_geo[m].mean()) if n else None,
            r_cross=float(t.r_cross[m].mean()) if n else None,
            r=float(t.r[m].mean()) if n else None,
            gate_share={
                g: (float(np.count_nonzero(gates == g)) / n if n else None) for g in GATE_STATES
            },
            fail_share=_mean(t.fail_share[m]),
            fail_lost=_mean(t.fail_lost[m]),
            r_geo_loss=_mean(t.r_geo_loss[m]),
            r_geo_floor=_mean(t.r_geo_floor[m]),
            r_geo_sector=_mean(t.r_geo_sector[m]),
        )
    unassigned = int(np.count_nonzero(scan & ~np.isin(t.tile, list(tiles))))
    return ConditionStats(
        condition=condition,
        tiles=cells,
        failure_zone=tuple(failure_zone),
        trials=tuple(sorted({int(x) for x in np.unique(t.trial)})),
        n_unassigned=unassigned,
        extra={
            "zones": zone_distributions(
                t, condition,
                {"failure_zone": list(failure_zone),
                 "away": [n for n in tiles if n not in failure_zone]},
            )
        },
    )


def distribution(values: np.ndarray) -> dict[str, float | None]:
    """Mean, std and 10th / 90th percentiles of per-scan values (None when empty)."""
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {"mean": None, "std": None, "p10": None, "p90": None, "n": 0}
    p10, p90 = np.percentile(v, [10, 90])
    return {"mean": float(v.mean()), "std": float(v.std()), "p10": float(p10),
            "p90": float(p90), "n": int(v.size)}


def zone_distributions(
    table: TaggedTable, condition: str, zones: Mapping[str, Sequence[str]]
) -> dict[str, dict[str, dict[str, float | None]]]:
    """Per named group of tiles, the per-scan distribution of R_geo, R_cross and R."""
    m_cond = (table.condition == condition) & table.is_scan
    out: dict[str, dict[str, dict[str, float | None]]] = {}
    for zone, names in zones.items():
        m = m_cond & np.isin(table.tile, list(names))
        out[zone] = {k: distribution(getattr(table, k)[m]) for k in ("r_geo", "r_cross", "r")}
    return out


def separation(stats: Mapping[str, ConditionStats]) -> dict[str, Any]:
    """clean Min / glass Min with its ingredients; `value` None with a `reason` if impossible."""
    clean = stats.get("clean")
    glass = stats.get("glass")
    out: dict[str, Any] = {
        "value": None,
        "clean_min": clean.min if clean else None,
        "clean_min_tile": clean.min_tile if clean else None,
        "glass_min": glass.min if glass else None,
        "glass_min_tile": glass.min_tile if glass else None,
        "paper": PAPER_SEPARATION,
        "reason": None,
    }
    if clean is None or glass is None:
        missing = [c for c, s in (("clean", clean), ("glass", glass)) if s is None]
        out["reason"] = f"condition {' and '.join(missing)} not run"
    elif out["clean_min"] is None or out["glass_min"] is None:
        out["reason"] = "a condition has no scan in any tile"
    elif out["glass_min"] <= 0.0:
        out["reason"] = "glass Min is 0: the ratio is unbounded"
    else:
        out["value"] = out["clean_min"] / out["glass_min"]
    return out


def phase_summary(table: TaggedTable, phases: Sequence[str]) -> dict[str, dict[str, Any]]:
    """Per phase of a time-varying scenario (rows tagged with the phase in `tile`): scan count,
    per-scan distributions of R_geo / R_cross / R, and gate shares (the corridor table)."""
    out: dict[str, dict[str, Any]] = {}
    scan = table.is_scan
    for ph in phases:
        m = scan & (table.tile == ph)
        n = int(np.count_nonzero(m))
        gates = table.gate[m]
        out[ph] = {
            "n_scans": n,
            "n_watchdog": int(np.count_nonzero(~scan & (table.tile == ph))),
            **{k: distribution(getattr(table, k)[m]) for k in ("r_geo", "r_cross", "r")},
            "gate": {g: (float(np.count_nonzero(gates == g)) / n if n else None)
                     for g in GATE_STATES},
        }
    return out
