"""Aggregate per-run evaluations into per-condition x per-stream tables, and check the targets.

Pooling: trajectory errors are pooled over the trials of a condition (every scan weighs the
same; RMSE over all scans); map numbers are per run (each run builds its own map) and averaged
over the trials. The summary document is plain JSON-able data.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from .run import EvaluationResult, RunEvaluation
from .streams import STREAMS
from .trajectory import pooled_stats

__all__ = ["TARGET_CONDITIONS", "check_targets", "summarise"]

TARGET_CONDITIONS = ("glass", "mirror")
PHANTOM_REDUCTION_TARGET = 0.80


def _mean(vals: Sequence[float]) -> float | None:
    return float(np.mean(vals)) if len(vals) else None


def _stream_block(runs: Sequence[RunEvaluation], name: str, tiles: bool) -> dict[str, Any]:
    res = [r.streams[name] for r in runs]
    block: dict[str, Any] = pooled_stats([s.errors for s in res],
                                         [r.tiles for r in runs] if tiles else None)
    q = [s.quality for s in res if s.quality is not None]
    block["mapped"] = bool(q)
    block["map"] = None if not q else {
        "phantom_cells": _mean([x.phantom_cells for x in q]),
        "lost_cells": _mean([x.lost_cells for x in q]),
        "iou": _mean([x.iou for x in q]),
        "occupied_cells": _mean([x.occupied_cells for x in q]),
        "truth_cells": _mean([x.truth_cells for x in q]),
        "per_run_phantom_cells": [x.phantom_cells for x in q],
    }
    status: dict[str, int] = {}
    for s in res:
        for k, v in s.localisation.counts().items():
            status[k] = status.get(k, 0) + v
    block["localisation_status"] = status
    block["same_input_as"] = sorted({s.same_as for s in res if s.same_as})
    block["identical_in_all_runs_to"] = (res[0].same_as if res and all(
        s.same_as == res[0].same_as for s in res) else None)
    block["scans_changed_vs_raw"] = int(sum(s.scans_changed for s in res))
    block["scans_in"] = int(sum(s.scans_in for s in res))
    return block


def check_targets(conditions: dict[str, Any]) -> list[dict[str, Any]]:
    """Issue 7's checks on clean and targets on glass and mirror, each with its numbers and a
    met/unmet verdict (None: not decidable, e.g. no phantom cell in the raw map)."""
    out = []
    cl = conditions.get("clean")
    if cl is not None and all(s in cl["streams"] for s in ("raw", "gated", "odometry")):
        s = cl["streams"]
        changed = s["gated"]["scans_changed_vs_raw"]
        out.append({"condition": "clean", "target": "gated == raw (the gate passes everything)",
                    "scans_changed": changed, "gate": cl["gate"], "met": changed == 0})
        g = s["gated"]["ape_trans_m"]["rmse"]
        r = s["raw"]["ape_trans_m"]["rmse"]
        o = s["odometry"]["ape_trans_m"]["rmse"]
        out.append({"condition": "clean", "target": "raw and gated APE RMSE < odometry-only",
                    "gated_m": g, "raw_m": r, "odometry_m": o, "met": bool(g < o and r < o)})
    for c in TARGET_CONDITIONS:
        cd = conditions.get(c)
        if cd is None or not all(s in cd["streams"] for s in ("raw", "gated", "odometry")):
            continue
        s = cd["streams"]
        g = s["gated"]["ape_trans_m"]["rmse"]
        r = s["raw"]["ape_trans_m"]["rmse"]
        o = s["odometry"]["ape_trans_m"]["rmse"]
        out.append({"condition": c, "target": "gated APE RMSE <= raw and <= odometry-only",
                    "gated_m": g, "raw_m": r, "odometry_m": o,
                    "met": bool(g <= r and g <= o)})
        pr = s["raw"]["map"]["phantom_cells"]
        pg = s["gated"]["map"]["phantom_cells"]
        red = None if not pr else 1.0 - pg / pr
        out.append({"condition": c, "target": "phantom cells reduced >= 80% vs raw",
                    "raw_cells": pr, "gated_cells": pg, "reduction": red,
                    "met": None if red is None else bool(red >= PHANTOM_REDUCTION_TARGET)})
    return out


def summarise(result: EvaluationResult) -> dict[str, Any]:
    """The evaluation document (summary.json)."""
    cfg = result.config
    names = cfg.stream_names()
    conditions: dict[str, Any] = {}
    for c in cfg.conditions:
        runs = [r for r in result.runs if r.task.condition == c]
        gate: dict[str, int] = {}
        for r in runs:
            for k, v in r.gate.items():
                gate[k] = gate.get(k, 0) + v
        conditions[c] = {
            "runs": len(runs),
            "scans": int(sum(len(r.stamps_ns) for r in runs)),
            "gate": gate,
            "streams": {n: _stream_block(runs, n, tiles=True) for n in names},
        }
    ref = result.reference
    return {
        "config": cfg.as_dict(),
        "profile": result.params.profile,
        "streams": {n: {"label": STREAMS[n].label, "kind": STREAMS[n].kind,
                        "description": STREAMS[n].description} for n in names},
        "reference_map": {"source": ref.source, "points": len(ref.points_xy),
                          "voxel_m": ref.voxel_m, "observed_walls": list(ref.observed_walls)},
        "conditions": conditions,
        "targets": check_targets(conditions),
        "timing_s": {
            "total": float(sum(r.info.get("total_s", 0.0) for r in result.runs)),
            "simulate": float(sum(r.info.get("sim_s", 0.0) for r in result.runs)),
            "localise": float(sum(r.info.get("localise_s", 0.0) for r in result.runs)),
            "map": float(sum(r.info.get("map_s", 0.0) for r in result.runs)),
        },
    }
