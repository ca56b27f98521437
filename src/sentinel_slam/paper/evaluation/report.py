"""Figures and the markdown report of the downstream evaluation.

Every `plot_*` function draws on the matplotlib `Axes` given first and returns it; nothing
calls `show()` and figures are Agg-backed (`analysis.figures.new_figure`), so this runs in
workers and tests without a display.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib.patches import Patch, Polygon

from .occupancy import MapCounts, dilate

__all__ = [
    "STREAM_COLOURS",
    "plot_arena",
    "plot_error_timeline",
    "plot_occupancy",
    "plot_trajectories",
    "render_markdown",
]

STREAM_COLOURS = {
    "truth": "#000000",
    "raw": "#d62728",
    "gated": "#1f77b4",
    "odometry": "#7f7f7f",
    "beam_oracle": "#2ca02c",
    "scan_oracle": "#9467bd",
}
STREAM_STYLES = {"odometry": "--"}
_EXTRA = ("#8c564b", "#e377c2", "#bcbd22", "#17becf", "#ff7f0e")
MAP_COLOURS = {
    "unknown": (0.82, 0.82, 0.82),
    "free": (1.0, 1.0, 1.0),
    "occupied": (0.1, 0.1, 0.1),
    "phantom": (0.89, 0.10, 0.11),
    "lost": (0.12, 0.47, 0.90),
}
FAILURE_ZONE_COLOUR = "#f6d6a8"


def stream_colour(name: str, i: int = 0) -> str:
    return STREAM_COLOURS.get(name, _EXTRA[i % len(_EXTRA)])


# ------------------------------------------------------------------------------ plots


def plot_arena(ax, walls: Sequence, tilemap=None, failure_zone: Sequence[str] = ()):
    """The arena plan: failure-zone tiles shaded, tile names, walls coloured by material."""
    from ..analysis.figures import MATERIAL_COLOURS

    if tilemap is not None:
        for name, poly in zip(tilemap.names, tilemap.polygons, strict=True):
            fz = name in failure_zone
            ax.add_patch(Polygon(poly, closed=True, facecolor=FAILURE_ZONE_COLOUR if fz
                                 else "#f4f4f4", edgecolor="white", lw=1.0, zorder=0))
            cx, cy = tilemap.centroid(name)
            ax.text(cx, cy, name, ha="center", va="center", fontsize=7, color="#999999",
                    zorder=1)
    for w in walls:
        ax.plot([w.x0, w.x1], [w.y0, w.y1], color=MATERIAL_COLOURS.get(w.material, "#333333"),
                lw=2.5, solid_capstyle="butt", zorder=3)
    ax.set_aspect("equal")
    return ax


def plot_trajectories(ax, truth: np.ndarray, estimates: Mapping[str, np.ndarray],
                      labels: Mapping[str, str] | None = None):
    """Ground truth and each stream's estimate (x, y) over the arena plan already drawn."""
    ax.plot(truth[:, 0], truth[:, 1], color=STREAM_COLOURS["truth"], lw=2.2, alpha=0.35,
            label="ground truth", zorder=4)
    for i, (name, p) in enumerate(estimates.items()):
        ax.plot(p[:, 0], p[:, 1], color=stream_colour(name, i), lw=0.9, zorder=5,
                ls=STREAM_STYLES.get(name, "-"), label=(labels or {}).get(name, name))
    return ax


def plot_error_timeline(ax, t_s: np.ndarray, errors_m: Mapping[str, np.ndarray],
                        failure: np.ndarray | None = None,
                        labels: Mapping[str, str] | None = None):
    """Translation APE over time (cm) per stream; scans in the failure zone shaded."""
    if failure is not None and failure.any():
        f = np.asarray(failure, bool)
        edges = np.flatnonzero(np.diff(np.r_[0, f.astype(np.int8), 0]))
        for a, b in zip(edges[::2], edges[1::2], strict=True):
            ax.axvspan(t_s[a], t_s[min(b, len(t_s) - 1)], color=FAILURE_ZONE_COLOUR, lw=0,
                       zorder=0)
    for i, (name, e) in enumerate(errors_m.items()):
        ax.plot(t_s, 100 * e, color=stream_colour(name, i), lw=0.9,
                ls=STREAM_STYLES.get(name, "-"), label=(labels or {}).get(name, name),
                zorder=3 if name == "odometry" else 2)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("APE translation (cm)")
    ax.set_ylim(bottom=0)
    return ax


def plot_occupancy(ax, counts: MapCounts, truth: np.ndarray, tol_cells: int = 1,
                   title: str = ""):
    """A built map: free / unknown / occupied, phantom cells red, lost wall cells blue."""
    occ = counts.occupied()
    free = counts.free()
    img = np.empty((*counts.grid.shape, 3))
    img[...] = MAP_COLOURS["unknown"]
    img[free] = MAP_COLOURS["free"]
    img[occ] = MAP_COLOURS["occupied"]
    img[occ & ~dilate(truth, tol_cells)] = MAP_COLOURS["phantom"]
    img[truth & ~dilate(occ, tol_cells)] = MAP_COLOURS["lost"]
    ax.imshow(img, origin="lower", extent=counts.grid.extent, interpolation="nearest")
    ax.set_aspect("equal")
    if title:
        ax.set_title(title, fontsize=8)
    return ax


def map_legend_handles() -> list[Patch]:
    return [Patch(color=MAP_COLOURS[k], label=k + (" (no wall within tolerance)" if k ==
                                                   "phantom" else " wall" if k == "lost"
                                                   else ""))
            for k in ("free", "unknown", "occupied", "phantom", "lost")]


# ------------------------------------------------------------------------------ markdown


def _cm(x: float | None, nd: int = 2) -> str:
    return "–" if x is None else f"{100 * x:.{nd}f}"


def _f(x: float | None, nd: int = 2) -> str:
    return "–" if x is None else f"{x:.{nd}f}"


def _pct(x: float | None) -> str:
    return "n/a" if x is None else f"{x:.0%}"


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return out


def condition_rows(cond: Mapping[str, Any], labels: Mapping[str, str]) -> list[list[str]]:
    rows = []
    for name, s in cond["streams"].items():
        m = s["map"]
        st = s["localisation_status"]
        n_reg = st.get("registered", 0)
        n_all = sum(st.values())
        same = s.get("identical_in_all_runs_to")
        label = labels.get(name, name) + (f" (= {same})" if same else "")
        rows.append([
            label, _cm(s["ape_trans_m"]["rmse"]), _cm(s["ape_trans_m"]["max"]),
            _f(s["ape_rot_deg"]["rmse"]), _cm(s["rpe_trans_m"]["rmse"]),
            "–" if m is None else _f(m["phantom_cells"], 1),
            "–" if m is None else _f(m["lost_cells"], 1),
            "–" if m is None else _f(m["iou"]),
            f"{n_reg}/{n_all}",
        ])
    return rows


def _pct_change(a: float | None, b: float | None) -> str:
    if a is None or b is None or a == 0:
        return "n/a"
    return f"{100 * (b - a) / a:+.0f}%"


def findings(summary: Mapping[str, Any]) -> list[str]:
    """Plain statements drawn from the numbers: where gating helps, where not, and why."""
    out: list[str] = []
    conds = summary["conditions"]
    for c, cd in conds.items():
        s = cd["streams"]
        if not {"raw", "gated"} <= set(s):
            continue
        g, r = s["gated"], s["raw"]
        gate = cd["gate"]
        n = sum(gate.values())
        if g.get("identical_in_all_runs_to") == "raw":
            out.append(
                f"**{c}**: the gate passed every scan ({gate.get('pass', 0)}/{n} pass, "
                f"{gate.get('degraded', 0)} degraded, {gate.get('reject', 0)} reject), so "
                "`/scan_adapted` is bit-identical to `/scan` and gating changes nothing "
                f"downstream: APE RMSE {_cm(r['ape_trans_m']['rmse'])} cm and "
                f"{_f(r['map']['phantom_cells'] if r['map'] else None, 1)} phantom cells "
                "either way.")
            continue
        ra, ga = r["ape_trans_m"]["rmse"], g["ape_trans_m"]["rmse"]
        rp = r["map"]["phantom_cells"] if r["map"] else None
        gp = g["map"]["phantom_cells"] if g["map"] else None
        verdict = ("helps" if ga <= ra and (gp or 0) <= (rp or 0) else
                   "hurts" if ga > ra and (gp or 0) >= (rp or 0) else "trades")
        st = g["localisation_status"]
        out.append(
            f"**{c}**: gating {verdict}: APE RMSE {_cm(ra)} -> {_cm(ga)} cm "
            f"({_pct_change(ra, ga)}), phantom cells {_f(rp, 1)} -> {_f(gp, 1)}, "
            f"gate {gate.get('pass', 0)} pass / {gate.get('degraded', 0)} degraded / "
            f"{gate.get('reject', 0)} reject; {st.get('few_points', 0) + st.get('no_scan', 0)}"
            " gated scans left the pose on odometry.")
    # The ways to feed SLAM side by side: raw, the paper's gate, the per-beam mask with a
    # reference map, with the robot's own map, from the robot's own evidence (no map).
    side = {"raw": "raw", "gated": "paper gate", "mask": "map-aware mask",
            "mask_own_map": "own-map mask", "mask_mapless": "map-less mask"}
    for c, cd in conds.items():
        s = cd["streams"]
        have = [k for k in side if k in s]
        if len(have) < 3 or "raw" not in have:
            continue
        cells = {key: " / ".join(_f(s[k]["map"][key], 1) if s[k]["map"] else "–"
                                 for k in have) for key in ("phantom_cells", "lost_cells")}
        out.append(
            f"**{c}, side by side** ({' / '.join(side[k] for k in have)}): APE RMSE "
            + " / ".join(_cm(s[k]["ape_trans_m"]["rmse"]) for k in have)
            + f" cm, phantom cells {cells['phantom_cells']}, lost wall cells "
            + f"{cells['lost_cells']}.")
    # What the oracle streams say a better gate could do.
    for c, cd in conds.items():
        s = cd["streams"]
        if not {"raw", "beam_oracle"} <= set(s) or c == "clean":
            continue
        r, b = s["raw"], s["beam_oracle"]
        line = (f"**{c}, oracle**: masking exactly the wrong beams gives APE RMSE "
                f"{_cm(b['ape_trans_m']['rmse'])} cm (raw {_cm(r['ape_trans_m']['rmse'])}) and "
                f"{_f(b['map']['phantom_cells'], 1)} phantom / {_f(b['map']['lost_cells'], 1)}"
                f" lost cells (raw {_f(r['map']['phantom_cells'], 1)} / "
                f"{_f(r['map']['lost_cells'], 1)})")
        if "scan_oracle" in s:
            so = s["scan_oracle"]
            st = so["localisation_status"]
            dropped = st.get("no_scan", 0)
            tot = sum(st.values())
            line += (f"; dropping every scan with >= 5% wrong beams suppresses {dropped}/{tot}"
                     f" scans and gives APE RMSE {_cm(so['ape_trans_m']['rmse'])} cm"
                     + (" (odometry alone)" if so.get("identical_in_all_runs_to") == "odometry"
                        else ""))
        out.append(line + ".")
    return out


def render_markdown(summary: Mapping[str, Any], figures: Sequence[str] = (),
                    heading_level: int = 1) -> str:
    """The evaluation report (markdown). `heading_level` 2 nests it in another report."""
    h = "#" * heading_level
    cfg = summary["config"]
    labels = {n: d["label"] for n, d in summary["streams"].items()}
    loc = cfg["localiser"]
    duration = ("the world's duration" if cfg["duration_s"] is None
                else "{:g} s a run".format(cfg["duration_s"]))
    lines = [
        f"{h} Downstream evaluation: does gating protect localisation and the map?",
        "",
        f"World `{cfg['world']}`, conditions {', '.join(cfg['conditions'])}; "
        f"{cfg['trials']} trial(s) each, seed {cfg['seed']}, {duration}; "
        f"parameter profile `{summary['profile']}`.",
        "",
        "- Localisation: scan-to-map registration with small_gicp (point-to-plane ICP of the "
        "z = 0 scan points against the map's wall normals, max correspondence "
        f"{loc['max_correspondence_m']:g} m) against the clean "
        "reference map, `/odometry/filtered` as the motion prior; a scan with nothing usable "
        "(REJECT, nothing published, too few beams) or a failed registration leaves the pose on"
        " odometry. The first pose is the known start pose.",
        f"- Reference map: {summary['reference_map']['source']} "
        f"({summary['reference_map']['points']} points).",
        f"- Maps: Karto-style counting grid ({cfg['grid_resolution_m'] * 100:g} cm cells, "
        "occupied if hits/passes > 0.1 with > 2 passes) at each stream's own estimated poses; "
        f"phantom = occupied with no true wall within {cfg['tol_cells']} cell, lost = true wall "
        f"with no occupied cell within {cfg['tol_cells']} cell, IoU on exact cells (a perfect "
        "clean run scores well below 1: range noise thickens walls to about two cells).",
        "- Streams: " + "; ".join(f"`{n}` = {d['description']}"
                                  for n, d in summary["streams"].items()) + ".",
        "",
    ]
    tg = summary.get("targets") or []
    if tg:
        lines += [f"{h}# Checks and targets", ""]
        rows = []
        for t in tg:
            if "scans_changed" in t:
                ev = (f"{t['scans_changed']} scans differ; gate "
                      + ", ".join(f"{k} {v}" for k, v in t["gate"].items()))
            elif "gated_m" in t:
                ev = (f"gated {_cm(t['gated_m'])} cm, raw {_cm(t['raw_m'])} cm, "
                      f"odometry {_cm(t['odometry_m'])} cm")
            else:
                ev = (f"raw {_f(t['raw_cells'], 1)}, gated {_f(t['gated_cells'], 1)} cells, "
                      f"reduction {_pct(t['reduction'])}")
            met = "n/a" if t["met"] is None else ("met" if t["met"] else "**not met**")
            rows.append([t["condition"], t["target"], ev, met])
        lines += [*_table(["condition", "target", "numbers", "verdict"], rows), ""]
    mechanisms = (
        "Mechanisms: a DEGRADED scan is registered and mapped with N(0, 5 cm) noise on every "
        "valid beam, its bad beams included, so it blurs walls and the match without removing "
        "a ghost; a REJECT scan is dropped whole, so the pose runs on odometry (the "
        "`odometry` row shows how fast that drifts) and the good beams go with the bad. "
        "Neither removes only the wrong beams, which is what the beam-mask oracle does.")
    lines += [f"{h}# Findings", "", *(f"- {f}" for f in findings(summary)),
              f"- {mechanisms}", ""]
    header = ["stream", "APE RMSE (cm)", "APE max (cm)", "APE rot RMSE (deg)",
              "RPE 1 s (cm)", "phantom cells", "lost wall cells", "wall IoU", "registered"]
    for c, cd in summary["conditions"].items():
        gate = cd["gate"]
        lines += [f"{h}# {c}", "",
                  f"{cd['runs']} run(s), {cd['scans']} scans; gate: "
                  + ", ".join(f"{k} {v}" for k, v in gate.items()) + ".", ""]
        lines += [*_table(header, condition_rows(cd, labels)), ""]
        tiles = None
        for s in cd["streams"].values():
            tiles = list(s.get("tiles", {}))
            break
        if tiles:
            rows = []
            for name, s in cd["streams"].items():
                rows.append([labels.get(name, name)] + [
                    _cm(s["tiles"].get(t, {}).get("ape_trans_m", {}).get("rmse"), 1)
                    for t in tiles])
            lines += ["APE RMSE per tile (cm):", ""]
            lines += [*_table(["stream", *tiles], rows), ""]
        for f in figures:
            if f.endswith(f"_{c}.png"):
                lines += [f"![{f}]({f})", ""]
    t = summary.get("timing_s", {})
    if t:
        lines += [f"Compute: {t.get('total', 0):.0f} s over all runs (simulate "
                  f"{t.get('simulate', 0):.0f} s, localise {t.get('localise', 0):.0f} s, map "
                  f"{t.get('map', 0):.0f} s).", ""]
    return "\n".join(lines)
