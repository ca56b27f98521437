"""Localizability beside the reliability scores in the experiment report.

Every simulated scan is also scored by the localizability detector (the geometry's answer to
"does this scan fix the pose?", independent of whether the gate uses it), and the report shows,
per condition, how many scans leave a direction of the pose free next to their mean R_geo: a
failure surface that swallows beams can take the constraints with it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ...core.detectors import ScanContext
from ...core.detectors.localizability import Localizability
from ...core.geometric import effective_limits, score_geometric
from ...params import Params

__all__ = ["report_lines", "run_columns", "summarise"]


def run_columns(scans: Sequence[Any], params: Params) -> dict[str, np.ndarray]:
    """Per scan: the localizability score and whether the heading is what is free."""
    p = params.with_values({"detection.localizability.enabled": True,
                            "detection.localizability.degrade": False})
    det = Localizability(p)
    score = np.empty(len(scans))
    yaw = np.zeros(len(scans), dtype=bool)
    for k, scan in enumerate(scans):
        _, valid = score_geometric(scan, p.geometric)
        res = det.evaluate(ScanContext(scan, valid, effective_limits(scan, p.geometric)))
        score[k] = res.score
        yaw[k] = res.yaw_weak
    return {"score": score, "yaw_weak": yaw}


def summarise(runs: Sequence[tuple[str, Mapping[str, np.ndarray], np.ndarray]],
              tolerance_m: float) -> dict[str, Any] | None:
    """`runs` = (condition, run_columns(...), R_geo of the same scans) per run; per condition:
    scans, flagged share (score < 1), share flagged in heading, mean score, mean R_geo."""
    if not runs:
        return None
    out: dict[str, Any] = {}
    for cond in dict.fromkeys(c for c, _, _ in runs):
        sel = [(cols, r) for c, cols, r in runs if c == cond]
        score = np.concatenate([cols["score"] for cols, _ in sel])
        yaw = np.concatenate([cols["yaw_weak"] for cols, _ in sel])
        r_geo = np.concatenate([r for _, r in sel])
        flagged = score < 1.0
        out[cond] = {
            "scans": int(score.size),
            "flagged": float(flagged.mean()) if score.size else None,
            "flagged_heading": float((flagged & yaw).mean()) if score.size else None,
            "mean": float(score.mean()) if score.size else None,
            "mean_r_geo": float(r_geo.mean()) if r_geo.size else None,
        }
    return {"tolerance_m": tolerance_m, "conditions": out}


def report_lines(doc: Mapping[str, Any] | None) -> list[str]:
    """A short report section (nothing when the experiment did not compute it)."""
    if not doc:
        return []

    def pct(x: float | None) -> str:
        return "-" if x is None else f"{100 * x:.1f}%"

    def num(x: float | None) -> str:
        return "-" if x is None else f"{x:.3f}"

    lines = ["", "## Localizability", "",
             "Whether each scan fixes the robot's pose for scan matching (1 = every direction "
             f"constrained; flagged = along some direction the pose uncertainty the scan "
             f"implies at the datasheet range noise exceeds {100 * doc['tolerance_m']:g} cm), "
             "beside its reliability. A valid scan can still be flagged (a long corridor); an "
             "unreliable one can still be constrained.", "",
             "| condition | scans | mean R_geo | mean localizability | flagged | flagged in "
             "heading |", "|---|---|---|---|---|---|"]
    for cond, c in doc["conditions"].items():
        lines.append(f"| {cond} | {c['scans']} | {num(c['mean_r_geo'])} | {num(c['mean'])} | "
                     f"{pct(c['flagged'])} | {pct(c['flagged_heading'])} |")
    return lines
