"""Detection power's report and figures: the markdown section and the ROC / beam
precision-recall plots, from :func:`.detection.summarise`'s document and the runs
(:mod:`.detection` computes them)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ...core.detectors import REGISTRY
from .detection import (
    BASELINES,
    CAUSES,
    MASK,
    REGIONS,
    SCORES,
    RunDetection,
    auroc,
    roc_curve,
)

__all__ = ["plot_beam_pr", "plot_roc", "report_lines", "write_figures"]


def _f(x: float | None, nd: int = 3) -> str:
    return "–" if x is None else f"{x:.{nd}f}"


def _p(x: float | None) -> str:
    return "–" if x is None else f"{100 * x:.1f} %"


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    return out + ["| " + " | ".join(r) + " |" for r in rows]


_SCORE_TEXT = {
    "r_geo": "R_geo (paper)", "r_cross": "R_cross (paper)", "r": "R (paper)",
    MASK: "mask share",
}


def _score_text(name: str) -> str:
    """A score's label in the report: a detector's own `label`, else its name."""
    if name in _SCORE_TEXT:
        return _SCORE_TEXT[name]
    entry = REGISTRY.get(name)
    return str(getattr(entry.cls, "label", name)) if entry is not None else name


def report_lines(doc: Mapping[str, Any] | None, figures: Sequence[str] = ()) -> list[str]:
    """The report's detection section (markdown lines) from `summarise`'s document."""
    if not doc:
        return []
    conds: Mapping[str, Any] = doc["conditions"]
    fail = [c for c in conds if c != "clean"]
    lab = doc["label"]
    pe = doc["pose_error"]
    lines = [
        "## Detection power: the failure inside the scan", "",
        f"Labels from the simulator's ray bookkeeping. A returned beam is *wrong* when it lies "
        f"more than {lab['tolerance_m'] * 100:g} cm (one cell of slam_toolbox's default map) "
        "off the surface it should have come from (|r - t| max(cos(incidence), 1/3), t the "
        "opaque-world range), or returns where nothing is; a beam is *dropped* when nothing "
        "comes back from a measurable surface. A scan is corrupted when wrong + dropped beams "
        f"reach {lab['scan_share']:.0%}. Runs evaluated per condition: "
        + ", ".join(f"{c} {conds[c]['runs']}" for c in conds)
        + ". AUROC per failure condition: its scans together with "
        "the clean runs' scans, a low score meaning corrupted (a score a scan lacks counts as "
        "1). Per-beam precision / recall: the mask's beams against the wrong returned beams "
        "(dropped beams carry no range to remove). Map and ghost scores use the clean walls the "
        "LiDAR sees from the path as the reference map and a localiser-like pose estimate: "
        f"ground truth + Gauss-Markov error ({pe['sigma_xy_m'] * 100:g} cm, "
        f"{pe['sigma_yaw_deg']:g} deg, {pe['tau_s']:g} s correlation), which the detector "
        "refines on the map. Thresholds: 3 sigma of the datasheet range noise (1 cm, 1 % of "
        "range), at least one map cell (5 cm); the camera's 0.3 m (the paper's agreement "
        "threshold); nothing is fitted to these runs.", "",
    ]
    if fail and "clean" in conds:
        rows = []
        for k in doc["scores"]:
            rows.append([_score_text(k)]
                        + [_f(conds[c].get("auroc", {}).get(k)) for c in fail])
        lines += ["### Scan level: AUROC for \"scan has >= 5 % corrupted beams\"", ""]
        lines += [*_table(["score", *fail], rows), ""]
        rows = [[_score_text(k)]
                + [_f(conds[c].get("tracking", {}).get(k), 2) for c in fail] for k in doc["scores"]]
        lines += ["Within each failure condition every scan is corrupted (the obstacle is always "
                  "in view), so the AUROC separates conditions. Whether a score follows *how "
                  "much* of a scan is corrupted: Spearman correlation of -score with the "
                  "corrupted share over the condition's scans (1 = same order):", ""]
        lines += [*_table(["score", *fail], rows), ""]
        best = [f"{c}: {conds[c]['best_new_score']['score']} "
                f"{conds[c]['best_new_score']['auroc']:.3f}"
                for c in fail if conds[c].get("best_new_score")]
        if best:
            lines += ["Best new score per condition: " + "; ".join(best) + ".", ""]
    elif "clean" not in conds:
        lines += ["(No clean runs: the scan-level AUROC needs them as the negatives.)", ""]
    rows = []
    for c, cd in conds.items():
        for reg in REGIONS:
            pr = cd["beam_pr"][f"mask/{reg}"]
            rows.append([c, "all beams" if reg == "all" else "camera FOV",
                         str(pr["tp"] + pr["fn"]), _f(pr["precision"]), _f(pr["recall"]),
                         _p(cd["mask_removed_share"] if reg == "all"
                            else cd["mask_removed_share_fov"])])
    lines += ["### Beam level: the mask against the wrong returned beams", ""]
    lines += [*_table(["condition", "region", "wrong returned beams", "precision", "recall",
                       "beams removed"], rows), ""]
    rows = []
    for c, cd in conds.items():
        row = [c]
        for d in doc["detectors"]:
            pr = cd["beam_pr"][f"{d}/fov"]
            row.append(f"{_f(pr['precision'], 2)} / {_f(pr['recall'], 2)}")
        rows.append(row)
    lines += ["Each detector's flags inside the camera's view (precision / recall):", ""]
    lines += [*_table(["condition", *doc["detectors"]], rows), ""]
    rows = []
    for c, cd in conds.items():
        row = [c]
        for cname in CAUSES:
            cr = cd["cause_recall"][f"mask/{cname}/all"]
            row.append("–" if not cr["total"] else f"{_f(cr['recall'], 2)} of {cr['total']}")
        rows.append(row)
    lines += ["Mask recall by cause (all beams):", ""]
    lines += [*_table(["condition", *CAUSES], rows), ""]
    tg = doc.get("targets", {})
    if tg:
        lines += ["### Targets", ""]
        rows = []
        for name, t in tg.items():
            if "recall" in t:
                val = f"P {t['precision']:.3f}, R {t['recall']:.3f}"
            elif name.startswith("auroc"):
                val = f"{t['value']:.3f} ({t['score']})"
            else:
                val = _p(t["value"])
            rows.append([name, t["target"], val, "met" if t["met"] else "**missed**"])
        lines += [*_table(["target", "rule", "measured", ""], rows), ""]
    lines += [f"![{Path(f).stem}]({f})" for f in figures if "detection" in Path(f).name]
    if figures:
        lines.append("")
    return lines


# ----------------------------------------------------------------------------- figures


def plot_roc(ax, runs: Sequence[RunDetection], condition: str,
             scores: Sequence[str] | None = None):
    """ROC curves of `scores` (default: every score the runs carry) for `condition` against
    the clean runs, on `ax`."""
    if scores is None:
        scores = list(runs[0].scores) if runs else list(SCORES)
    clean = [r for r in runs if r.condition == "clean"]
    cond = [r for r in runs if r.condition == condition]
    pos = np.concatenate([r.positive for r in clean + cond])
    for k in scores:
        s = np.concatenate([r.scores[k] for r in clean + cond])
        fpr, tpr, _ = roc_curve(s, pos)
        a = auroc(s, pos)
        ls = "--" if k in BASELINES else "-"
        ax.plot(fpr, tpr, ls, lw=1.2,
                label=f"{k}: AUROC {a:.3f}" if math.isfinite(a) else f"{k}: AUROC n/a")
    ax.plot([0, 1], [0, 1], ":", color="#999999", lw=0.8, label="chance: AUROC 0.5")
    ax.set_title(f"{condition} vs clean")
    ax.set_xlabel("false-positive rate")
    ax.set_ylabel("true-positive rate")
    # below the axes: the curves fill the square, so no corner inside is free for certain
    ax.legend(fontsize=6, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=2,
              frameon=False)
    return ax


def plot_beam_pr(ax, doc: Mapping[str, Any], region: str = "fov"):
    """Per-beam precision and recall of each detector per condition (grouped bars). A
    condition with no wrong beam to find (clean) has neither: its group is left out and the
    title says so."""
    dets = list(doc["detectors"])
    nothing = [c for c in doc["conditions"]
               if all(doc["conditions"][c]["beam_pr"][f"{d}/{region}"]["tp"]
                      + doc["conditions"][c]["beam_pr"][f"{d}/{region}"]["fn"] == 0
                      for d in dets)]
    conds = [c for c in doc["conditions"] if c not in nothing] or list(doc["conditions"])
    width = 0.8 / max(len(dets), 1)
    x = np.arange(len(conds))
    for j, d in enumerate(dets):
        pr = [doc["conditions"][c]["beam_pr"][f"{d}/{region}"] for c in conds]
        # nothing to find (clean): neither is defined, nothing is drawn
        prec = [np.nan if p["precision"] is None or p["tp"] + p["fn"] == 0 else p["precision"]
                for p in pr]
        rec = [np.nan if p["recall"] is None else p["recall"] for p in pr]
        ax.bar(x + j * width - 0.4 + width / 2, rec, width * 0.9, label=f"{d} recall")
        ax.scatter(x + j * width - 0.4 + width / 2, prec, marker="_", color="k", s=60,
                   label="precision" if j == 0 else None, zorder=3)
    for i, c in enumerate(conds):
        if c in nothing:  # every condition empty: say why instead of a blank
            ax.text(i, 0.5, "no corrupted beam\nto find", ha="center", va="center",
                    fontsize=7, color="#555555")
    ax.axhline(0.9, color="#d9534f", lw=0.8, ls=":", label="0.9 target")
    ax.set_xticks(x, conds)
    ax.set_xlim(-0.5, len(conds) - 0.5)
    ax.set_ylim(0, 1.05)
    left_out = [c for c in nothing if c not in conds]
    ax.set_title("per-beam recall (bars) and precision (ticks), "
                 + ("camera FOV" if region == "fov" else "all beams")
                 + (f"; {', '.join(left_out)}: no corrupted beam to find" if left_out else ""),
                 fontsize=10)
    ax.legend(fontsize=6, loc="center left", bbox_to_anchor=(1.01, 0.5), frameon=False)
    return ax


def write_figures(runs: Sequence[RunDetection], doc: Mapping[str, Any], out_dir: str | Path
                  ) -> list[str]:
    """detection_roc.png and detection_beams.png under `out_dir`/figures; relative paths."""
    from .figures import new_figure, save_figure

    out = Path(out_dir) / "figures"
    out.mkdir(parents=True, exist_ok=True)
    names = []
    fail = [c for c in doc["conditions"] if c != "clean"]
    if fail and "clean" in doc["conditions"]:
        fig = new_figure(3.2 * len(fail), 4.4)
        axes = fig.subplots(1, len(fail), squeeze=False)[0]
        for ax, c in zip(axes, fail, strict=True):
            plot_roc(ax, runs, c)
        save_figure(fig, out / "detection_roc.png")
        names.append("figures/detection_roc.png")
    fig = new_figure(8.5, 3.2)
    plot_beam_pr(fig.subplots(), doc)
    save_figure(fig, out / "detection_beams.png")
    names.append("figures/detection_beams.png")
    return names
