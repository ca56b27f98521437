"""The per-scan table's file form: the one writer and the one reader of the per-scan CSV.

One row per verdict, watchdog verdicts included, in time order. Columns, in this order:

- the ten of the paper's contract: `stamp,r_geo,r_cross,r,validity,variance,n_compare,n_agree,
  gate,reason` (the experiment prepends `condition,trial,tile`);
- always `n_beams, n_valid, n_masked` (beams the published scan set to no-return because a
  detector flagged them; 0 without a mask);
- then, for each detector the parameters enable (registry order), its name (its scan score)
  and its further columns (:func:`~.core.detectors.detector_columns`); empty on a watchdog
  verdict, ``nan`` where the detector could not run.

Floats are written with `repr` so a CSV round-trips exactly; stamps as seconds with nine
decimals from the integer nanoseconds. Readers go by column name (:func:`read_scan_csv`), so a
file with more columns (newer detectors) reads as well.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .errors import InputError
from .types import Verdict

if TYPE_CHECKING:
    from .core.verdict_table import VerdictTable
    from .params import Params

__all__ = [
    "COUNT_COLUMNS",
    "CSV_COLUMNS",
    "EXPERIMENT_COLUMNS",
    "EXPERIMENT_KEYS",
    "CsvSink",
    "detection_items",
    "format_float",
    "format_stamp",
    "parse_stamp_ns",
    "read_scan_csv",
    "read_table_csv",
    "scan_columns",
    "table_columns",
    "verdict_row",
    "write_columns",
]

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
COUNT_COLUMNS: tuple[str, ...] = ("n_beams", "n_valid", "n_masked")
EXPERIMENT_KEYS: tuple[str, ...] = ("condition", "trial", "tile")
EXPERIMENT_COLUMNS: tuple[str, ...] = (*EXPERIMENT_KEYS, *CSV_COLUMNS, *COUNT_COLUMNS)


def scan_columns(params: Params | None = None, prefix: Sequence[str] = ()) -> tuple[str, ...]:
    """The header of a per-scan CSV: `prefix`, the ten, the counts, then the detector columns
    of the detectors `params` enables (none when None)."""
    det: list[str] = []
    if params is not None:
        from .core.detectors import detector_columns

        det = detector_columns(params)
    return (*prefix, *CSV_COLUMNS, *COUNT_COLUMNS, *det)


def format_float(x: float) -> str:
    return repr(float(x))


def format_stamp(stamp_ns: int) -> str:
    """Seconds with nine decimals, exact for integer nanoseconds."""
    s, ns = divmod(int(stamp_ns), 1_000_000_000)
    return f"{s}.{ns:09d}"


def parse_stamp_ns(text: str) -> int:
    """Inverse of :func:`format_stamp` (also reads fewer decimals)."""
    sec, _, frac = text.strip().partition(".")
    return int(sec or "0") * 1_000_000_000 + int((frac + "000000000")[:9] or "0")


def _value(x: Any) -> str:
    if isinstance(x, (bool, np.bool_)):
        return str(int(x))
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    return format_float(x)


def detection_items(v: Verdict) -> list[tuple[str, str]]:
    """(column, text) of every detector result a verdict carries: its name -> scan score,
    then its further values; [] without detection (watchdog verdicts, detection off)."""
    out: list[tuple[str, str]] = []
    for name, res in (v.detection or {}).items():
        out.append((name, format_float(res.score)))
        out.extend((k, _value(x)) for k, x in res.values.items())
    return out


def verdict_row(v: Verdict) -> dict[str, Any]:
    """The row of a verdict (values as strings ready for csv); detector columns included when
    the verdict carries detector results."""
    row = {
        "stamp": format_stamp(v.stamp_ns),
        "r_geo": format_float(v.r_geo),
        "r_cross": format_float(v.r_cross),
        "r": format_float(v.r),
        "validity": format_float(v.validity),
        "variance": format_float(v.variance),
        "n_compare": str(v.n_compare),
        "n_agree": str(v.n_agree),
        "gate": v.gate.value,
        "reason": v.reason,
        "n_beams": str(v.n_beams),
        "n_valid": str(v.n_valid),
        "n_masked": str(v.n_masked),
    }
    row.update(detection_items(v))
    return row


class CsvSink:
    """Streams rows to a text stream with a fixed header (see :func:`scan_columns`).

    A column a verdict has no value for (a detector column on a watchdog verdict) is empty;
    values of columns not in the header are not written."""

    def __init__(self, stream: io.TextIOBase | Any, columns: Sequence[str] | None = None,
                 params: Params | None = None) -> None:
        self.columns = tuple(columns) if columns is not None else scan_columns(params)
        self._w = csv.DictWriter(stream, fieldnames=self.columns, lineterminator="\n",
                                 restval="", extrasaction="ignore")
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


def write_columns(path: str | Path, columns: Mapping[str, Sequence[str]]) -> None:
    """Write already formatted columns (name -> equal-length text sequences) as a CSV with
    the names as header, in the mapping's order (the columnar tables' writer)."""
    names = list(columns)
    with open(path, "w", encoding="utf-8", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(names)
        w.writerows(zip(*(columns[n] for n in names), strict=True))


def table_columns(table: VerdictTable, keys: Mapping[str, Sequence[str]] | None = None
                  ) -> dict[str, list[str]]:
    """A verdict table's per-scan CSV columns as text, formatted exactly as :func:`verdict_row`:
    `keys` (already text, e.g. the experiment's condition, trial, tile) first, then the ten and
    the counts (:func:`scan_columns`). For :func:`write_columns`."""
    cols: dict[str, list[str]] = {k: list(v) for k, v in (keys or {}).items()}
    cols["stamp"] = [format_stamp(t) for t in table.stamp_ns.tolist()]
    for name in (*CSV_COLUMNS[1:], *COUNT_COLUMNS):
        if name in ("gate", "reason"):
            cols[name] = getattr(table, name).tolist()
        else:  # Python scalars: repr(float) is format_float, str(int) the count
            values = getattr(table, name).tolist()
            cols[name] = [repr(x) if isinstance(x, float) else str(x) for x in values]
    return {n: cols[n] for n in scan_columns(prefix=tuple(keys or ()))}


def read_table_csv(path: str | Path, keys: Sequence[str] = ()
                   ) -> tuple[VerdictTable, dict[str, list[str]]]:
    """The verdict table of a per-scan CSV (counts a file lacks are 0; a row whose reason is
    the watchdog's is a watchdog tick) and its `keys` columns as text.

    Raises InputError for a missing column or a malformed value."""
    from .core.engine import REASON_TIMEOUT
    from .core.verdict_table import COUNT_FIELDS, SCORE_FIELDS, VerdictTable

    by = read_scan_csv(path, need=[*keys, *CSV_COLUMNS])
    try:
        table = VerdictTable.from_columns(
            stamp_ns=np.fromiter((parse_stamp_ns(x) for x in by["stamp"]), np.int64,
                                 len(by["stamp"])),
            **{n: [float(x) for x in by[n]] for n in SCORE_FIELDS},
            **{n: [int(x) for x in by[n]] for n in COUNT_FIELDS if n in by},
            gate=by["gate"],
            reason=by["reason"],
            watchdog=[x == REASON_TIMEOUT for x in by["reason"]],
        )
    except ValueError as exc:
        raise InputError(f"{path}: malformed value ({exc})") from None
    return table, {k: by[k] for k in keys}


def read_scan_csv(path: str | Path, need: Sequence[str] = ("stamp", "r", "gate", "reason")
                  ) -> dict[str, list[str]]:
    """Every column of a per-scan CSV by name (text), checking that `need` are present.

    Raises InputError for an unreadable file, a missing column or a short row."""
    try:
        with open(path, encoding="utf-8", newline="") as fh:
            reader = csv.reader(fh)
            header = next(reader, None) or []
            missing = [c for c in need if c not in header]
            if missing:
                raise InputError(f"{path}: not a per-scan CSV (missing {', '.join(missing)})")
            rows = list(reader)
    except OSError as exc:
        raise InputError(f"cannot read {path}: {exc.strerror or exc}") from None
    bad = next((r for r in rows if len(r) != len(header)), None)
    if bad is not None:
        raise InputError(f"{path}: a row has {len(bad)} columns, the header {len(header)}")
    cols = list(zip(*rows, strict=True)) if rows else [()] * len(header)
    return {name: list(c) for name, c in zip(header, cols, strict=True)}
