"""`summary.json` and `pertile.csv` from per-condition statistics.

`summary.json` layout (the fixed, documented keys first, then additions):

- `conditions.<cond>.tiles.<T1..T10>`: per-tile R_geo (null for a tile without scans);
  `.mean`, `.min`, `.failure_zone_mean`; `.states.{pass,noise,reject}`: *lists of tile names*
  in each state (a count is `len`); `.min_tile`, `.n_tiles`, `.n_scans`, `.n_watchdog`,
  `.n_unassigned`, `.trials`; `.pertile.<T>`: R_geo, R_cross, R, n_scans, n_watchdog, state,
  gate shares `{pass,degraded,reject}`, and `reachability` (see `reachability.py`).
- `separation`: clean Min / glass Min as a number, or null; `separation_detail` holds the two
  minima, their tiles, the paper's 3.8 and the `reason` when it is null.
- `scans`: number of scan verdicts over all conditions (watchdog ticks excluded; `verdicts`
  counts every row of scans.csv).
- `paper`: the paper's published table: `<cond>.tiles.<T>`, `.mean`, `.min`.
- `comparison`: per condition and tile ours vs paper, difference, both states, agreement;
  `state_agreement.{agree,of}` over every (condition, tile) present in both.
- `corridor`, `depth_behaviour`, `world`, `config` (seed, trials, duration_s, conditions),
  `profile`, `params` (the resolved parameters), `thresholds`, `definitions`.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from .aggregate import (
    PAPER_TABLE,
    PASS_ABOVE,
    REJECT_BELOW,
    ConditionStats,
    separation,
    state_of,
)

__all__ = [
    "PERTILE_COLUMNS",
    "build_summary",
    "comparison",
    "json_ready",
    "write_json",
    "write_pertile_csv",
]

PERTILE_COLUMNS: tuple[str, ...] = ("condition", "tile", "r_geo", "n_scans", "state")

DEFINITIONS = {
    "tile_r_geo": "mean R_geo over the scans assigned to the tile, all trials of the condition",
    "assignment": "tile holding the ground-truth (or pose-topic) position at the verdict stamp; "
    "watchdog ticks use the pose interpolated at their time and are counted (n_watchdog) but "
    "not averaged, since they are not scans",
    "mean": "mean of the tile values over tiles with at least one scan (n_tiles)",
    "states": "lists of tile names; pass r_geo > 0.90, noise 0.55 <= r_geo <= 0.90, "
    "reject r_geo < 0.55 on the unrounded tile mean",
    "separation": "clean Min / glass Min",
}


def comparison(stats: Mapping[str, ConditionStats]) -> dict[str, Any]:
    """Cell-by-cell ours vs paper, and the state agreement count."""
    out: dict[str, Any] = {}
    agree = total = 0
    for cond, cs in stats.items():
        paper = PAPER_TABLE.get(cond)
        if paper is None:
            continue
        cells: dict[str, Any] = {}
        ours_vals = cs.values()
        for tile, p in paper["tiles"].items():
            o = ours_vals.get(tile)
            so, sp = state_of(o), state_of(p)
            same = None if so is None else so == sp
            if same is not None:
                total += 1
                agree += int(same)
            cells[tile] = {
                "ours": o,
                "paper": p,
                "diff": None if o is None else o - p,
                "state_ours": so,
                "state_paper": sp,
                "agree": same,
            }
        out[cond] = {
            "tiles": cells,
            "mean": {"ours": cs.mean, "paper": paper["mean"]},
            "min": {"ours": cs.min, "paper": paper["min"]},
            "agree": sum(1 for c in cells.values() if c["agree"]),
            "of": sum(1 for c in cells.values() if c["agree"] is not None),
        }
    return {"conditions": out, "state_agreement": {"agree": agree, "of": total}}


def build_summary(
    stats: Mapping[str, ConditionStats],
    *,
    config: Mapping[str, Any],
    params: Mapping[str, Any] | None = None,
    profile: str | None = None,
    corridor: Mapping[str, Any] | None = None,
    depth_behaviour: Any = None,
    world: str | None = None,
    n_verdicts: int | None = None,
) -> dict[str, Any]:
    """The summary.json document (plain JSON types; NaN never appears)."""
    sep = separation(stats)
    scans = sum(cs.n_scans + cs.n_unassigned for cs in stats.values())
    return json_ready(
        {
            "conditions": {c: cs.as_dict() for c, cs in stats.items()},
            "separation": sep["value"],
            "separation_detail": sep,
            "scans": scans,
            "verdicts": n_verdicts,
            "paper": PAPER_TABLE,
            "comparison": comparison(stats),
            "corridor": corridor,
            "depth_behaviour": depth_behaviour,
            "world": world,
            "config": dict(config),
            "profile": profile,
            "params": params,
            "thresholds": {"pass_above": PASS_ABOVE, "reject_below": REJECT_BELOW},
            "definitions": DEFINITIONS,
        }
    )


def json_ready(obj: Any) -> Any:
    """`obj` as strict JSON can hold it: tuples -> lists, non-finite floats -> None, numpy
    scalars -> Python (what `summary.json` holds, so a report re-rendered from it matches)."""
    if isinstance(obj, Mapping):
        return {str(k): json_ready(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_ready(v) for v in obj]
    if hasattr(obj, "item") and not isinstance(obj, (str, bytes)):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def write_json(doc: Any, path: str | Path) -> None:
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(json_ready(doc), fh, indent=2, allow_nan=False)
        fh.write("\n")


def write_pertile_csv(stats: Mapping[str, ConditionStats], path: str | Path) -> None:
    """`condition,tile,r_geo,n_scans,state`; r_geo and state empty for a tile without scans."""
    with open(path, "w", encoding="utf-8", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(PERTILE_COLUMNS)
        for cond, cs in stats.items():
            for tile, t in cs.tiles.items():
                w.writerow(
                    [cond, tile, "" if t.r_geo is None else repr(t.r_geo), t.n_scans,
                     t.state or ""]
                )
