"""Per-bag statistics from a per-scan CSV.

Computed on the worker right after a bag is scored and stored in its manifest, so the fleet
summary never re-reads thousands of CSVs; `bag_stats_from_csv` is the single definition both
paths use.

Definitions (documented in the batch docs page):
- `verdicts`: CSV rows (scans and watchdog ticks); `timeouts`: rows whose reason is `timeout`
  (watchdog ticks: no scan arrived); `scans`: the other rows.
- `states`: share of *scans* per gate state (they sum to 1 over the scans); `counts`: the same
  as numbers. Watchdog ticks are counted apart: `timeouts`, and `timeout_counts` per gate state.
- `r_mean` / `r_min`: over the scans `r_over` names: with a depth camera configured, the scans
  after the first depth frame (before it R_cross is 0 by rule, reason "no depth yet", which
  says nothing about the scan); LiDAR-only, all scans. `r_scans` is how many those are.
- A stretch is a maximal run of consecutive non-pass verdicts (ticks included: a dropout is
  unreliable time): `start` / `end` are the stamps (s) of its first and last verdict,
  `offset_s` its start from the bag's first verdict, `n` its verdicts, `min_r` the smallest R
  in it.
- `unreliability`: share of scans not passed (1 - states.pass).
"""

from __future__ import annotations

import math
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from ...errors import InputError
from ...records import read_scan_csv

__all__ = [
    "GATES",
    "R_OVER_ALL",
    "R_OVER_DEPTH",
    "TOP_STRETCHES",
    "bag_stats",
    "bag_stats_from_csv",
    "stretches",
]

GATES = ("pass", "degraded", "reject")
TOP_STRETCHES = 5
_NEEDED = ("stamp", "r", "gate", "reason")


def _read_columns(path: Path) -> tuple[np.ndarray, np.ndarray, list[str], list[str]]:
    by = read_scan_csv(path, need=_NEEDED)
    stamp_s, r_s, gates, reasons = (by[c] for c in _NEEDED)
    try:
        stamps = np.array(stamp_s, dtype=float)
        r = np.array(r_s, dtype=float)
    except ValueError:
        raise InputError(f"{path}: bad number in stamp or r") from None
    bad = set(gates) - set(GATES)
    if bad:
        raise InputError(f"{path}: unknown gate state {sorted(bad)[0]!r}")
    return stamps, r, gates, reasons


def stretches(stamps: np.ndarray, r: np.ndarray, non_pass: np.ndarray) -> list[dict[str, Any]]:
    """All maximal runs of consecutive non-pass verdicts, worst (longest) first.

    Each is {"start", "end" (stamps, s), "offset_s" (start from the first verdict, s),
    "duration_s", "n", "min_r"}; ties in duration are broken by
    the number of verdicts, then by the lower minimum R, then by time.
    """
    if non_pass.size == 0:
        return []
    edges = np.diff(np.concatenate(([0], non_pass.astype(np.int8), [0])))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1) - 1  # inclusive
    out = []
    for s, e in zip(starts.tolist(), ends.tolist(), strict=True):
        out.append(
            {
                "start": float(stamps[s]),
                "end": float(stamps[e]),
                "offset_s": float(stamps[s] - stamps[0]),
                "duration_s": float(stamps[e] - stamps[s]),
                "n": int(e - s + 1),
                "min_r": float(np.min(r[s : e + 1])),
            }
        )
    out.sort(key=lambda x: (-x["duration_s"], -x["n"], x["min_r"], x["start"]))
    return out


R_OVER_DEPTH = "scans after the first depth frame"
R_OVER_ALL = "all scans"


def _has(reason: str, part: str) -> bool:
    # Reasons of one verdict are joined with "; " by the engine.
    return reason == part or part in reason.split("; ")


def _is_timeout(reason: str) -> bool:
    return _has(reason, "timeout")


def bag_stats(
    stamps: np.ndarray, r: np.ndarray, gates: list[str], reasons: list[str]
) -> dict[str, Any]:
    """Statistics of one bag's verdicts (see the module docstring for the definitions)."""
    n = len(gates)
    gate_arr = np.asarray(gates, dtype=object)
    timeout = np.asarray([_is_timeout(x) for x in reasons], dtype=bool)
    scan_gates = gate_arr[~timeout]
    tick_gates = gate_arr[timeout]
    n_scans = int(scan_gates.size)
    counts = {g: int(np.count_nonzero(scan_gates == g)) for g in GATES}
    timeout_counts = {g: int(np.count_nonzero(tick_gates == g)) for g in GATES}
    lidar_only = n_scans > 0 and all(_has(x, "lidar-only") for x, t in
                                     zip(reasons, timeout, strict=True) if not t)
    scored = ~timeout
    if not lidar_only:
        scored &= ~np.asarray([_has(x, "no depth yet") for x in reasons], dtype=bool)
    scan_r = r[scored]
    runs = stretches(stamps, r, gate_arr != "pass")
    reason_counts = Counter(x for x in reasons if x)
    return {
        "verdicts": n,
        "scans": n_scans,
        "timeouts": int(np.count_nonzero(timeout)),
        "counts": counts,
        "timeout_counts": timeout_counts,
        "states": {g: (counts[g] / n_scans if n_scans else 0.0) for g in GATES},
        "unreliability": (1.0 - counts["pass"] / n_scans) if n_scans else 0.0,
        "r_mean": float(np.mean(scan_r)) if scan_r.size else math.nan,
        "r_min": float(np.min(scan_r)) if scan_r.size else math.nan,
        "r_over": R_OVER_ALL if lidar_only else R_OVER_DEPTH,
        "r_scans": int(scan_r.size),
        "start": float(stamps[0]) if n else math.nan,
        "end": float(stamps[-1]) if n else math.nan,
        "reasons": dict(sorted(reason_counts.items())),
        "n_stretches": len(runs),
        "worst_stretches": runs[:TOP_STRETCHES],
    }


def bag_stats_from_csv(path: str | Path) -> dict[str, Any]:
    """Read one per-scan CSV and return `bag_stats` of it, with the beam totals
    (`beams_valid`, `beams_masked`) when the CSV has the count columns."""
    stamps, r, gates, reasons = _read_columns(Path(path))
    out = bag_stats(stamps, r, gates, reasons)
    by = read_scan_csv(Path(path), need=())
    if "n_valid" in by and "n_masked" in by:
        try:
            out["beams_valid"] = int(sum(int(x) for x in by["n_valid"]))
            out["beams_masked"] = int(sum(int(x) for x in by["n_masked"]))
        except ValueError:
            raise InputError(f"{path}: bad number in n_valid or n_masked") from None
    return out
