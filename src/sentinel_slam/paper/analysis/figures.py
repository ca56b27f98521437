"""Figures of the experiment: reliability map, time series, scan view.

Every `plot_*` function draws on a matplotlib `Axes` given first and returns it; none calls
`show()`. `new_figure` builds an Agg-backed Figure without pyplot, so nothing here needs a
display or touches global pyplot state (safe in worker processes and tests).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.patches import Patch, Polygon

from .aggregate import PASS_ABOVE, REJECT_BELOW, ConditionStats, state_of
from .scan_view import ScanView
from .tiles import TileMap

__all__ = [
    "MATERIAL_COLOURS",
    "STATE_COLOURS",
    "ScanView",
    "Wall",
    "new_figure",
    "plot_arena_map",
    "plot_gate_series",
    "plot_r_geo_series",
    "plot_reliability_grid",
    "plot_scan_view",
    "save_figure",
    "spans_of",
    "threshold_label",
    "zoom_limits",
]

STATE_COLOURS = {"pass": "#5cb85c", "noise": "#f0c419", "reject": "#d9534f", None: "#d0d0d0"}
MATERIAL_COLOURS = {
    "opaque": "#333333",
    "cardboard": "#333333",
    "wall": "#333333",
    "glass": "#1f9bd1",
    "acrylic": "#1f9bd1",
    "mirror": "#8e44ad",
    "foil": "#e67e22",
    "shining": "#e67e22",
}
BEAM_COLOURS = {
    "agree": "#2e8b57",
    "disagree": "#ff7f0e",
    "uncompared": "#7f7f7f",
    "invalid": "#d62728",
}


@dataclass(frozen=True)
class Wall:
    """A wall segment in the world frame (metres) and its material name."""

    x0: float
    y0: float
    x1: float
    y1: float
    material: str = "opaque"


def new_figure(width_in: float, height_in: float, dpi: int = 120) -> Figure:
    """An Agg-backed figure (no pyplot, no display)."""
    fig = Figure(figsize=(width_in, height_in), dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig: Figure, path: str | Path) -> None:
    fig.savefig(path)


def _fmt(v: float | None) -> str:
    """Two decimals without the leading zero, as the paper prints its table ("–": no scan)."""
    if v is None:
        return "–"
    text = f"{v:.2f}"
    if text in (f"{PASS_ABOVE:.2f}", f"{REJECT_BELOW:.2f}"):
        text = f"{v:.3f}"  # on a state threshold two decimals would hide which side it is
    return text[1:] if text.startswith("0.") else text


def plot_reliability_grid(
    ax,
    stats: Mapping[str, ConditionStats],
    tiles: Sequence[str],
    paper: Mapping[str, Mapping[str, float]] | None = None,
):
    """Conditions x tiles, cells coloured by detection state, our R_geo printed (the paper's
    value underneath in small print when given), like the paper's Fig. 5 grid."""
    conds = list(stats)
    for i, cond in enumerate(conds):
        vals = stats[cond].values()
        for j, tile in enumerate(tiles):
            v = vals.get(tile)
            ax.add_patch(
                Polygon(
                    [(j, i), (j + 1, i), (j + 1, i + 1), (j, i + 1)],
                    closed=True, facecolor=STATE_COLOURS[state_of(v)], edgecolor="white", lw=2,
                )
            )
            ax.text(j + 0.5, i + 0.42, _fmt(v), ha="center", va="center", fontsize=10,
                    weight="bold")
            p = (paper or {}).get(cond, {}).get(tile)
            if p is not None:
                ax.text(j + 0.56, i + 0.78, f"paper {_fmt(p)}", ha="center", va="center",
                        fontsize=6.5, color="#333333")
                # The paper's state as a small swatch, so disagreements stand out.
                ax.add_patch(Polygon(
                    [(j + 0.08, i + 0.72), (j + 0.2, i + 0.72), (j + 0.2, i + 0.84),
                     (j + 0.08, i + 0.84)], closed=True, facecolor=STATE_COLOURS[state_of(p)],
                    edgecolor="#333333", lw=0.5))
    ax.set_xlim(0, len(tiles))
    ax.set_ylim(len(conds), 0)
    ax.set_xticks(np.arange(len(tiles)) + 0.5, list(tiles))
    ax.set_yticks(np.arange(len(conds)) + 0.5, conds)
    ax.tick_params(length=0)
    for s in ax.spines.values():
        s.set_visible(False)
    ax.set_aspect("equal")
    return ax


def state_legend_handles() -> list[Patch]:
    return [
        Patch(color=STATE_COLOURS["pass"], label=f"analysis pass (R_geo > {PASS_ABOVE:.2f})"),
        Patch(color=STATE_COLOURS["noise"],
              label=f"analysis noise ({REJECT_BELOW:.2f}–{PASS_ABOVE:.2f})"),
        Patch(color=STATE_COLOURS["reject"], label=f"analysis reject (< {REJECT_BELOW:.2f})"),
        Patch(color=STATE_COLOURS[None], label="no scan"),
    ]


def _draw_walls(ax, walls: Sequence[Wall], lw: float = 2.5, zorder: int = 3) -> None:
    for w in walls:
        ax.plot([w.x0, w.x1], [w.y0, w.y1], color=MATERIAL_COLOURS.get(w.material, "#333333"),
                lw=lw, solid_capstyle="butt", zorder=zorder)


def plot_arena_map(
    ax,
    tilemap: TileMap,
    walls: Sequence[Wall],
    stats: ConditionStats,
    path_xy: np.ndarray | None = None,
    highlight: Sequence[str] = (),
):
    """One condition on the arena plan: tiles coloured by state with their R_geo and name;
    the `highlight` tiles (the failure zone) are outlined with a dashed line."""
    vals = stats.values()
    for name, poly in zip(tilemap.names, tilemap.polygons, strict=True):
        v = vals.get(name)
        ax.add_patch(Polygon(poly, closed=True, facecolor=STATE_COLOURS[state_of(v)],
                             edgecolor="white", lw=1.5, zorder=1))
        cx, cy = tilemap.centroid(name)
        ax.text(cx, cy + 0.08, name, ha="center", va="center", fontsize=7, color="#222222",
                zorder=4)
        ax.text(cx, cy - 0.08, _fmt(v), ha="center", va="center", fontsize=9, weight="bold",
                zorder=4)
        if name in highlight:
            shrunk = poly + 0.06 * (np.array([cx, cy]) - poly)
            ax.add_patch(Polygon(shrunk, closed=True, fill=False, edgecolor="#222222", lw=0.9,
                                 ls="--", zorder=2))
    if path_xy is not None and len(path_xy):
        ax.plot(path_xy[:, 0], path_xy[:, 1], color="#ffffff", lw=0.8, ls=":", zorder=2)
    _draw_walls(ax, walls)
    ax.set_aspect("equal")
    ax.set_title(stats.condition, fontsize=10)
    ax.set_xticks([])
    ax.set_yticks([])
    for s in ax.spines.values():
        s.set_visible(False)
    return ax


def zoom_limits(*series: np.ndarray | None, pad_frac: float = 0.12, min_span: float = 0.1,
                bounds: tuple[float, float] = (-0.02, 1.02),
                outlier_share: float = 0.005) -> tuple[float, float]:
    """y-limits that show the data, not the whole [0, 1] score range.

    The window spans the finite values of all `series` from the `outlier_share` quantile to the
    1 - `outlier_share` quantile (so a handful of isolated values, such as the first scan's
    R_cross before any depth frame, cannot flatten everything else; the plots mark values left
    out at the window's edge), padded by `pad_frac` of the span, at least `min_span` wide and
    within `bounds`. `bounds` itself when there is no finite value.
    """
    vals = [np.asarray(x, dtype=np.float64).ravel() for x in series if x is not None]
    v = np.concatenate(vals) if vals else np.zeros(0)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return bounds
    lo, hi = (float(x) for x in np.quantile(v, [outlier_share, 1.0 - outlier_share]))
    pad = max(pad_frac * (hi - lo), (min_span - (hi - lo)) / 2.0, 0.0)
    lo, hi = lo - pad, hi + pad
    # Against a bound, keep the span by shifting the window rather than cutting it.
    if lo < bounds[0]:
        hi, lo = min(bounds[1], hi + bounds[0] - lo), bounds[0]
    if hi > bounds[1]:
        lo, hi = max(bounds[0], lo - (hi - bounds[1])), bounds[1]
    return lo, hi


def _outside_marks(ax, t_s: np.ndarray, ys: Sequence[np.ndarray | None],
                   ylim: tuple[float, float]) -> None:
    """Values outside the zoomed window as small triangles on its edge, counted in the legend."""
    t = np.asarray(t_s, dtype=np.float64)
    below = np.zeros(t.shape, bool)
    above = np.zeros(t.shape, bool)
    for y in ys:
        if y is None:
            continue
        y = np.asarray(y, dtype=np.float64)
        below |= y < ylim[0]
        above |= y > ylim[1]
    span = ylim[1] - ylim[0]
    for mask, y0, marker, word in ((below, ylim[0] + 0.03 * span, "v", "below"),
                                   (above, ylim[1] - 0.03 * span, "^", "above")):
        if mask.any():
            ax.plot(t[mask], np.full(mask.sum(), y0), marker, color="#222222", ms=3.5, ls="",
                    label=f"{int(mask.sum())} value(s) {word} the view", zorder=5)


def spans_of(t_s: np.ndarray, tiles: np.ndarray, names: Sequence[str]) -> list[tuple[float, float]]:
    """(start, end) times of the stretches whose tile (or phase) is one of `names`; a stretch
    ends at the next verdict's time (at the last verdict's for the final one)."""
    inside = np.isin(np.asarray(tiles).astype(str), list(names))
    if not inside.any():
        return []
    edges = np.flatnonzero(np.diff(np.concatenate([[0], inside.astype(np.int8), [0]])))
    t = np.asarray(t_s, dtype=np.float64)
    return [(float(t[a]), float(t[min(b, t.size - 1)])) for a, b in zip(edges[::2], edges[1::2],
                                                                         strict=True)]


def threshold_label(kind: str, name: str, value: float, ylim: tuple[float, float]) -> str:
    """Legend text of one threshold line, saying when the zoomed view leaves it out."""
    where = (" (below the view)" if value < ylim[0] else " (above the view)" if value > ylim[1]
             else "")
    op = ">" if name == "pass" else "<"
    return f"{kind}: {name} {op} {value:g}{where}"


def _tile_marks(ax, t_s: np.ndarray, tiles: np.ndarray, names: bool) -> None:
    """A dashed line at every tile change; the tile names over their stretches when `names`."""
    if not len(t_s):
        return
    change = np.flatnonzero(tiles[1:] != tiles[:-1]) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [len(t_s)]])
    for k, (a, b) in enumerate(zip(starts, ends, strict=True)):
        if k > 0:
            ax.axvline(t_s[a], color="#555555", lw=0.6, ls="--", zorder=1)
        if names and tiles[a]:
            ax.text((t_s[a] + t_s[b - 1]) / 2, 1.02, str(tiles[a]), ha="center",
                    va="bottom", fontsize=7, transform=ax.get_xaxis_transform())
    ax.set_xlim(t_s[0], t_s[-1])


def _shade(ax, spans: Sequence[tuple[float, float]], label: str) -> None:
    for k, (a, b) in enumerate(spans):
        ax.axvspan(a, b, color="#9e9e9e", alpha=0.16, lw=0, zorder=0,
                   label=label if k == 0 else None)


def plot_r_geo_series(
    ax,
    t_s: np.ndarray,
    r_geo: np.ndarray,
    tiles: np.ndarray,
    watchdog: np.ndarray | None = None,
    failure_zone: Sequence[str] = (),
    others_r_geo: Sequence[tuple[np.ndarray, np.ndarray]] = (),
    zone_label: str = "failure zone",
):
    """R_geo against time with the *analysis* states (pass > 0.90, reject < 0.55) as the one
    threshold set of this axis, zoomed to the data; the failure zone's stretches shaded, tile
    boundaries dashed and tile names on top. `others_r_geo` are (t, r_geo) of other trials,
    drawn faintly behind (and counted in the zoom)."""
    lo, hi = zoom_limits(r_geo, *[g for _, g in others_r_geo])
    _shade(ax, spans_of(t_s, tiles, failure_zone), zone_label)
    for t_o, g_o in others_r_geo:
        ax.plot(t_o, g_o, color="#1f77b4", lw=0.5, alpha=0.18)
    ax.plot(t_s, r_geo, color="#1f77b4", lw=1.3, label="R_geo")
    if watchdog is not None and np.any(watchdog):
        ax.plot(t_s[watchdog], np.clip(np.zeros(np.count_nonzero(watchdog)), lo, hi), "kx",
                ms=4, label="watchdog (timeout)")
    _outside_marks(ax, t_s, [r_geo], (lo, hi))
    for name, thr, col in (("pass", PASS_ABOVE, STATE_COLOURS["pass"]),
                           ("reject", REJECT_BELOW, STATE_COLOURS["reject"])):
        ax.axhline(thr, color=col, lw=1.0, ls="-.",
                   label=threshold_label("analysis", name, thr, (lo, hi)))
    _tile_marks(ax, t_s, tiles, names=True)
    ax.set_ylim(lo, hi)
    ax.set_ylabel("R_geo")
    return ax


def plot_gate_series(
    ax,
    t_s: np.ndarray,
    r: np.ndarray,
    r_cross: np.ndarray | None,
    tiles: np.ndarray,
    gate_thresholds: tuple[float, float],
    watchdog: np.ndarray | None = None,
    failure_zone: Sequence[str] = (),
    zone_label: str = "failure zone",
):
    """Fused R (and R_cross) against time with the *gate* thresholds (pass above, reject
    below) as the one threshold set of this axis, zoomed to the data; the failure zone shaded."""
    lo, hi = zoom_limits(r, r_cross)
    _shade(ax, spans_of(t_s, tiles, failure_zone), zone_label)
    if r_cross is not None:
        ax.plot(t_s, r_cross, color="#ff7f0e", lw=0.9, alpha=0.85, label="R_cross")
    ax.plot(t_s, r, color="#2ca02c", lw=1.1, label="R (fused; what the gate sees)")
    if watchdog is not None and np.any(watchdog):
        ax.plot(t_s[watchdog], np.clip(r[watchdog], lo, hi), "kx", ms=4,
                label="watchdog (timeout)")
    _outside_marks(ax, t_s, [r, r_cross], (lo, hi))
    for name, thr in zip(("pass", "reject"), gate_thresholds, strict=True):
        ax.axhline(thr, color="#444444", lw=0.9, ls=":" if name == "pass" else "--",
                   label=threshold_label("gate", name, thr, (lo, hi)))
    _tile_marks(ax, t_s, tiles, names=False)
    ax.set_ylim(lo, hi)
    ax.set_xlabel("time since start of run [s]")
    ax.set_ylabel("R, R_cross")
    return ax


def plot_scan_view(ax, view: ScanView, walls: Sequence[Wall], invalid_len_m: float = 0.6):
    """The scan drawn over the world: each beam's end point coloured by what SENTINEL made of it
    (valid and agreeing with the depth camera, valid but disagreeing, valid but outside the
    camera's view, invalid). Invalid beams have no end point, so a short ray shows their
    direction. Beams whose first surface was a failure material are ringed; the camera's
    horizontal field of view is shaded."""
    x0, y0 = view.laser_xy
    ang = view.laser_yaw + view.angles
    c, s = np.cos(ang), np.sin(ang)
    rng = np.asarray(view.ranges, dtype=np.float64)
    valid = np.asarray(view.valid, dtype=bool)
    compared = np.asarray(view.compared, dtype=bool) & valid
    agree = np.asarray(view.agree, dtype=bool) & compared
    classes = {
        "invalid": ~valid,
        "uncompared": valid & ~compared,
        "disagree": compared & ~agree,
        "agree": agree,
    }
    _draw_walls(ax, walls, lw=2.0, zorder=2)
    if view.camera_hfov_rad is not None:
        half = view.camera_hfov_rad / 2
        reach = 3.5
        arc = np.linspace(view.camera_yaw - half, view.camera_yaw + half, 30)
        cx, cy = view.camera_xy
        ax.fill(np.r_[cx, cx + reach * np.cos(arc)], np.r_[cy, cy + reach * np.sin(arc)],
                color="#2e8b57", alpha=0.07, lw=0, zorder=1, label="depth camera view")
    inv = classes["invalid"]
    if np.any(inv):
        segs = np.stack(
            [np.column_stack([np.full(inv.sum(), x0), np.full(inv.sum(), y0)]),
             np.column_stack([x0 + invalid_len_m * c[inv], y0 + invalid_len_m * s[inv]])],
            axis=1,
        )
        ax.add_collection(LineCollection(segs, colors=BEAM_COLOURS["invalid"], lw=0.4,
                                         alpha=0.5, zorder=4))
    labels = {
        "agree": "valid, agrees with depth",
        "disagree": "valid, disagrees with depth",
        "uncompared": "valid, not compared (outside camera view)",
        "invalid": f"invalid: no return (ray drawn {invalid_len_m:.1f} m)",
    }
    for name in ("uncompared", "agree", "disagree"):
        m = classes[name]
        ax.scatter(x0 + rng[m] * c[m], y0 + rng[m] * s[m], s=4, color=BEAM_COLOURS[name],
                   label=f"{labels[name]}: {np.count_nonzero(m)}", zorder=5, lw=0)
    ax.plot([], [], color=BEAM_COLOURS["invalid"], lw=1,
            label=f"{labels['invalid']}: {np.count_nonzero(inv)}")
    if view.failure is not None:
        f = np.asarray(view.failure, dtype=bool) & valid
        ax.scatter(x0 + rng[f] * c[f], y0 + rng[f] * s[f], s=14, facecolors="none",
                   edgecolors="#1f3fbf", lw=0.5, zorder=6,
                   label=f"beam met a failure surface first: {int(np.sum(view.failure))}")
    ax.plot([x0], [y0], "o", ms=4, color="black", zorder=7, label="laser")
    ax.annotate("", xy=(x0 + 0.25 * np.cos(view.laser_yaw), y0 + 0.25 * np.sin(view.laser_yaw)),
                xytext=(x0, y0), arrowprops={"arrowstyle": "->", "lw": 1.2}, zorder=7)
    xs = [w.x0 for w in walls] + [w.x1 for w in walls]
    ys = [w.y0 for w in walls] + [w.y1 for w in walls]
    if xs:
        pad = 0.15
        ax.set_xlim(min(xs) - pad, max(xs) + pad)
        ax.set_ylim(min(ys) - pad, max(ys) + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    return ax


def material_legend_handles(walls: Sequence[Wall]) -> list[Patch]:
    seen: dict[str, str] = {}
    for w in walls:
        seen.setdefault(w.material, MATERIAL_COLOURS.get(w.material, "#333333"))
    return [Patch(color=col, label=f"wall: {m}") for m, col in seen.items()]
