"""The per-scan table (SPEC 4.3): one row per verdict, watchdog verdicts included.

Columns `stamp,r_geo,r_cross,r,validity,variance,n_compare,n_agree,gate,reason`; the experiment
prepends `condition,trial,tile`. Floats are written with `repr` so a CSV round-trips exactly.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Iterable, Sequence
from typing import Any

from .types import Verdict

__all__ = ["CSV_COLUMNS", "EXPERIMENT_COLUMNS", "CsvSink", "verdict_row"]

CSV_COLUMNS: tuple[str, ...] = (
    "stamp",
    "r_geo",
    "r_cross",
    "r",
    "validity",
    "variance",
    "n_compare",
    "n_agree",
    "gate",
    "reason",
)
EXPERIMENT_COLUMNS: tuple[str, ...] = ("condition", "trial", "tile", *CSV_COLUMNS)


def _num(x: float) -> str:
    return repr(float(x))


def verdict_row(v: Verdict) -> dict[str, Any]:
    """The SPEC 4.3 row of a verdict (values as strings ready for csv)."""
    return {
        "stamp": f"{v.stamp_ns // 1_000_000_000}.{v.stamp_ns % 1_000_000_000:09d}",
        "r_geo": _num(v.r_geo),
        "r_cross": _num(v.r_cross),
        "r": _num(v.r),
        "validity": _num(v.validity),
        "variance": _num(v.variance),
        "n_compare": str(v.n_compare),
        "n_agree": str(v.n_agree),
        "gate": v.gate.value,
        "reason": v.reason,
    }


class CsvSink:
    """Streams rows to a text stream with a fixed header."""

    def __init__(self, stream: io.TextIOBase | Any, columns: Sequence[str] = CSV_COLUMNS) -> None:
        self.columns = tuple(columns)
        self._w = csv.DictWriter(stream, fieldnames=self.columns, lineterminator="\n")
        self._w.writeheader()
        self.rows = 0

    def write(self, v: Verdict, **extra: Any) -> None:
        row = verdict_row(v)
        row.update(extra)
        self._w.writerow(row)
        self.rows += 1

    def write_all(self, verdicts: Iterable[Verdict], **extra: Any) -> None:
        for v in verdicts:
            self.write(v, **extra)
