"""The verdicts of a stream as one columnar table: a numpy array per field, one row per verdict.

Rows are scans and watchdog ticks in time order, exactly as a :class:`~.engine.Engine` (or
:func:`~.batch.score_batch`) emits them. Columns travel between processes as a handful of
buffers and aggregate in milliseconds where 30,000 :class:`~..types.Verdict` objects would not;
:meth:`VerdictTable.verdicts` turns rows back into objects when one is needed.

The table holds the scores and counts of every verdict; a verdict's per-beam mask and its
detector results are not columns (their count is: `n_masked`). Tagging columns that belong to
one use (the paper's condition, trial and tile) live with that use, around this table. The file
form is the per-scan CSV's, owned by :mod:`sentinel_slam.records`.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, fields

import numpy as np

from ..types import GateState, Scan, Verdict, VerdictKind

__all__ = ["COUNT_FIELDS", "SCORE_FIELDS", "VerdictTable", "as_column"]

SCORE_FIELDS: tuple[str, ...] = ("r_geo", "r_cross", "r", "validity", "variance")
COUNT_FIELDS: tuple[str, ...] = ("n_beams", "n_valid", "n_compare", "n_agree", "n_masked")


def as_column(value: Iterable | object | None, n: int, dtype: object, fill: object
              ) -> np.ndarray:
    """`value` as an (n,) column of `dtype`: an array-like as it is, a scalar repeated, None
    `fill` repeated (text keeps its width: ``"pass"`` is not cut to one character)."""
    a = np.asarray(fill if value is None else value, dtype=dtype)
    return np.full(n, a, dtype=a.dtype) if a.ndim == 0 else a


@dataclass(frozen=True, eq=False)
class VerdictTable:
    """Columns of equal length, one row per verdict.

    `stamp_ns` is the verdict's stamp in integer nanoseconds; scores are float64, counts int64;
    `gate` and `reason` are numpy unicode arrays (`gate` holds the :class:`GateState` values);
    `watchdog` marks watchdog ticks (no scan). `adapted` is None unless requested, else one
    entry per row: the /scan_adapted ranges, None where nothing is published.
    """

    stamp_ns: np.ndarray
    r_geo: np.ndarray
    r_cross: np.ndarray
    r: np.ndarray
    validity: np.ndarray
    variance: np.ndarray
    n_beams: np.ndarray
    n_valid: np.ndarray
    n_compare: np.ndarray
    n_agree: np.ndarray
    n_masked: np.ndarray
    gate: np.ndarray
    reason: np.ndarray
    watchdog: np.ndarray
    adapted: tuple[np.ndarray | None, ...] | None = None

    def __post_init__(self) -> None:
        n = len(self.stamp_ns)
        for f in fields(self):
            col = getattr(self, f.name)
            if col is not None and len(col) != n:
                raise ValueError(f"column {f.name} has {len(col)} rows, not {n}")

    def __len__(self) -> int:
        return len(self.stamp_ns)

    @property
    def is_scan(self) -> np.ndarray:
        """Rows that are scans (not watchdog ticks)."""
        return ~self.watchdog

    @property
    def scan_index(self) -> np.ndarray:
        """Each row's position among the table's scan rows (for :func:`~.batch.score_batch`,
        the index of the input scan); -1 for a watchdog tick."""
        return np.where(self.watchdog, -1, np.cumsum(~self.watchdog) - 1).astype(np.int64)

    # -- building ----------------------------------------------------------------------------

    @classmethod
    def from_columns(cls, **cols: Iterable | None) -> VerdictTable:
        """Build from array-likes (`stamp_ns` required; a scalar broadcasts): missing scores
        and counts are 0, a missing gate "pass", reason "", watchdog False."""
        n = len(np.asarray(cols["stamp_ns"]))

        def get(name: str, dtype: object, fill: object) -> np.ndarray:
            return as_column(cols.get(name), n, dtype, fill)

        adapted = cols.get("adapted")
        return cls(
            stamp_ns=get("stamp_ns", np.int64, 0),
            **{c: get(c, np.float64, 0.0) for c in SCORE_FIELDS},
            **{c: get(c, np.int64, 0) for c in COUNT_FIELDS},
            gate=get("gate", np.str_, GateState.PASS.value),
            reason=get("reason", np.str_, ""),
            watchdog=get("watchdog", bool, False),
            adapted=None if adapted is None else tuple(adapted),
        )

    @classmethod
    def from_verdicts(cls, verdicts: Sequence[Verdict], *, with_adapted: bool = False
                      ) -> VerdictTable:
        """The columns of engine verdicts (`with_adapted` keeps their /scan_adapted ranges)."""
        n = len(verdicts)

        def text(values: list[str]) -> np.ndarray:
            return np.asarray(values) if values else np.zeros(0, np.str_)

        return cls.from_columns(
            stamp_ns=np.fromiter((v.stamp_ns for v in verdicts), np.int64, n),
            **{c: np.fromiter((getattr(v, c) for v in verdicts), np.float64, n)
               for c in SCORE_FIELDS},
            **{c: np.fromiter((getattr(v, c) for v in verdicts), np.int64, n)
               for c in COUNT_FIELDS},
            gate=text([v.gate.value for v in verdicts]),
            reason=text([v.reason for v in verdicts]),
            watchdog=np.fromiter((v.kind is VerdictKind.WATCHDOG for v in verdicts), bool, n),
            adapted=[v.adapted for v in verdicts] if with_adapted else None,
        )

    @classmethod
    def empty(cls) -> VerdictTable:
        return cls.from_columns(stamp_ns=np.zeros(0, np.int64))

    @classmethod
    def concat(cls, tables: Sequence[VerdictTable]) -> VerdictTable:
        """Rows of `tables` stacked in the given order (`adapted` kept only if all have it)."""
        if not tables:
            return cls.empty()
        cols = {f.name: np.concatenate([getattr(t, f.name) for t in tables])
                for f in fields(cls) if f.name != "adapted"}
        if all(t.adapted is not None for t in tables):
            cols["adapted"] = tuple(a for t in tables for a in t.adapted)  # type: ignore[union-attr]
        return cls(**cols)

    # -- reading -----------------------------------------------------------------------------

    def select(self, mask: np.ndarray) -> VerdictTable:
        """Rows where `mask` is True (or at the given indices), order kept."""
        cols = {f.name: getattr(self, f.name)[mask] for f in fields(self) if f.name != "adapted"}
        if self.adapted is not None:
            cols["adapted"] = tuple(self.adapted[i] for i in np.arange(len(self))[mask])
        return VerdictTable(**cols)

    def verdicts(self, scans: Sequence[Scan] | None = None) -> list[Verdict]:
        """The rows as Verdict objects (`scans`, indexed by :attr:`scan_index`, fills
        `Verdict.scan` for scan rows). No mask or detector results: they are not columns."""
        out = []
        index = self.scan_index.tolist()
        gates = [GateState(g) for g in self.gate.tolist()]
        # n_masked is not restored: a Verdict counts its mask, which is not a column
        ints = {c: getattr(self, c).tolist() for c in COUNT_FIELDS if c != "n_masked"}
        floats = {c: getattr(self, c).tolist() for c in SCORE_FIELDS}
        stamps, reasons = self.stamp_ns.tolist(), self.reason.tolist()
        for i, j in enumerate(index):
            out.append(Verdict(
                stamp_ns=stamps[i], **{c: floats[c][i] for c in SCORE_FIELDS},
                **{c: ints[c][i] for c in ints}, gate=gates[i], reason=reasons[i],
                kind=VerdictKind.SCAN if j >= 0 else VerdictKind.WATCHDOG,
                adapted=None if self.adapted is None else self.adapted[i],
                scan=scans[j] if scans is not None and j >= 0 else None,
            ))
        return out
