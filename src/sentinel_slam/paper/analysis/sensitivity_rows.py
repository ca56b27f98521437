"""The sensitivity sweep's inputs: verdict rows of the engine's runs, as columns.

Per verdict row the sweep needs what its swept constants act on (the validity v, the family's
dispersion q, the valid-beam count, R_cross) and the gate counts in force. A recording scored by
the family's own profile gives them from its verdicts as they are (``Verdict.dispersion``,
``Verdict.gate_period_ns``); the experiment's runs, scored with one profile and swept for
others too, get another variance model's q from one vectorised pass over the scans and the
counts from that family's watchdog rule replayed on the same rows.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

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
from ...core.rescoring import gate_codes, gate_counts, watchdog_periods
from ...params import Params, get_profile
from ...types import Scan, VerdictKind

__all__ = [
    "SweepRows",
    "family_counts",
    "real_recordings",
    "rows_from_bag",
    "rows_from_experiment",
    "scan_dispersion",
    "sim_columns",
]

_CHUNK_ROWS = 32
_PROBLEMS = (REASON_EMPTY, REASON_RANGES, REASON_ANGLE_MIN, REASON_INCREMENT, REASON_LIMITS,
             REASON_INTENSITIES)


@dataclass(frozen=True, eq=False)
class SweepRows:
    """Verdict rows in time order, as columns (one group = one engine run, the gate restarts).

    `q` is the dispersion of the family's variance model (+inf where undefined), `n_valid` the
    scan's valid beams (s = 0 with fewer than two), `ok` scans the engine could interpret
    (others and watchdog ticks score 0). `counts` is (rows, 2): reject_after, restore_after
    in force.
    `engine_r_geo` / `engine_r` / `engine_gate` are the engine's values at the family's own point
    (NaN / -1 where not known), for the check.
    """

    group: np.ndarray
    is_scan: np.ndarray
    v: np.ndarray
    q: np.ndarray
    n_valid: np.ndarray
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

def family_counts(scans_or_none: Sequence[Scan | None], params: Params) -> np.ndarray:
    """(rows, 2) reject_after / restore_after an engine with `params` would have in force at
    each verdict (None = a watchdog tick): its watchdog's period rule replayed on the rows,
    the counts from its gate's rule."""
    periods = (watchdog_periods(scans_or_none, params.watchdog) if Gate(params.gate).timed
               else None)
    return gate_counts(params.gate, periods, len(scans_or_none))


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
        out.append({"q": by_model[model], "n_valid": nv, "counts": family_counts(scans, params)})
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
        q=np.asarray(columns["q"], dtype=np.float64),
        n_valid=np.asarray(columns["n_valid"], dtype=np.int64),
        ok=_ok(scan, table.reason), r_cross=table.r_cross.astype(np.float64), camera=True,
        condition=table.condition.astype(str), tile=table.tile.astype(str),
        counts=np.asarray(columns["counts"], dtype=np.int64),
        engine_r_geo=(table.r_geo.astype(np.float64) if own_run else
                      (nan if engine_r_geo is None else np.asarray(engine_r_geo, np.float64))),
        engine_r=table.r.astype(np.float64) if own_run else nan,
        engine_gate=(gate_codes(table.gate) if own_run else np.full(n, -1, dtype=np.int8)),
    )

def rows_from_bag(path: str | Path, params: Params, label: str) -> SweepRows:
    """Rows of one recording scored LiDAR-only by the engine (`score_bag`) with `params`: the
    verdicts' own dispersion and gate period."""
    from ...apps.scoring import score_bag

    verdicts: list = []
    score_bag(path, None, params, lidar_only=True, on_verdict=verdicts.append, progress=False)
    n = len(verdicts)
    is_scan = np.array([v.kind is VerdictKind.SCAN for v in verdicts], dtype=bool)
    reason = np.array([v.reason for v in verdicts], dtype=str)
    ok = _ok(is_scan, reason)
    periods = np.array([v.gate_period_ns for v in verdicts], dtype=np.int64)
    return SweepRows(
        group=np.zeros(n, dtype=np.int64), is_scan=is_scan,
        v=np.array([v.validity for v in verdicts], dtype=np.float64),
        q=np.where(ok, np.array([v.dispersion for v in verdicts], dtype=np.float64), np.inf),
        n_valid=np.array([v.n_valid for v in verdicts], dtype=np.int64),
        ok=ok, r_cross=np.zeros(n), camera=False,
        condition=np.full(n, label), tile=np.full(n, ""),
        counts=gate_counts(params.gate, periods, n),
        engine_r_geo=np.array([v.r_geo for v in verdicts], dtype=np.float64),
        engine_r=np.array([v.r for v in verdicts], dtype=np.float64),
        engine_gate=gate_codes([v.gate for v in verdicts]),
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
