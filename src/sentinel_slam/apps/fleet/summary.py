"""The fleet summary: `DIR/fleet.json`, `DIR/fleet.md` and `DIR/figures/*.png`.

Built from the bags' manifests (their statistics come from their CSVs, see `stats.py`) and
error records, so it describes exactly the outputs on disk, whichever run produced them.
Shares are of scans; watchdog ticks (no scan arrived) are their own count, per gate state
too. Per-robot and fleet figures pool the scans of their bags (a long run weighs more than a
short one). "min R" / "mean R" are over each bag's scans after its first depth frame (LiDAR-
only bags: all scans), as `stats.py` defines. Each bag's scoring mode (cross-modal or
LiDAR-only) and profile come from its manifest; the mask totals (beams the detectors masked, of
the valid beams) add up the bags' CSV count columns per robot and over the fleet.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ... import __version__
from ...atomic import atomic_file
from ..findings import cause_lines, detector_lines, merge
from .jobs import CSV, ERROR, MANIFEST, BagJob, job_state, read_json, write_json_atomic
from .stats import GATES, R_OVER_ALL, R_OVER_DEPTH, TOP_STRETCHES, bag_stats_from_csv

__all__ = ["FLEET_JSON", "FLEET_MD", "aggregate", "collect", "summarize", "write_summary"]

FLEET_JSON = "fleet.json"
FLEET_MD = "fleet.md"
FIGURES = "figures"
TOP_FLEET_STRETCHES = 10
MD_MAX_BAGS = 50
FIG_MAX_BARS = 40


def collect(jobs: Sequence[BagJob]) -> list[dict[str, Any]]:
    """One record per bag of the batch: status `ok` (with stats), `failed` (with the error)
    or `missing` (no output yet: the batch was interrupted)."""
    records = []
    for job in jobs:
        out = Path(job.out_dir)
        rec: dict[str, Any] = {"name": job.name, "path": job.source, "robot": job.robot,
                               "output": out.as_posix()}
        error = read_json(out / ERROR)
        if job_state(job) == "complete":
            manifest = read_json(out / MANIFEST) or {}
            rec["status"] = "ok"
            stats = manifest.get("stats") or {}
            if "timeout_counts" not in stats and (out / CSV).is_file():
                # Written by a version whose shares pooled scans and ticks: recount.
                stats = bag_stats_from_csv(out / CSV)
            rec.update(stats)
            score = manifest.get("score") or {}
            rec["diagnosis"] = list(score.get("diagnosis") or ())
            rec["findings"] = score.get("findings") or {}
            rec["mode"] = score.get("mode")  # None in a manifest that did not record it
            rec["profile"] = manifest.get("profile")
        elif error is not None and error.get("config_hash") == job.config_hash:
            rec["status"] = "failed"
            rec["error"] = str(error.get("error", ""))
            rec["error_kind"] = str(error.get("kind", ""))
        else:
            rec["status"] = "missing"
        records.append(rec)
    return records


def aggregate(records: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Pooled statistics of scored bags (scan-weighted shares and mean R; ticks apart)."""
    ok = [r for r in records if r["status"] == "ok"]
    counts = {g: sum(r["counts"][g] for r in ok) for g in GATES}
    timeout_counts = {g: sum(r.get("timeout_counts", {}).get(g, 0) for r in ok) for g in GATES}
    verdicts = sum(r["verdicts"] for r in ok)
    scans = sum(r["scans"] for r in ok)
    r_scans = sum(r.get("r_scans", r["scans"]) for r in ok)
    r_sum = sum(r["r_mean"] * r.get("r_scans", r["scans"]) for r in ok
                if r.get("r_scans", r["scans"]) and r["r_mean"] is not None)
    r_mins = [r["r_min"] for r in ok if r["scans"] and r["r_min"] is not None]
    overs = {r.get("r_over") for r in ok if r["scans"]} - {None}
    stretches = [
        {"bag": r["name"], "robot": r["robot"], **s} for r in ok for s in r["worst_stretches"]
    ]
    stretches.sort(key=lambda x: (-x["duration_s"], -x["n"], x["min_r"], x["bag"], x["start"]))
    scanned = sum(counts.values())
    return {
        "bags": len(records),
        "scored": len(ok),
        "failed": sum(r["status"] == "failed" for r in records),
        "missing": sum(r["status"] == "missing" for r in records),
        "verdicts": verdicts,
        "scans": scans,
        "timeouts": sum(r["timeouts"] for r in ok),
        "counts": counts,
        "timeout_counts": timeout_counts,
        "states": {g: (counts[g] / scanned if scanned else 0.0) for g in GATES},
        "unreliability": (1.0 - counts["pass"] / scanned) if scanned else 0.0,
        "r_mean": (r_sum / r_scans) if r_scans else math.nan,
        "r_min": min(r_mins) if r_mins else math.nan,
        "r_over": overs.pop() if len(overs) == 1 else _R_OVER_MIXED,
        "r_scans": r_scans,
        "n_stretches": sum(r["n_stretches"] for r in ok),
        # per-beam mask totals (bags scored before the count columns existed add nothing)
        "beams_valid": sum(r.get("beams_valid", 0) for r in ok),
        "beams_masked": sum(r.get("beams_masked", 0) for r in ok),
        # bags per scoring mode and the profiles they were scored with
        "modes": dict(sorted(Counter(r["mode"] for r in ok if r.get("mode")).items())),
        "profiles": sorted({r["profile"] for r in ok if r.get("profile")}),
        "worst_stretches": stretches[:TOP_FLEET_STRETCHES],
        # what the detectors found and why scans were not passed, pooled (bags scored by a
        # version that did not record it add nothing)
        "findings": merge(r.get("findings") or {} for r in ok),
    }


_R_OVER_MIXED = f"{R_OVER_DEPTH} (bags with a camera), {R_OVER_ALL} (LiDAR-only bags)"


def _rank_key(r: dict[str, Any]) -> tuple[Any, ...]:
    r_mean = r["r_mean"] if r["r_mean"] is not None and not math.isnan(r["r_mean"]) else 1.0
    return (-r["unreliability"], -r["states"]["reject"], r_mean, r["name"])


def summarize(
    records: Sequence[dict[str, Any]],
    meta: dict[str, Any] | None = None,
    spatial: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The fleet.json document."""
    ok = sorted((r for r in records if r["status"] == "ok"), key=_rank_key)
    robots: dict[str, list[dict[str, Any]]] = {}
    for r in records:
        robots.setdefault(r["robot"], []).append(r)
    per_robot = {}
    for name in sorted(robots):
        agg = aggregate(robots[name])
        agg["worst_stretches"] = agg["worst_stretches"][:TOP_STRETCHES]
        ranked = sorted((r for r in robots[name] if r["status"] == "ok"), key=_rank_key)
        agg["worst_bag"] = ranked[0]["name"] if ranked else None
        per_robot[name] = agg
    doc: dict[str, Any] = {
        "sentinel_version": __version__,
        "generated_at": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        **(meta or {}),
        "fleet": aggregate(records),
        "robots": per_robot,
        "ranking": [
            {
                "rank": i + 1,
                "bag": r["name"],
                "robot": r["robot"],
                "unreliability": r["unreliability"],
                "reject": r["states"]["reject"],
                "r_mean": r["r_mean"],
            }
            for i, r in enumerate(ok)
        ],
        "failed": [
            {"bag": r["name"], "path": r["path"], "robot": r["robot"], "error": r["error"]}
            for r in records
            if r["status"] == "failed"
        ],
        "missing": [r["name"] for r in records if r["status"] == "missing"],
        "bags": {r["name"]: r for r in records},
    }
    if spatial is not None:
        doc["spatial"] = spatial
    return doc


# --------------------------------------------------------------------------- markdown


def _pct(x: float) -> str:
    return f"{100.0 * x:.1f}%"


def _num(x: Any, fmt: str = ".3f") -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return format(x, fmt)


def _modes(modes: dict[str, int]) -> str:
    if not modes:
        return "-"
    return ", ".join(f"{m} ({n} bag{'s' if n != 1 else ''})" for m, n in modes.items())


def _masked(x: dict[str, Any]) -> str:
    """Beams masked of the valid beams, with the share ("-" when the CSVs had no counts)."""
    valid, masked = x.get("beams_valid", 0), x.get("beams_masked", 0)
    if not valid:
        return "-"
    return f"{masked} / {valid} ({100.0 * masked / valid:.2f}%)"


def _stretch_rows(stretches: Sequence[dict[str, Any]], with_bag: bool) -> list[str]:
    head = "| " + ("bag | robot | " if with_bag else "") + "from (s into the bag) | " \
           "duration (s) | verdicts | min R | stamps (s) |"
    sep = "|" + "---|" * (7 if with_bag else 5)
    rows = [head, sep]
    for s in stretches:
        lead = f"| {s['bag']} | {s['robot']} " if with_bag else ""
        rows.append(f"{lead}| {s['offset_s']:.1f} | {s['duration_s']:.1f} | {s['n']} "
                    f"| {_num(s['min_r'])} | {s['start']:.3f}-{s['end']:.3f} |")
    return rows


def render_markdown(doc: dict[str, Any], figures: Sequence[str] = ()) -> str:
    f = doc["fleet"]
    lines = [
        "# Fleet reliability summary",
        "",
        f"{f['bags']} bags: {f['scored']} scored, {f['failed']} failed"
        + (f", {f['missing']} not scored yet" if f["missing"] else "")
        + f". {f['scans']} scans: pass {_pct(f['states']['pass'])}, degraded "
        f"{_pct(f['states']['degraded'])}, reject {_pct(f['states']['reject'])}; "
        f"{f['timeouts']} watchdog ticks (timeouts, no scan) apart; mean R {_num(f['r_mean'])}, "
        f"min R {_num(f['r_min'])} over {f['r_over'] if f['scans'] else 'no scans'}.",
        "",
        f"Mode: {_modes(f['modes'])}. Beams masked by the detectors / valid beams: "
        f"{_masked(f)} (flags in /sentinel/beams and the CSV; only `gate.mode: mask` also "
        "removes them from /scan_adapted).",
        "",
        f"Profile `{doc.get('profile') or ', '.join(f['profiles']) or '?'}`, "
        f"configuration `{doc.get('config_hash', '?')}`, "
        f"sentinel-slam {doc['sentinel_version']}. pass / degraded / reject are shares of scans "
        "and unreliability is the share of scans not passed; timeouts count the watchdog ticks "
        "(no scan arrived), which are not scans; mean / min R are over each bag's scans after "
        "its first depth frame (LiDAR-only bags: all scans); a stretch is a run of consecutive "
        "non-pass verdicts, ticks included.",
        "",
    ]
    found = f.get("findings") or {}
    what, why = detector_lines(found), cause_lines(found)
    if what or why:
        lines += ["## What was found", ""]
        lines += [f"- {x}" for x in what] or ["- no detector flagged a beam"]
        lines += [f"- {x}" for x in why]
        lines.append("")
    if doc["failed"]:
        lines += ["## Failed bags", "", "| bag | robot | error |", "|---|---|---|"]
        lines += [f"| {x['bag']} | {x['robot']} | {x['error'].replace('|', '/')} |"
                  for x in doc["failed"]]
        lines.append("")
    warned = [b for b in doc["bags"].values() if b.get("diagnosis")]
    if warned:
        lines += ["## Bags mostly not passed", ""]
        lines += [f"- {b['name']}: " + "; ".join(b["diagnosis"]) for b in warned]
        lines.append("")
    lines += [
        "## Robots",
        "",
        "| robot | bags | failed | scans | pass | degraded | reject | timeouts | mean R | "
        "min R | worst bag | mode | profile | masked / valid beams |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, r in doc["robots"].items():
        lines.append(
            f"| {name} | {r['bags']} | {r['failed']} | {r['scans']} | {_pct(r['states']['pass'])} "
            f"| {_pct(r['states']['degraded'])} | {_pct(r['states']['reject'])} | {r['timeouts']} "
            f"| {_num(r['r_mean'])} | {_num(r['r_min'])} | {r['worst_bag'] or '-'} "
            f"| {_modes(r['modes'])} | {', '.join(r['profiles']) or '-'} | {_masked(r)} |"
        )
    lines += ["", "## Bags ranked by unreliability", ""]
    ranking = doc["ranking"]
    if len(ranking) > MD_MAX_BAGS:
        lines += [f"The {MD_MAX_BAGS} least reliable of {len(ranking)} (all in fleet.json).", ""]
    lines += [
        "| rank | bag | robot | scans | pass | degraded | reject | timeouts | mean R | min R | "
        "worst stretch (s into the bag) | mode | masked / valid beams |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for item in ranking[:MD_MAX_BAGS]:
        b = doc["bags"][item["bag"]]
        worst = b["worst_stretches"][0] if b["worst_stretches"] else None
        wtxt = (f"{worst['offset_s']:.1f}-{worst['offset_s'] + worst['duration_s']:.1f}"
                if worst else "-")
        lines.append(
            f"| {item['rank']} | {b['name']} | {b['robot']} | {b['scans']} "
            f"| {_pct(b['states']['pass'])} | {_pct(b['states']['degraded'])} "
            f"| {_pct(b['states']['reject'])} | {b['timeouts']} | {_num(b['r_mean'])} "
            f"| {_num(b['r_min'])} | {wtxt} | {b.get('mode') or '-'} | {_masked(b)} |"
        )
    lines += ["", "## Worst stretches", ""]
    if f["worst_stretches"]:
        lines += _stretch_rows(f["worst_stretches"], with_bag=True)
    else:
        lines.append("No non-pass verdicts.")
    lines.append("")
    spatial = doc.get("spatial")
    if spatial:
        lines += ["## Spatial map", "", spatial_markdown(spatial), ""]
    if figures:
        lines += ["## Figures", ""]
        lines += [f"![{Path(p).stem}]({p})" for p in figures]
        lines.append("")
    return "\n".join(lines)


def spatial_markdown(spatial: dict[str, Any]) -> str:
    rows = [
        f"World `{spatial.get('world', '?')}`, poses from `{spatial.get('pose_topic', '?')}`; "
        f"{spatial.get('located', 0)} of {spatial.get('scans', 0)} scans located.",
        "",
    ]
    tiles = spatial.get("tiles") or {}
    if tiles:
        rows += ["| tile | scans | bags | mean R | pass | degraded | reject |",
                 "|---|---|---|---|---|---|---|"]
        for name, t in tiles.items():
            rows.append(
                f"| {name} | {t['scans']} | {t['bags']} | {_num(t['r_mean'])} "
                f"| {_pct(t['states']['pass'])} | {_pct(t['states']['degraded'])} "
                f"| {_pct(t['states']['reject'])} |"
            )
    return "\n".join(rows)


# --------------------------------------------------------------------------- figures

_COLORS = {"pass": "#4c9a2a", "degraded": "#e0a526", "reject": "#c0392b"}


def _stacked(
    ax: Any, labels: Sequence[str], shares: Sequence[dict[str, float]], title: str
) -> None:
    import numpy as np

    y = np.arange(len(labels))
    left = np.zeros(len(labels))
    for g in GATES:
        w = np.array([s[g] for s in shares])
        ax.barh(y, w, left=left, color=_COLORS[g], label=g)
        left += w
    ax.set_yticks(y)
    ax.set_yticklabels(labels, fontsize=7)
    ax.invert_yaxis()
    ax.set_xlim(0, 1)
    ax.set_xlabel("share of scans")
    ax.set_title(title)
    ax.legend(loc="lower right", fontsize=7)


def plot_figures(doc: dict[str, Any], fig_dir: Path) -> list[Path]:
    """ranking.png (least reliable bags), robots.png (per robot), spatial.png (with a world)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig_dir.mkdir(parents=True, exist_ok=True)
    written = []
    ranking = doc["ranking"][:FIG_MAX_BARS]
    if ranking:
        fig, ax = plt.subplots(figsize=(7, 1.2 + 0.22 * len(ranking)))
        _stacked(ax, [x["bag"] for x in ranking],
                 [doc["bags"][x["bag"]]["states"] for x in ranking],
                 "Bags ranked by unreliability")
        written.append(_save(fig, fig_dir / "ranking.png"))
        plt.close(fig)
    robots = [(k, v) for k, v in doc["robots"].items() if v["scans"]]
    if robots:
        robots.sort(key=lambda kv: -kv[1]["unreliability"])
        fig, ax = plt.subplots(figsize=(7, 1.2 + 0.3 * len(robots)))
        _stacked(ax, [k for k, _ in robots], [v["states"] for _, v in robots],
                 "Gate states per robot")
        written.append(_save(fig, fig_dir / "robots.png"))
        plt.close(fig)
    spatial = doc.get("spatial")
    if spatial and spatial.get("grid"):
        from .spatial import plot_spatial

        fig, ax = plt.subplots(figsize=(6, 6))
        plot_spatial(ax, spatial)
        written.append(_save(fig, fig_dir / "spatial.png"))
        plt.close(fig)
    return written


def _save(fig: Any, path: Path) -> Path:
    fig.tight_layout()
    with atomic_file(path, force=True, mode="wb") as fh:
        fig.savefig(fh, format="png", dpi=110)
    return path


# --------------------------------------------------------------------------- writing


def write_summary(
    out_dir: str | Path,
    jobs: Sequence[BagJob],
    meta: dict[str, Any] | None = None,
    spatial: dict[str, Any] | None = None,
    figures: bool = True,
) -> dict[str, Any]:
    """Collect the bags' records and write fleet.json, fleet.md and the figures."""
    out = Path(out_dir)
    doc = summarize(collect(jobs), meta, spatial)
    fig_paths = plot_figures(doc, out / FIGURES) if figures else []
    write_json_atomic(out / FLEET_JSON, doc)
    rel = [p.relative_to(out).as_posix() for p in fig_paths]
    with atomic_file(out / FLEET_MD, force=True) as fh:
        fh.write(render_markdown(doc, rel))
    return doc
