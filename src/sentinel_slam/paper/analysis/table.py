"""The experiment's per-verdict table: the core verdict table, each row tagged for the analysis.

A :class:`TaggedTable` holds a :class:`~...core.verdict_table.VerdictTable` (the scores, counts,
gate and reason of every verdict, scans and watchdog ticks, in time order per run) and adds the
paper's tags, the condition, trial and tile of each row, and the reachability extras
(:data:`~.reachability.REACHABILITY_COLUMNS`; NaN where unknown, e.g. watchdog ticks or recorded
bags). The core table's columns read as attributes of the tagged one (``t.r_geo``), so the
analysis indexes a single object.

Its file form is the experiment's `scans.csv`: the tags (`records.EXPERIMENT_KEYS`) then the
per-scan CSV's columns (`records.scan_columns`), written and read by :mod:`...records` (the
extras are never written).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ...core.verdict_table import VerdictTable, as_column
from ...errors import InputError
from ...records import (
    EXPERIMENT_KEYS,
    read_table_csv,
    table_columns,
    write_columns,
    write_schema,
)
from ...types import Verdict
from .reachability import REACHABILITY_COLUMNS

__all__ = ["TaggedTable", "concat_tables", "read_scans_csv"]


@dataclass(frozen=True, eq=False)
class TaggedTable:
    """A verdict table and, per row, its condition, trial and tile ("" for a verdict whose pose
    lies in no tile) and the reachability extras (`extras`, one float column per name of
    REACHABILITY_COLUMNS). Unknown attributes read the core table's columns, then the extras."""

    verdicts: VerdictTable
    condition: np.ndarray
    trial: np.ndarray
    tile: np.ndarray
    extras: Mapping[str, np.ndarray]

    def __post_init__(self) -> None:
        n = len(self.verdicts)
        for name in EXPERIMENT_KEYS:
            if len(getattr(self, name)) != n:
                raise ValueError(f"column {name} has {len(getattr(self, name))} rows, not {n}")
        if tuple(self.extras) != REACHABILITY_COLUMNS:
            raise ValueError(f"extras must be {', '.join(REACHABILITY_COLUMNS)}")
        for name, col in self.extras.items():
            if len(col) != n:
                raise ValueError(f"column {name} has {len(col)} rows, not {n}")

    def __getattr__(self, name: str) -> Any:
        # Only called when normal lookup fails; the guard keeps unpickling (no fields yet) from
        # recursing.
        if name.startswith("__") or "verdicts" not in self.__dict__:
            raise AttributeError(name)
        if name in self.extras:
            return self.extras[name]
        return getattr(self.verdicts, name)

    def __len__(self) -> int:
        return len(self.verdicts)

    def select(self, mask: np.ndarray) -> TaggedTable:
        """Rows where `mask` is True (or at the given indices), order kept."""
        return TaggedTable(
            self.verdicts.select(mask), self.condition[mask], self.trial[mask], self.tile[mask],
            {k: v[mask] for k, v in self.extras.items()},
        )

    @classmethod
    def empty(cls) -> TaggedTable:
        return cls.from_columns(condition=[], trial=[], tile=[], stamp_ns=[])

    @classmethod
    def tag(cls, table: VerdictTable, condition: Iterable, trial: Iterable, tile: Iterable,
            **extras: Iterable | None) -> TaggedTable:
        """`table` with its tags (array-likes, a scalar broadcasts) and extras (missing: NaN)."""
        n = len(table)

        def get(value: Any, dtype: object, fill: object) -> np.ndarray:
            return as_column(value, n, dtype, fill)

        return cls(
            table, get(condition, np.str_, ""), get(trial, np.int32, 0), get(tile, np.str_, ""),
            {k: get(extras.get(k), np.float64, np.nan) for k in REACHABILITY_COLUMNS},
        )

    @classmethod
    def from_columns(cls, **cols: Iterable) -> TaggedTable:
        """Build from array-likes: the tags, the extras and the core table's columns
        (:meth:`VerdictTable.from_columns` fills those missing)."""
        tags = {k: cols.pop(k, None) for k in EXPERIMENT_KEYS}
        extras = {k: cols.pop(k, None) for k in REACHABILITY_COLUMNS}
        return cls.tag(VerdictTable.from_columns(**cols), **tags, **extras)

    @classmethod
    def from_verdicts(
        cls,
        verdicts: Sequence[Verdict],
        condition: str,
        trial: int,
        tiles: Sequence[str],
        **extras: np.ndarray,
    ) -> TaggedTable:
        """Columns from engine verdicts; `tiles` gives each verdict's tile ("" = none)."""
        if len(tiles) != len(verdicts):
            raise ValueError("one tile per verdict")
        tile = np.asarray(tiles, dtype=np.str_) if len(tiles) else np.zeros(0, np.str_)
        return cls.tag(VerdictTable.from_verdicts(verdicts), condition, trial, tile,
                       **{k: v for k, v in extras.items() if k in REACHABILITY_COLUMNS})

    # -- CSV ---------------------------------------------------------------------------------

    def csv_columns(self) -> dict[str, list[str]]:
        """The experiment's per-scan columns as text, formatted exactly as `records.verdict_row`."""
        keys = {"condition": self.condition.tolist(), "trial": [str(t) for t in self.trial],
                "tile": self.tile.tolist()}
        return table_columns(self.verdicts, keys)

    def csv_rows(self) -> Iterable[list[str]]:
        """Rows in column order (see :meth:`csv_columns`)."""
        cols = self.csv_columns()
        return (list(r) for r in zip(*cols.values(), strict=True))

    def write_csv(self, path: str | Path) -> None:
        """Write the columns (header included) to `path`."""
        write_columns(path, self.csv_columns())
        write_schema(path, prefix=EXPERIMENT_KEYS)


def concat_tables(tables: Sequence[TaggedTable]) -> TaggedTable:
    """Stack tables row-wise in the given order."""
    if not tables:
        return TaggedTable.empty()
    return TaggedTable(
        VerdictTable.concat([t.verdicts for t in tables]),
        *(np.concatenate([getattr(t, k) for t in tables]) for k in EXPERIMENT_KEYS),
        {k: np.concatenate([t.extras[k] for t in tables]) for k in REACHABILITY_COLUMNS},
    )


def read_scans_csv(path: str | Path) -> TaggedTable:
    """Read a `scans.csv` written by `TaggedTable.write_csv` (reachability extras are NaN;
    count columns a file lacks are 0)."""
    table, keys = read_table_csv(path, EXPERIMENT_KEYS)
    try:
        trial = [int(x) for x in keys["trial"]]
    except ValueError as exc:
        raise InputError(f"{path}: malformed value ({exc})") from None
    return TaggedTable.tag(table, keys["condition"], trial, keys["tile"])
