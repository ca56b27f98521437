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

The closed form is checked against the engine at each family's own point on every verdict
(`checks` in the result), so a drift between this module and the engine shows in the report.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.patches import Rectangle

from ...core.gate import Gate
from ...core.geometric import (
    REASON_ANGLE_MIN,
    REASON_EMPTY,
    REASON_INCREMENT,
    REASON_INTENSITIES,
    REASON_LIMITS,
    REASON_RANGES,
    effective_limits,
    geometric_rows_full,
    scan_problem,
)
from ...core.watchdog import Watchdog
from ...params import Params, get_profile
from ...types import GateState, Scan, VerdictKind
from .tiles import FAILURE_ZONE

__all__ = [
    "FAMILIES",
    "Grid",
    "SweepRows",
    "gate_counts",
    "real_recordings",
    "replay_gate",
    "report_lines",
    "rows_from_bag",
    "rows_from_experiment",
    "scan_dispersion",
    "sensitivity_figure",
    "sim_columns",
    "sweep",
    "write_figure",
]

FAMILIES: tuple[str, ...] = ("paper", "deployment")
_CHUNK_ROWS = 32
# Gate states as small integers for the vectorised replay.
_PASS, _DEGRADED, _REJECT = 0, 1, 2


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


@dataclass(frozen=True, eq=False)
class SweepRows:
    """Verdict rows in time order, as columns (one group = one engine run, the gate restarts).

    `q` is the dispersion of the family's variance model (+inf where undefined), `two` marks
    scans with at least two valid beams, `ok` scans the engine could interpret (others and
    watchdog ticks score 0). `counts` is (rows, 2): reject_after, restore_after in force.
    `engine_r_geo` / `engine_r` / `engine_gate` are the engine's values at the family's own point
    (NaN / -1 where not known), for the check.
    """

    group: np.ndarray
    is_scan: np.ndarray
    v: np.ndarray
    q: np.ndarray
    two: np.ndarray
    ok: np.ndarray
    r_cross: np.ndarray
    camera: bool
    condition: np.ndarray
    tile: np.ndarray
    counts: np.ndarray
    engine_r_geo: np.ndarray
    engine_r: np.ndarray
    engine_gate: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int8))

    def __len__(self) -> int:
        return int(self.group.shape[0])


# ------------------------------------------------------------------------------ inputs


def scan_dispersion(scans: Sequence[Scan], model: str, params: Params | None = None
                    ) -> tuple[np.ndarray, np.ndarray]:
    """(q, n_valid) per scan for variance model `model`, by the engine's kernel (NaN q for a
    scan the engine cannot interpret)."""
    g = (params or get_profile("paper")).geometric
    q = np.full(len(scans), np.nan)
    nv = np.zeros(len(scans), dtype=np.int64)
    groups: dict[int, list[int]] = {}
    for i, sc in enumerate(scans):
        if not scan_problem(sc, g):
            groups.setdefault(int(sc.ranges.shape[0]), []).append(i)
    for idx in groups.values():
        # blocks of the batch scorer's size keep the float64 temporaries in cache
        for k in range(0, len(idx), _CHUNK_ROWS):
            rows = np.asarray(idx[k:k + _CHUNK_ROWS])
            x = np.stack([scans[i].ranges for i in rows]).astype(np.float64)
            lims = np.array([effective_limits(scans[i], g) for i in rows])
            out = geometric_rows_full(x, lims[:, :1], lims[:, 1:], g.alpha, 1.0,
                                      variance_model=model)
            q[rows], nv[rows] = out[5], out[3]
    return q, nv


def gate_counts(scans_or_none: Sequence[Scan | None], params: Params) -> np.ndarray:
    """(rows, 2) reject_after / restore_after in force at each verdict (None = a watchdog
    tick), stepping the engine's own Watchdog and Gate as the engine does: the counts are set
    from the nominal period before each verdict, the scan is shown to the watchdog after."""
    gate, wd = Gate(params.gate), Watchdog(params.watchdog)
    out = np.empty((len(scans_or_none), 2), dtype=np.int64)
    for i, sc in enumerate(scans_or_none):
        if gate.timed:
            gate.set_period_ns(wd.nominal_period_ns())
        out[i] = gate.reject_after, gate.restore_after
        if sc is not None:
            wd.on_scan(sc)
    return out


_GATE_CODE = {GateState.PASS: _PASS, GateState.DEGRADED: _DEGRADED, GateState.REJECT: _REJECT,
              "pass": _PASS, "degraded": _DEGRADED, "reject": _REJECT}
_PROBLEMS = (REASON_EMPTY, REASON_RANGES, REASON_ANGLE_MIN, REASON_INCREMENT, REASON_LIMITS,
             REASON_INTENSITIES)


def sim_columns(verdicts: Sequence[Any], families: Sequence[Params]) -> list[dict[str, Any]]:
    """What the sweep needs from one run beyond its verdict table, per family (in the order of
    `families`): the dispersion q and valid-beam count per verdict row, and the gate counts in
    force. The absolute model's q is the verdicts' own variance; another model costs one
    vectorised pass over the scans."""
    scans = [v.scan if v.kind is VerdictKind.SCAN else None for v in verdicts]
    is_scan = np.array([sc is not None for sc in scans], dtype=bool)
    nv = np.array([v.n_valid if sc is not None else 0 for v, sc in zip(verdicts, scans,
                                                                      strict=True)],
                  dtype=np.int64)
    out: list[dict[str, Any]] = []
    by_model: dict[str, np.ndarray] = {
        "absolute": np.where(is_scan, [v.variance for v in verdicts], np.inf)}
    scan_list = [sc for sc in scans if sc is not None]
    for params in families:
        model = params.geometric.variance_model
        if model not in by_model:
            q = np.full(len(scans), np.inf)
            q[is_scan] = scan_dispersion(scan_list, model, params)[0]
            by_model[model] = np.where(np.isnan(q), np.inf, q)
        out.append({"q": by_model[model], "n_valid": nv, "counts": gate_counts(scans, params)})
    return out


def _ok(is_scan: np.ndarray, reason: np.ndarray) -> np.ndarray:
    """Scans the engine could interpret (the others score 0)."""
    reason = reason.astype(str)
    bad = np.zeros(reason.shape, dtype=bool)
    for p in _PROBLEMS:
        bad |= np.char.find(reason, p) >= 0
    return is_scan & ~bad


def rows_from_experiment(table, columns: Mapping[str, np.ndarray], params: Params,
                         engine_r_geo: np.ndarray | None = None,
                         own_run: bool = True) -> SweepRows:
    """Rows of the experiment's verdict table (gate restarted per condition and trial).

    `columns` holds the family's "q", "n_valid" and "counts" per row (:func:`sim_columns`,
    concatenated in table order). `own_run`: the table was scored with this family's profile,
    so its R_geo, R and gate are the engine's values at the family's own point; otherwise
    `engine_r_geo` (e.g. the compared profiles' R_geo) is the only reference.
    """
    n = len(table)
    scan = ~table.watchdog
    key = np.char.add(np.char.add(table.condition.astype(str), "/"), table.trial.astype(str))
    change = np.concatenate([[True], key[1:] != key[:-1]]) if n else np.zeros(0, dtype=bool)
    nan = np.full(n, np.nan)
    return SweepRows(
        group=np.cumsum(change) - 1, is_scan=scan, v=table.validity.astype(np.float64),
        q=np.asarray(columns["q"], dtype=np.float64), two=np.asarray(columns["n_valid"]) >= 2,
        ok=_ok(scan, table.reason), r_cross=table.r_cross.astype(np.float64), camera=True,
        condition=table.condition.astype(str), tile=table.tile.astype(str),
        counts=np.asarray(columns["counts"], dtype=np.int64),
        engine_r_geo=(table.r_geo.astype(np.float64) if own_run else
                      (nan if engine_r_geo is None else np.asarray(engine_r_geo, np.float64))),
        engine_r=table.r.astype(np.float64) if own_run else nan,
        engine_gate=(np.array([_GATE_CODE[str(g)] for g in table.gate], dtype=np.int8)
                     if own_run else np.full(n, -1, dtype=np.int8)),
    )


def rows_from_bag(path: str | Path, params: Params, label: str) -> SweepRows:
    """Rows of one recording scored LiDAR-only by the engine (`score_bag`) with `params`."""
    from ...apps.scoring import score_bag

    verdicts: list = []
    score_bag(path, None, params, lidar_only=True, on_verdict=verdicts.append, progress=False)
    cols = sim_columns(verdicts, [params])[0]
    n = len(verdicts)
    is_scan = np.array([v.kind is VerdictKind.SCAN for v in verdicts], dtype=bool)
    reason = np.array([v.reason for v in verdicts], dtype=str)
    return SweepRows(
        group=np.zeros(n, dtype=np.int64), is_scan=is_scan,
        v=np.array([v.validity for v in verdicts], dtype=np.float64),
        q=cols["q"], two=cols["n_valid"] >= 2,
        ok=_ok(is_scan, reason), r_cross=np.zeros(n), camera=False,
        condition=np.full(n, label), tile=np.full(n, ""), counts=cols["counts"],
        engine_r_geo=np.array([v.r_geo for v in verdicts], dtype=np.float64),
        engine_r=np.array([v.r for v in verdicts], dtype=np.float64),
        engine_gate=np.array([_GATE_CODE[v.gate] for v in verdicts], dtype=np.int8),
    )


def real_recordings(root: str | Path) -> dict[str, Path]:
    """Building name -> bag for a folder of recordings (each sub-folder or .mcap / .db3 file
    one building), or for a single bag."""
    root = Path(root)
    if (root / "metadata.yaml").exists() or root.suffix in (".mcap", ".db3", ".bag"):
        return {root.stem: root}
    found = {}
    for child in sorted(root.iterdir()) if root.is_dir() else ():
        if child.is_dir() and (child / "metadata.yaml").exists():
            found[child.name] = child
        elif child.suffix in (".mcap", ".db3", ".bag"):
            found[child.stem] = child
    return found


# ------------------------------------------------------------------------------ kernels


def r_geo_grid(rows: SweepRows, alpha: np.ndarray, limit: np.ndarray) -> np.ndarray:
    """(A, L, rows) R_geo for every alpha and limit."""
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        s = np.where(rows.two[None, :], np.maximum(0.0, 1.0 - rows.q[None, :] / limit[:, None]),
                     0.0)                                                      # (L, rows)
    a = alpha[:, None, None]
    r = np.minimum(a * rows.v[None, None, :] + (1.0 - a) * s[None, :, :], 1.0)
    return np.where(rows.ok[None, None, :], r, 0.0)


def r_grid(rows: SweepRows, r_geo: np.ndarray, beta: np.ndarray) -> np.ndarray:
    """(..., B, rows) R for every beta (R = R_geo, repeated, without a camera)."""
    if not rows.camera:
        return np.repeat(r_geo[..., None, :], beta.size, axis=-2)
    b = beta[:, None]
    r = np.minimum(b * r_geo[..., None, :] + (1.0 - b) * rows.r_cross, 1.0)
    return np.where(rows.is_scan, r, 0.0)


def replay_gate(r: np.ndarray, pass_above: np.ndarray, reject_below: np.ndarray,
                counts: np.ndarray, group: np.ndarray | None = None) -> np.ndarray:
    """The gate's hysteresis for many settings at once.

    `r` is (S, T): each setting's R sequence; `pass_above` / `reject_below` are (S,);
    `counts` (T, 2) the reject_after / restore_after in force at each step, or (K, T, 2) for
    K different runs side by side (sequence i uses counts[i % K]); `group` (T,) restarts the
    gate where it changes. Returns (S, T) int8 states (0 pass, 1 degraded, 2 reject), step
    for step the rules of :class:`sentinel_slam.core.gate.Gate`.
    """
    # time-major copies: each step reads and writes one contiguous row, not a strided column
    r = np.ascontiguousarray(np.where(np.isfinite(r), r, 0.0).T)
    t_n, s_n = r.shape
    out = np.empty((t_n, s_n), dtype=np.int8)
    state = np.zeros(s_n, dtype=np.int8)
    low = np.zeros(s_n, dtype=np.int64)
    high = np.zeros(s_n, dtype=np.int64)
    restart = (np.concatenate([[False], group[1:] != group[:-1]]) if group is not None
               else np.zeros(t_n, bool))
    if counts.ndim == 3:  # per run: spread to every sequence once, time-major
        reps = s_n // counts.shape[0]
        rej_all = np.tile(counts[:, :, 0].T.astype(np.int32), (1, reps))
        rest_all = np.tile(counts[:, :, 1].T.astype(np.int32), (1, reps))
    for t in range(t_n):
        if restart[t]:
            state[:] = _PASS
            low[:] = 0
            high[:] = 0
        x = r[t]
        if counts.ndim == 2:
            rej_after, rest_after = counts[t]
        else:
            rej_after, rest_after = rej_all[t], rest_all[t]
        # Invariants of the Gate: `low` is 0 while in REJECT (reset on entering, untouched
        # inside), `high` is 0 outside REJECT (reset on leaving and on entering).
        in_rej = state == _REJECT
        hi = x > pass_above
        lo = x < reject_below
        high = np.where(in_rej & hi, high + 1, 0)
        leave = high >= rest_after
        low = np.where(lo & ~in_rej, low + 1, 0)
        enter = low >= rej_after
        state = np.where(in_rej, np.where(leave, _PASS, _REJECT),
                         np.where(enter, _REJECT, np.where(hi, _PASS, _DEGRADED))).astype(np.int8)
        low[enter] = 0
        high[leave] = 0
        out[t] = state
    return out.T


def zone_not_passed(rows: SweepRows, r_own_beta: np.ndarray, pass_above: np.ndarray,
                    reject_below: np.ndarray, settings: np.ndarray, own: int | None = None,
                    chunk: int = 8) -> tuple[dict[str, np.ndarray], int | None]:
    """Share of each failure condition's failure-zone scans the gate did not pass, per setting.

    `r_own_beta` is (A, L, T) R at one beta; `settings` (S, 4) indices (alpha, limit, pass,
    reject). Every run (group) restarts the gate; `chunk` runs are replayed side by side for all
    settings at once. With `own` (the row of `settings` that is the family's own point) the
    replayed states there are compared with the engine's: the count of differing states, or
    None when the engine's states are not known.
    """
    zone = rows.is_scan & np.isin(rows.tile, FAILURE_ZONE)
    conds = list(dict.fromkeys(rows.condition[zone & (rows.condition != "clean")].tolist()))
    num = {c: np.zeros(len(settings)) for c in conds}
    den = dict.fromkeys(conds, 0)
    mismatches = 0 if own is not None and (rows.engine_gate >= 0).any() else None
    groups = np.unique(rows.group)
    pa, rb = pass_above[settings[:, 2]], reject_below[settings[:, 3]]
    for start in range(0, groups.size, chunk):
        idx = [np.flatnonzero(rows.group == g) for g in groups[start:start + chunk]]
        k_n, t_n = len(idx), max(ix.size for ix in idx)
        r = np.ones((len(settings), k_n, t_n))  # padding after a run's end is never read
        counts = np.empty((k_n, t_n, 2), dtype=np.int64)
        for k, ix in enumerate(idx):
            r[:, k, :ix.size] = r_own_beta[:, :, ix][settings[:, 0], settings[:, 1]]
            counts[k, :ix.size] = rows.counts[ix]
            counts[k, ix.size:] = rows.counts[ix[-1]]
        states = replay_gate(r.reshape(-1, t_n), np.repeat(pa, k_n), np.repeat(rb, k_n),
                             counts).reshape(len(settings), k_n, t_n)
        for k, ix in enumerate(idx):
            st = states[:, k, :ix.size]
            if mismatches is not None:
                known = rows.engine_gate[ix] >= 0
                mismatches += int(np.count_nonzero(st[own][known] != rows.engine_gate[ix][known]))
            z = zone[ix]
            cond = str(rows.condition[ix[0]])
            if cond in num and z.any():
                num[cond] += (st[:, z] != _PASS).sum(axis=1)
                den[cond] += int(z.sum())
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
            share = (states[:, rows.is_scan] != _PASS).mean(axis=1)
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
