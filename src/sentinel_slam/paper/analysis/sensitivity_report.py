"""The sensitivity sweep read back: one-at-a-time rows, the report's section, the figure."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.patches import Rectangle

__all__ = [
    "headline",
    "one_at_a_time",
    "report_lines",
    "sensitivity_columns",
    "sensitivity_figure",
    "write_figure",
]


# ------------------------------------------------------------------------------ reading


def _at(arr: Any, *ix: int) -> float | None:
    for i in ix:
        if arr is None:
            return None
        arr = arr[i]
    return arr


def one_at_a_time(fam: Mapping[str, Any]) -> list[dict[str, Any]]:
    """Rows varying one parameter at a time around the family's own point: the parameter, its
    value, separation, AUROC per condition and the false-alarm share per building."""
    axes, own = fam["axes"], fam["own"]
    base = {k: axes[k].index(own[k]) for k in own}
    rows = []
    for key in ("alpha", "limit", "beta", "pass_above", "reject_below"):
        for j, value in enumerate(axes[key]):
            ix = dict(base, **{key: j})
            ok = axes["reject_below"][ix["reject_below"]] < axes["pass_above"][ix["pass_above"]]
            rows.append({
                "parameter": fam["limit_name"] if key == "limit" else key,
                "value": value,
                "own": j == base[key],
                "separation": _at(fam.get("separation"), ix["alpha"], ix["limit"]),
                "auroc": {c: _at(a, ix["alpha"], ix["limit"], ix["beta"])
                          for c, a in (fam.get("auroc") or {}).items()},
                "not_passed": {b: (_at(d["not_passed"], ix["alpha"], ix["limit"],
                                       ix["pass_above"], ix["reject_below"]) if ok else None)
                               for b, d in (fam.get("false_alarm") or {}).items()},
                # the sweep replays the simulated gate at the family's own beta only
                "zone_not_passed": {c: (_at(d, ix["alpha"], ix["limit"], ix["pass_above"],
                                            ix["reject_below"])
                                        if ok and ix["beta"] == base["beta"] else None)
                                    for c, d in (fam.get("zone_not_passed") or {}).items()},
            })
    return rows


def headline(doc: Mapping[str, Any]) -> str:
    """One sentence for the report's summary: the best glass AUROC and clean separation over
    the grid against each family's own, and the own points' real-building false alarms."""
    parts = []
    for name, fam in doc["families"].items():
        own = fam["own"]
        ax = fam["axes"]
        ia, il = ax["alpha"].index(own["alpha"]), ax["limit"].index(own["limit"])
        sep = fam.get("separation")
        bits = []
        if sep is not None:
            vals = [x for row in sep for x in row if x is not None]
            if vals and sep[ia][il] is not None:
                bits.append(f"separation {sep[ia][il]:.2f}× at its own point, at most "
                            f"{max(vals):.2f}× over the grid")
        fa = fam.get("false_alarm") or {}
        if fa:
            ip, ij = ax["pass_above"].index(own["pass_above"]), \
                ax["reject_below"].index(own["reject_below"])
            bits.append("real-building false alarms " + ", ".join(
                f"{b} {100 * d['not_passed'][ia][il][ip][ij]:.0f} %" for b, d in fa.items()))
        if bits:
            parts.append(f"`{name}` " + "; ".join(bits))
    return ("; ".join(parts) + ".") if parts else ""


# ------------------------------------------------------------------------------ output


def report_lines(doc: Mapping[str, Any] | None, figure: str | None = None) -> list[str]:
    """The report's sensitivity section (markdown lines)."""
    lines = ["## Sensitivity of the hand-set weights and thresholds", ""]
    if not doc:
        return [*lines, "Not run.", ""]
    lines += [
        "The paper set alpha, beta, var_max and the gate thresholds by hand. Every setting of a "
        "grid is scored in one pass over the verdicts of this experiment (R_geo and R are "
        "closed-form in each scan's validity, dispersion and R_cross; the gate's hysteresis is "
        "replayed per setting) and over real, clean building recordings scored LiDAR-only. "
        "Each family keeps its profile's variance model, watchdog and hysteresis. The table "
        "varies one parameter at a time around the family's own point (**bold**); the figure "
        "shows alpha against the variance limit. Separation = clean Min / glass Min of the "
        "per-tile R_geo (paper 3.8×); AUROC = P(a failure-zone scan of the condition has a "
        "lower R than one of clean); failure zone not passed = share of a condition's "
        "failure-zone scans the gate did not pass (what the gate catches; at the family's beta); "
        "not passed = share of a real building's clean scans the gate did not pass (its false "
        "alarms).", ""]
    if doc.get("real_note"):
        lines += [str(doc["real_note"]), ""]
    for name, fam in doc["families"].items():
        conds = list(fam.get("auroc") or {})
        blds = list(fam.get("false_alarm") or {})
        lines += [f"### Family `{name}` ({fam['variance_model']} variance model, limit "
                  f"{fam['limit_name']})", ""]
        zconds = list(fam.get("zone_not_passed") or {})
        header = ["parameter", "value", "separation", *[f"AUROC {c}" for c in conds],
                  *([f"failure zone not passed ({' / '.join(zconds)})"] if zconds else []),
                  *[f"not passed {b}" for b in blds]]
        rows = []
        for r in one_at_a_time(fam):
            val = f"{r['value']:g}"
            rows.append([r["parameter"], f"**{val}**" if r["own"] else val,
                         _fmt(r["separation"], "×"),
                         *[_fmt(r["auroc"].get(c)) for c in conds],
                         *([_shares([r["zone_not_passed"].get(c) for c in zconds])]
                           if zconds else []),
                         *[_pct(r["not_passed"].get(b)) for b in blds]])
        lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        lines += ["| " + " | ".join(r) + " |" for r in rows]
        lines += [""]
        checks = fam.get("checks") or {}
        if checks:
            lines += ["Check against the engine at the family's own point: "
                      + "; ".join(_check_text(k, v) for k, v in checks.items() if v is not None)
                      + ".", ""]
    if figure:
        lines += [f"![sensitivity]({figure})", ""]
    return lines


def _check_text(key: str, value: float | int) -> str:
    """'R_geo on intel-lab: largest difference 0.0e+00' / 'gate states on aces3: 0 differ'."""
    sep = next(x for x in ("_r_geo_", "_r_max_", "_gate_") if x in key)
    where = key.partition(sep)[0]
    where = "the simulated arena" if where == "sim" else where
    if key.endswith("gate_mismatches"):
        return f"gate states on {where}: {value} differ"
    score = "R" if sep == "_r_max_" else "R_geo"
    return f"{score} on {where}: largest difference {value:.1e}"


def _fmt(x: float | None, unit: str = "") -> str:
    return "–" if x is None else f"{x:.3f}{unit}"


def _shares(xs: Sequence[float | None]) -> str:
    """'0 / 3 / 12 / 40 %' ('–' where a value is not computed)."""
    if all(x is None for x in xs):
        return "–"
    return " / ".join("–" if x is None else f"{100 * x:.0f}" for x in xs) + " %"


def _pct(x: float | None) -> str:
    return "–" if x is None else f"{100 * x:.1f} %"


def _family_panels(fam: Mapping[str, Any]) -> list[tuple[str, Any, str, Any]]:
    """(title, data or None, colour map, limits) of a family's three panels."""
    ax_v = fam["axes"]
    own = fam["own"]
    ib, ip, ij = (ax_v["beta"].index(own["beta"]), ax_v["pass_above"].index(own["pass_above"]),
                  ax_v["reject_below"].index(own["reject_below"]))
    panels: list[tuple[str, Any, str, Any]] = []
    sep = fam.get("separation")
    panels.append(("separation clean/glass Min", None if sep is None else _arr(sep),
                   "viridis", None))
    aucs = fam.get("auroc") or {}
    if aucs:
        worst = np.nanmin(np.stack([_arr(a)[:, :, ib] for a in aucs.values()]), axis=0)
        panels.append((f"worst AUROC ({', '.join(aucs)}), beta {own['beta']:g}", worst,
                       "viridis", (0.5, 1.0)))
    else:
        panels.append(("AUROC", None, "viridis", (0.5, 1.0)))
    fa = fam.get("false_alarm") or {}
    if fa:
        worst_fa = np.nanmax(np.stack([_arr(d["not_passed"])[:, :, ip, ij]
                                       for d in fa.values()]), axis=0)
        panels.append((f"real false alarms, worst of {len(fa)} (gate "
                       f"{own['pass_above']:g}/{own['reject_below']:g})", worst_fa,
                       "magma_r", (0.0, 1.0)))
    else:
        panels.append(("real false alarms", None, "magma_r", (0.0, 1.0)))
    return [(t, d if d is not None and np.isfinite(d).any() else None, c, lim)
            for t, d, c, lim in panels]


def _kept_columns(rows: Sequence[Sequence[tuple[str, Any, str, Any]]]) -> list[int]:
    """The panel columns with data in some family (an empty column is dropped and named in
    the figure's footnote instead); at least the first."""
    n = len(rows[0]) if rows else 0
    keep = [k for k in range(n) if any(r[k][1] is not None for r in rows)]
    return keep or [0]


def sensitivity_columns(doc: Mapping[str, Any]) -> int:
    """How many panel columns the figure draws (for its width)."""
    return len(_kept_columns([_family_panels(f) for f in doc["families"].values()]))


def sensitivity_figure(fig, doc: Mapping[str, Any]) -> None:
    """Per family (a row): heat maps over alpha x variance limit of the separation, the
    worst-condition AUROC (at the family's beta) and the worst building's false-alarm share
    (at the family's gate thresholds); the family's own point is starred, the other profile's
    ringed when it lies in the same family."""
    fams = list(doc["families"].items())
    rows = [_family_panels(fam) for _name, fam in fams]
    keep = _kept_columns(rows)
    axes = fig.subplots(len(fams), len(keep), squeeze=False)
    dropped = sorted({rows[0][k][0].split(",")[0] for k in range(len(rows[0])) if k not in keep})
    for row, (name, fam), panels in zip(axes, fams, rows, strict=True):
        ax_v = fam["axes"]
        own = fam["own"]
        a_n, l_n = len(ax_v["alpha"]), len(ax_v["limit"])
        panels = [panels[k] for k in keep]
        for ax, (title, data, cmap, lim) in zip(row, panels, strict=True):
            ax.set_title(f"{name}: {title}", fontsize=8)
            if data is None:  # this family has none where another has: say why
                ax.text(0.5, 0.5, _empty_reason(title, doc), ha="center", va="center",
                        fontsize=7, wrap=True, transform=ax.transAxes)
                ax.set_xticks([])
                ax.set_yticks([])
                continue
            vmin, vmax = lim if lim else (np.nanmin(data), np.nanmax(data))
            im = ax.imshow(data, origin="lower", aspect="auto", cmap=cmap, vmin=vmin, vmax=vmax)
            for i in range(a_n):
                for j in range(l_n):
                    v = data[i, j]
                    if np.isfinite(v):
                        ax.text(j, i, f"{100 * v:.0f}%" if "false" in title else f"{v:.2f}",
                                ha="center", va="center", fontsize=5.5,
                                color=_text_colour(im.cmap(im.norm(v))))
            ax.set_xticks(range(l_n), [f"{x:g}" for x in ax_v["limit"]], fontsize=6)
            ax.set_yticks(range(a_n), [f"{x:g}" for x in ax_v["alpha"]], fontsize=6)
            ax.set_xlabel(fam["limit_name"] + (" [m²]" if fam["limit_name"] == "var_max"
                                               else ""), fontsize=7)
            ax.set_ylabel("alpha", fontsize=7)
            # The profile's own cell is outlined (not covered), so its number stays readable;
            # the title says so once (a legend per panel would sit on the next row's title).
            jx, iy = ax_v["limit"].index(own["limit"]), ax_v["alpha"].index(own["alpha"])
            ax.add_patch(Rectangle((jx - 0.5, iy - 0.5), 1, 1, fill=False, ec="#e41a1c",
                                   lw=1.6))
            fig.colorbar(im, ax=ax, shrink=0.8).ax.tick_params(labelsize=6)
    fig.suptitle("Sensitivity over alpha and the variance limit\n(other parameters at the "
                 "profile's values; red outline: the profile's own point)", fontsize=9)
    if dropped:  # a footnote the constrained layout makes room for
        import textwrap

        note = "Not drawn: " + "; ".join(f"{t} ({_empty_reason(t, doc)})" for t in dropped)
        width = max(40, int(fig.get_figwidth() * 16))  # ~16 characters per inch at 7 pt
        fig.supxlabel("\n".join(textwrap.wrap(note, width)), fontsize=7)


def write_figure(doc: Mapping[str, Any], out_dir: str | Path) -> str:
    """figures/sensitivity.png under `out_dir`; the path relative to it."""
    from .figures import new_figure, save_figure

    out = Path(out_dir) / "figures"
    out.mkdir(parents=True, exist_ok=True)
    fig = new_figure(3.7 * sensitivity_columns(doc), 3.0 * len(doc["families"]) + 0.8)
    sensitivity_figure(fig, doc)
    save_figure(fig, out / "sensitivity.png")
    return "figures/sensitivity.png"


def _empty_reason(title: str, doc: Mapping[str, Any]) -> str:
    if "false" in title:
        return doc.get("real_note") or "no real recording given"
    return "the clean and glass conditions were not both run"


def _text_colour(rgba: Sequence[float]) -> str:
    """Black on light cells, white on dark ones (relative luminance of the cell colour)."""
    r, g, b = rgba[:3]
    return "black" if 0.2126 * r + 0.7152 * g + 0.0722 * b > 0.45 else "white"


def _arr(nested: Any) -> np.ndarray:
    return np.array(nested, dtype=np.float64)  # None -> nan
