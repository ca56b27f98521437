"""Sensitivity of the results to the hand-set weights and thresholds.

The paper set alpha, beta, var_max and the gate thresholds by hand and left a formal sensitivity
analysis as future work. Here every setting of a grid is scored at once, without re-running the
engine: per scan, R_geo and R are closed-form in quantities that do not depend on the swept
parameters,

    s     = max(0, 1 - q / limit)      (0 with fewer than two valid beams)
    R_geo = min(alpha * v + (1 - alpha) * s, 1)
    R     = min(beta * R_geo + (1 - beta) * R_cross, 1)     (R = R_geo without a camera)

where v is the validity ratio, q the variance model's dispersion (var(b) in m^2 against var_max
for the paper's absolute model, var(ln b) against rel_var_max for the deployment profile's log
model) and R_cross the held cross-modal score. v, q and R_cross come from the engine's own
verdicts; a watchdog verdict scores 0 everywhere. The gate's hysteresis is replayed for every
setting in one pass over the verdicts, with the frame counts the engine had in force at each
verdict (fixed counts, or counts derived from seconds and the scan period).

Each *family* is a profile (its variance model, watchdog and hysteresis) with alpha, the
variance limit, beta, pass_above and reject_below swept. Per setting:

- separation: clean Min / glass Min of the per-tile mean R_geo (the paper's 3.8x measure);
- AUROC per failure condition: P(a failure-zone scan of the condition has a lower R than a
  failure-zone scan of clean; ties count half), on the simulated arena;
- real-building false-alarm share: the share of a real, clean recording's scans the gate does
  not pass (LiDAR-only, as a robot without a camera would run).

The closed form and the gate replay are the core's (:mod:`sentinel_slam.core.rescoring`, the
same formulas and gate rules as the engine) and are checked against the engine at each
family's own point on every verdict (`checks` in the result), so a drift shows in the report.
The per-row inputs are built in :mod:`.sensitivity_rows`, the report's section and figure in
:mod:`.sensitivity_report`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ...core.rescoring import PASS, fuse_rows, r_geo_rows, replay_gate
from ...params import Params
from .sensitivity_report import (
    headline,
    one_at_a_time,
    report_lines,
    sensitivity_columns,
    sensitivity_figure,
    write_figure,
)
from .sensitivity_rows import (
    SweepRows,
    family_counts,
    real_recordings,
    rows_from_bag,
    rows_from_experiment,
    scan_dispersion,
    sim_columns,
)
from .tiles import FAILURE_ZONE

__all__ = [
    "FAMILIES",
    "Grid",
    "SweepRows",
    "family_counts",
    "headline",
    "one_at_a_time",
    "r_geo_grid",
    "r_grid",
    "real_recordings",
    "replay_gate",
    "report_lines",
    "rows_from_bag",
    "rows_from_experiment",
    "scan_dispersion",
    "sensitivity_columns",
    "sensitivity_figure",
    "sim_columns",
    "sweep",
    "write_figure",
    "zone_not_passed",
]

FAMILIES: tuple[str, ...] = ("paper", "deployment")


@dataclass(frozen=True)
class Grid:
    """The values swept; each family's own value is added when the grid lacks it."""

    alpha: tuple[float, ...] = (0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9)
    var_max: tuple[float, ...] = (0.5, 1.0, 2.0, 4.0, 8.0)             # m^2, absolute model
    rel_var_max: tuple[float, ...] = (0.8, 1.6, 3.2, 6.4, 12.8)        # -, log / relative
    beta: tuple[float, ...] = (0.5, 0.69, 0.85, 1.0)
    pass_above: tuple[float, ...] = (0.5, 0.6, 0.7, 0.8)
    reject_below: tuple[float, ...] = (0.2, 0.3, 0.4)

    def axes(self, params: Params) -> dict[str, np.ndarray]:
        """The five axes for a family (its limit axis follows its variance model)."""
        g = params.geometric
        absolute = g.variance_model == "absolute"
        own = {"alpha": g.alpha, "limit": g.var_max if absolute else g.rel_var_max,
               "beta": params.fusion.beta, "pass_above": params.gate.pass_above,
               "reject_below": params.gate.reject_below}
        values = {"alpha": self.alpha, "limit": self.var_max if absolute else self.rel_var_max,
                  "beta": self.beta, "pass_above": self.pass_above,
                  "reject_below": self.reject_below}
        return {k: np.array(sorted(set(v) | {own[k]}), dtype=np.float64)
                for k, v in values.items()}


def own_point(params: Params) -> dict[str, float]:
    g = params.geometric
    return {"alpha": g.alpha,
            "limit": g.var_max if g.variance_model == "absolute" else g.rel_var_max,
            "beta": params.fusion.beta, "pass_above": params.gate.pass_above,
            "reject_below": params.gate.reject_below}


# ------------------------------------------------------------------------------ kernels


def r_geo_grid(rows: SweepRows, alpha: np.ndarray, limit: np.ndarray) -> np.ndarray:
    """(A, L, rows) R_geo for every alpha and limit."""
    with np.errstate(divide="ignore"):
        return r_geo_rows(rows.v, rows.q, rows.n_valid, alpha=alpha[:, None, None],
                          limit=limit[None, :, None], scored=rows.ok)


def r_grid(rows: SweepRows, r_geo: np.ndarray, beta: np.ndarray) -> np.ndarray:
    """(..., B, rows) R for every beta (R = R_geo, repeated, without a camera)."""
    if not rows.camera:
        return np.repeat(r_geo[..., None, :], beta.size, axis=-2)
    return fuse_rows(r_geo[..., None, :], rows.r_cross, beta[:, None], rows.is_scan)

def zone_not_passed(rows: SweepRows, r_own_beta: np.ndarray, pass_above: np.ndarray,
                    reject_below: np.ndarray, settings: np.ndarray, own: int | None = None,
                    chunk: int = 8) -> tuple[dict[str, np.ndarray], int | None]:
    """Share of each failure condition's failure-zone scans the gate did not pass, per setting.

    `r_own_beta` is (A, L, T) R at one beta; `settings` (S, 4) indices (alpha, limit, pass,
    reject). Every run (group) restarts the gate; `chunk` runs (consecutive rows) are replayed
    at once for all settings. With `own` (the row of `settings` that is the family's own point)
    the replayed states there are compared with the engine's: the count of differing states,
    or None when the engine's states are not known.
    """
    zone = rows.is_scan & np.isin(rows.tile, FAILURE_ZONE)
    conds = list(dict.fromkeys(rows.condition[zone & (rows.condition != "clean")].tolist()))
    num = {c: np.zeros(len(settings)) for c in conds}
    den = dict.fromkeys(conds, 0)
    mismatches = 0 if own is not None and (rows.engine_gate >= 0).any() else None
    pa, rb = pass_above[settings[:, 2]], reject_below[settings[:, 3]]
    # rows of each run are consecutive (the group id counts the runs in time order)
    firsts = np.flatnonzero(np.concatenate([[True], rows.group[1:] != rows.group[:-1]]))
    bounds = [*firsts[::chunk].tolist(), len(rows)]
    for k in range(len(bounds) - 1):
        sl = slice(bounds[k], bounds[k + 1])
        r = r_own_beta[settings[:, 0], settings[:, 1], sl]
        states = replay_gate(r, pa, rb, rows.counts[sl], rows.group[sl])
        if mismatches is not None:
            known = rows.engine_gate[sl] >= 0
            mismatches += int(np.count_nonzero(states[own][known] != rows.engine_gate[sl][known]))
        for c in conds:
            z = zone[sl] & (rows.condition[sl] == c)
            if z.any():
                num[c] += (states[:, z] != PASS).sum(axis=1)
                den[c] += int(z.sum())
    return {c: num[c] / den[c] for c in conds if den[c]}, mismatches


def _auc_lower(failure: np.ndarray, clean: np.ndarray) -> np.ndarray:
    """Row-wise P(failure < clean) + 0.5 P(equal) for (K, F) and (K, C) score blocks."""
    k = failure.shape[0]
    out = np.full(k, math.nan)
    if failure.shape[1] == 0 or clean.shape[1] == 0:
        return out
    for i in range(k):
        c = np.sort(clean[i])
        right = np.searchsorted(c, failure[i], side="right")
        left = np.searchsorted(c, failure[i], side="left")
        out[i] = ((c.size - right).sum() + 0.5 * (right - left).sum()) / (
            failure.shape[1] * c.size)
    return out

# ------------------------------------------------------------------------------ the sweep


def _tile_min(r_geo: np.ndarray, rows: SweepRows, cond: str) -> np.ndarray:
    """(A, L) smallest per-tile mean R_geo of condition `cond` (NaN without scans)."""
    sel = rows.is_scan & (rows.condition == cond) & (rows.tile != "")
    tiles = np.unique(rows.tile[sel])
    if tiles.size == 0:
        return np.full(r_geo.shape[:2], np.nan)
    means = np.stack([r_geo[..., sel & (rows.tile == t)].mean(axis=-1) for t in tiles], -1)
    return means.min(axis=-1)


def sweep(families: Mapping[str, tuple[Params, SweepRows | None, Mapping[str, SweepRows]]],
          grid: Grid | None = None) -> dict[str, Any]:
    """Score every grid setting of every family.

    `families` maps a family name to (its profile, the simulated arena's rows or None, the
    real recordings' rows by building). Returns a JSON-ready document: per family the axes,
    the family's own point, arrays of separation [A, L], AUROC per condition [A, L, B] and the
    false-alarm share per building [A, L, P, J], and the checks against the engine.
    """
    grid = grid or Grid()
    doc: dict[str, Any] = {"families": {}, "grid": {k: list(v) for k, v in vars(grid).items()}}
    for name, (params, sim, real) in families.items():
        axes = grid.axes(params)
        own = own_point(params)
        alpha, limit, beta = axes["alpha"], axes["limit"], axes["beta"]
        pa, rb = axes["pass_above"], axes["reject_below"]
        fam: dict[str, Any] = {
            "profile": params.profile_label,
            "variance_model": params.geometric.variance_model,
            "limit_name": "var_max" if params.geometric.variance_model == "absolute"
            else "rel_var_max",
            "axes": {k: v.tolist() for k, v in axes.items()}, "own": own,
            "checks": {},
        }
        idx = {k: int(np.flatnonzero(axes[k] == own[k])[0]) for k in own}
        if sim is not None and len(sim):
            rg = r_geo_grid(sim, alpha, limit)                    # (A, L, T)
            clean_min = _tile_min(rg, sim, "clean")
            glass_min = _tile_min(rg, sim, "glass")
            with np.errstate(divide="ignore", invalid="ignore"):
                sep = np.where(glass_min > 0, clean_min / glass_min, np.nan)
            fam["separation"] = _nan_list(sep)
            rr = r_grid(sim, rg, beta)                            # (A, L, B, T)
            zone = sim.is_scan & np.isin(sim.tile, FAILURE_ZONE)
            clean_z = zone & (sim.condition == "clean")
            aucs = {}
            for cond in dict.fromkeys(sim.condition[sim.condition != "clean"].tolist()):
                f = zone & (sim.condition == cond)
                if not f.any() or not clean_z.any():
                    continue
                flat = rr.reshape(-1, rr.shape[-1])
                aucs[cond] = _nan_list(_auc_lower(flat[:, f], flat[:, clean_z])
                                       .reshape(rr.shape[:3]))
            fam["auroc"] = aucs
            # The gate replay over every run costs most of the sweep, so it covers the settings
            # the report shows: every gate setting at the own alpha and limit, and every alpha
            # and limit at the own gate (others stay NaN in the grid).
            settings = _settings(alpha.size, limit.size, pa, rb)
            own_ix = np.array([idx["alpha"], idx["limit"], idx["pass_above"],
                               idx["reject_below"]])
            shown = ((settings[:, :2] == own_ix[:2]).all(axis=1)
                     | (settings[:, 2:] == own_ix[2:]).all(axis=1))
            settings = settings[shown]
            own_row = int(np.flatnonzero((settings == own_ix).all(axis=1))[0])
            shares, mism = zone_not_passed(sim, rr[:, :, idx["beta"]], pa, rb, settings, own_row)
            fam["zone_not_passed"] = {c: _nan_list(_full(v, settings, alpha.size, limit.size,
                                                         pa.size, rb.size))
                                      for c, v in shares.items()}
            if mism is not None:
                fam["checks"]["sim_gate_mismatches"] = mism
            own_rg = rg[idx["alpha"], idx["limit"]]
            known = np.isfinite(sim.engine_r_geo)
            fam["checks"]["sim_r_geo_max_abs_diff"] = _maxdiff(own_rg, sim.engine_r_geo, known)
            own_r = rr[idx["alpha"], idx["limit"], idx["beta"]]
            known_r = np.isfinite(sim.engine_r)
            fam["checks"]["sim_r_max_abs_diff"] = _maxdiff(own_r, sim.engine_r, known_r)
        fa: dict[str, Any] = {}
        for building, rows in real.items():
            rg = r_geo_grid(rows, alpha, limit)                   # (A, L, T); LiDAR-only: R
            a_n, l_n, t_n = rg.shape
            settings = _settings(a_n, l_n, pa, rb)
            r_seq = rg[settings[:, 0], settings[:, 1]]
            states = replay_gate(r_seq, pa[settings[:, 2]], rb[settings[:, 3]], rows.counts,
                                 rows.group)
            share = (states[:, rows.is_scan] != PASS).mean(axis=1)
            full = _full(share, settings, a_n, l_n, pa.size, rb.size)
            fa[building] = {"scans": int(rows.is_scan.sum()), "not_passed": _nan_list(full)}
            at = np.flatnonzero((settings == [idx["alpha"], idx["limit"], idx["pass_above"],
                                              idx["reject_below"]]).all(axis=1))[0]
            fam["checks"][f"{building}_r_geo_max_abs_diff"] = _maxdiff(
                rg[idx["alpha"], idx["limit"]], rows.engine_r_geo, np.ones(t_n, bool))
            fam["checks"][f"{building}_gate_mismatches"] = int(
                np.count_nonzero(states[at] != rows.engine_gate))
        fam["false_alarm"] = fa
        doc["families"][name] = fam
    doc["headline"] = headline(doc)
    return doc


def _settings(a_n: int, l_n: int, pa: np.ndarray, rb: np.ndarray) -> np.ndarray:
    """(S, 4) index rows (alpha, limit, pass_above, reject_below) of the valid gate settings
    (reject_below below pass_above)."""
    return np.array([(a, li, p, j) for a in range(a_n) for li in range(l_n)
                     for p in range(pa.size) for j in range(rb.size) if rb[j] < pa[p]],
                    dtype=np.int64)


def _full(values: np.ndarray, settings: np.ndarray, *shape: int) -> np.ndarray:
    out = np.full(shape, np.nan)
    out[settings[:, 0], settings[:, 1], settings[:, 2], settings[:, 3]] = values
    return out


def _maxdiff(a: np.ndarray, b: np.ndarray, mask: np.ndarray) -> float | None:
    return float(np.max(np.abs(a[mask] - b[mask]))) if mask.any() else None


def _nan_list(a: np.ndarray) -> Any:
    """Nested lists of floats with None for NaN (strict JSON)."""
    a = np.asarray(a, dtype=np.float64)
    return np.where(np.isfinite(a), a, None).tolist()
