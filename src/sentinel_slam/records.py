"""The per-scan table's file form: the one writer and the one reader of the per-scan CSV.

One row per verdict, watchdog verdicts included, in time order. The same columns in the same
order in every mode, profile and map setting (:data:`SCHEMA_VERSION`; the table of columns in
``docs/csv.md`` is generated from :func:`column_docs`):

- the ten of the paper's contract: `stamp,r_geo,r_cross,r,validity,variance,n_compare,n_agree,
  gate,reason` (the experiment prepends `condition,trial,tile`);
- always `n_beams, n_valid, n_masked` (beams the published scan set to no-return because a
  detector flagged them; 0 without a mask);
- then, for every registered detector (registry order, :func:`~.core.detectors.
  detector_columns`), its name (its scan score) and its further columns. A cell that does not
  apply is empty: a watchdog verdict, a detector that is off, or one that could not run on the
  scan; a detector that was on and could not run says why in `reason` (``not run: map, ghost
  (no pose)``), except for what holds for the whole run (off, no map, a map given), which the
  schema sidecar (:func:`schema_text`, ``FILE.schema.yaml``) states once.

Floats are written with `repr` so a CSV round-trips exactly; stamps as seconds with nine
decimals from the integer nanoseconds. Readers go by column name (:func:`read_scan_csv`), so a
file of an earlier version (fewer columns, ``nan`` for a value that did not apply) or with more
columns (newer detectors) reads as well.
"""

from __future__ import annotations

import csv
import functools
import io
import math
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
    "SCHEMA_VERSION",
    "CsvSink",
    "column_docs",
    "detection_items",
    "format_float",
    "format_stamp",
    "parse_stamp_ns",
    "read_scan_csv",
    "read_table_csv",
    "scan_columns",
    "schema_path",
    "schema_text",
    "table_columns",
    "verdict_row",
    "write_columns",
    "write_schema",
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
# The experiment's leading columns; the detector columns follow (scan_columns(prefix=...)).
EXPERIMENT_COLUMNS: tuple[str, ...] = (*EXPERIMENT_KEYS, *CSV_COLUMNS, *COUNT_COLUMNS)


SCHEMA_VERSION = 2  # 1: the detector columns depended on the parameters (nan when not run)

# Run-level reasons a detector gives for not running: said once in the sidecar, not per row.
_RUN_LEVEL = frozenset({"no map", "map given"})

_BASE_DOCS: dict[str, str] = {
    "condition": "experiment only: the condition of the run (clean, glass, ...)",
    "trial": "experiment only: the trial number",
    "tile": "experiment only: the tile holding the robot at the scan (T1..T10)",
    "stamp": "scan stamp, s (nine decimals, exact nanoseconds)",
    "r_geo": "geometric score R_geo in [0, 1]",
    "r_cross": "cross-modal score R_cross in [0, 1] (0 without a camera)",
    "r": "fused reliability R in [0, 1] (= R_geo LiDAR-only)",
    "validity": "validity ratio v: valid beams / beams",
    "variance": "var(valid ranges), m^2",
    "n_compare": "beams compared with the depth image",
    "n_agree": "compared beams that agree with it",
    "gate": "pass, degraded or reject",
    "reason": "empty for a normal scan; else why ('; '-separated), e.g. timeout for a "
              "watchdog verdict, 'not run: NAME (why)' for a detector that could not run",
    "n_beams": "beams of the scan",
    "n_valid": "valid beams (finite, range_min < b < range_max)",
    "n_masked": "valid beams a masking detector flagged (0 without a mask)",
}




@functools.cache
def _registered(registry_key: tuple[Any, ...]) -> tuple[str, ...]:
    from .core.detectors import detector_columns

    return tuple(detector_columns(None))


def _detector_columns() -> tuple[str, ...]:
    """Every registered detector's name and declared columns (cached per registry content:
    a detector registered later, outside the package, joins)."""
    from .core.detectors.registry import registry_key

    return _registered(registry_key())


def scan_columns(params: Params | None = None, prefix: Sequence[str] = ()) -> tuple[str, ...]:
    """The header of a per-scan CSV: `prefix`, the ten, the counts, then every registered
    detector's columns. The same for every parameter set (`params` is accepted and unused:
    a detector that is off leaves its cells empty)."""
    del params
    return (*prefix, *CSV_COLUMNS, *COUNT_COLUMNS, *_detector_columns())


def column_docs(prefix: Sequence[str] = ()) -> list[tuple[str, str, str]]:
    """(column, written by, meaning) of every per-scan column, in file order."""
    from .core.detectors import REGISTRY

    out = [(c, "experiment" if c in EXPERIMENT_KEYS else "always", _BASE_DOCS[c])
           for c in (*prefix, *CSV_COLUMNS, *COUNT_COLUMNS)]
    for name, e in REGISTRY.items():
        docs = getattr(e.cls, "column_docs", {}) or {}
        label = getattr(e.cls, "label", name)
        out.append((name, f"detector {name}", docs.get(name, f"scan score of {label} in "
                                                             "[0, 1], 1 = nothing found")))
        for c in e.cls.columns:  # type: ignore[attr-defined]
            out.append((c, f"detector {name}", docs.get(c, f"a per-scan value of {label}")))
    return out


def schema_path(csv_path: str | Path) -> Path:
    """The sidecar describing a per-scan CSV: ``run.csv`` -> ``run.schema.yaml``."""
    p = Path(csv_path)
    return p.with_name((p.stem if p.suffix == ".csv" else p.name) + ".schema.yaml")


def schema_text(params: Params | None = None, prefix: Sequence[str] = (),
                map_given: bool | None = None) -> str:
    """The sidecar's YAML: version, the columns in order, and (with `params`) each detector's
    state for the run (off, or when it runs), so an empty column says why once."""
    import yaml

    doc: dict[str, Any] = {"sentinel_scan_csv": SCHEMA_VERSION,
                           "columns": [c for c, _, _ in column_docs(prefix)]}
    if params is not None:
        from .params import detector_switches

        doc["profile"] = params.profile_label
        if map_given is not None:
            doc["map"] = bool(map_given)
        doc["detectors"] = dict(detector_switches(params))
    return yaml.safe_dump(doc, sort_keys=False)


def write_schema(path: str | Path, params: Params | None = None, prefix: Sequence[str] = (),
                 map_given: bool | None = None) -> Path:
    """Write the sidecar of the CSV at `path` atomically (replacing an earlier one)."""
    from .atomic import atomic_file

    side = schema_path(path)
    with atomic_file(side, True) as fh:
        fh.write(schema_text(params, prefix, map_given))
    return side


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
    """A detector value as text; NaN (does not apply) is empty."""
    if isinstance(x, (bool, np.bool_)):
        return str(int(x))
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    return "" if math.isnan(x) else format_float(x)


def detection_items(v: Verdict) -> list[tuple[str, str]]:
    """(column, text) of every detector result a verdict carries: its name -> scan score
    (empty when it could not run), then its further values; [] without detection (watchdog
    verdicts, no detector on)."""
    out: list[tuple[str, str]] = []
    for name, res in (v.detection or {}).items():
        out.append((name, "" if math.isnan(res.score) else format_float(res.score)))
        out.extend((k, _value(x)) for k, x in res.values.items())
    return out


def not_run_note(v: Verdict) -> str:
    """'not run: map, ghost (no pose)' for the detectors that could not run on this scan for a
    reason of its own (run-level reasons are the sidecar's); "" when every one ran."""
    by: dict[str, list[str]] = {}
    said = set(v.reason.split("; "))  # a scan that cannot be interpreted already says why
    for name, res in (v.detection or {}).items():
        if (math.isnan(res.score) and res.reason and res.reason not in _RUN_LEVEL
                and res.reason not in said):
            by.setdefault(res.reason, []).append(name)
    return "; ".join(f"not run: {', '.join(n)} ({why})" for why, n in by.items())


def verdict_row(v: Verdict) -> dict[str, Any]:
    """The row of a verdict (values as strings ready for csv): every column of
    :func:`scan_columns`, a detector's cells empty when the verdict has no result of it."""
    row = dict.fromkeys(_detector_columns(), "")
    row |= {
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
    note = not_run_note(v) if v.detection else ""
    if note:
        row["reason"] = f"{v.reason}; {note}" if v.reason else note
    return row


class CsvSink:
    """Streams rows to a text stream with the fixed header (see :func:`scan_columns`).

    A column a verdict has no value for (a detector column on a watchdog verdict, a detector
    that is off) is empty; values of columns not in the header are not written."""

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
    `keys` (already text, e.g. the experiment's condition, trial, tile) first, then the ten,
    the counts and the detector columns (:func:`scan_columns`; empty: a table carries no
    detector results). For :func:`write_columns`."""
    cols: dict[str, list[str]] = {k: list(v) for k, v in (keys or {}).items()}
    cols["stamp"] = [format_stamp(t) for t in table.stamp_ns.tolist()]
    for name in (*CSV_COLUMNS[1:], *COUNT_COLUMNS):
        if name in ("gate", "reason"):
            cols[name] = getattr(table, name).tolist()
        else:  # Python scalars: repr(float) is format_float, str(int) the count
            values = getattr(table, name).tolist()
            cols[name] = [repr(x) if isinstance(x, float) else str(x) for x in values]
    n = len(cols["stamp"])
    return {c: cols[c] if c in cols else [""] * n for c in scan_columns(prefix=tuple(keys or ()))}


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
