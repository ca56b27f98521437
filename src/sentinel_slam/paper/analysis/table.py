"""The per-verdict table as columns of numpy arrays, and its CSV form (the experiment's scans.csv).

One row per verdict (scan or watchdog tick) in time order per run, tagged with the condition,
trial and tile. Columns are numpy arrays so that 30,000 rows aggregate in milliseconds and
travel between processes as a handful of buffers instead of 30,000 Python objects.

Reachability columns (`fail_share`, `fail_lost`, `r_geo_loss`, `r_geo_floor`, `r_geo_sector`) are
optional
analysis extras (NaN where unknown, e.g. watchdog ticks or recorded bags); they are never
written to `scans.csv`, whose columns are exactly `records.EXPERIMENT_COLUMNS` (the file format
belongs to :mod:`..records`: its formatters and its reader are used here).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from ...errors import InputError
from ...records import EXPERIMENT_COLUMNS, parse_stamp_ns, read_scan_csv, write_columns
from ...types import Verdict, VerdictKind

__all__ = ["REASON_TIMEOUT", "VerdictTable", "concat_tables", "read_scans_csv"]

REASON_TIMEOUT = "timeout"

_FLOATS = ("r_geo", "r_cross", "r", "validity", "variance")
_INTS = ("n_compare", "n_agree", "n_beams", "n_valid", "n_masked")
_EXTRAS = ("fail_share", "fail_lost", "r_geo_loss", "r_geo_floor", "r_geo_sector")


@dataclass(frozen=True, eq=False)
class VerdictTable:
    """Columns of equal length; strings are numpy unicode arrays.

    `tile` is "" for a verdict whose pose lies in no tile. `watchdog` marks watchdog ticks
    (no scan). `stamp_ns` is the verdict's stamp in integer nanoseconds.
    """

    condition: np.ndarray
    trial: np.ndarray
    tile: np.ndarray
    stamp_ns: np.ndarray
    r_geo: np.ndarray
    r_cross: np.ndarray
    r: np.ndarray
    validity: np.ndarray
    variance: np.ndarray
    n_compare: np.ndarray
    n_agree: np.ndarray
    n_beams: np.ndarray
    n_valid: np.ndarray
    n_masked: np.ndarray
    gate: np.ndarray
    reason: np.ndarray
    watchdog: np.ndarray
    fail_share: np.ndarray
    fail_lost: np.ndarray
    r_geo_loss: np.ndarray
    r_geo_floor: np.ndarray
    r_geo_sector: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.stamp_ns)
        for f in fields(self):
            if len(getattr(self, f.name)) != n:
                raise ValueError(f"column {f.name} has {len(getattr(self, f.name))} rows, not {n}")

    def __len__(self) -> int:
        return len(self.stamp_ns)

    @property
    def is_scan(self) -> np.ndarray:
        """Rows that are scans (not watchdog ticks)."""
        return ~self.watchdog

    def select(self, mask: np.ndarray) -> VerdictTable:
        """Rows where `mask` is True (or at the given indices), order kept."""
        return VerdictTable(**{f.name: getattr(self, f.name)[mask] for f in fields(self)})

    @classmethod
    def empty(cls) -> VerdictTable:
        return cls.from_columns(condition=[], trial=[], tile=[], stamp_ns=[])

    @classmethod
    def from_columns(cls, **cols: Iterable) -> VerdictTable:
        """Build from array-likes; missing score columns are zeros, missing extras NaN."""
        n = len(np.asarray(cols["stamp_ns"]))

        def get(name: str, dtype: object, fill: object) -> np.ndarray:
            if name in cols and cols[name] is not None:
                a = np.asarray(cols[name], dtype=dtype)
                return a if a.shape == (n,) else np.broadcast_to(a, (n,)).copy()
            return np.full(n, fill, dtype=dtype)

        return cls(
            condition=get("condition", np.str_, ""),
            trial=get("trial", np.int32, 0),
            tile=get("tile", np.str_, ""),
            stamp_ns=get("stamp_ns", np.int64, 0),
            r_geo=get("r_geo", np.float64, 0.0),
            r_cross=get("r_cross", np.float64, 0.0),
            r=get("r", np.float64, 0.0),
            validity=get("validity", np.float64, 0.0),
            variance=get("variance", np.float64, 0.0),
            n_compare=get("n_compare", np.int32, 0),
            n_agree=get("n_agree", np.int32, 0),
            n_beams=get("n_beams", np.int32, 0),
            n_valid=get("n_valid", np.int32, 0),
            n_masked=get("n_masked", np.int32, 0),
            gate=get("gate", np.str_, "pass"),
            reason=get("reason", np.str_, ""),
            watchdog=get("watchdog", bool, False),
            fail_share=get("fail_share", np.float64, np.nan),
            fail_lost=get("fail_lost", np.float64, np.nan),
            r_geo_loss=get("r_geo_loss", np.float64, np.nan),
            r_geo_floor=get("r_geo_floor", np.float64, np.nan),
            r_geo_sector=get("r_geo_sector", np.float64, np.nan),
        )

    @classmethod
    def from_verdicts(
        cls,
        verdicts: Sequence[Verdict],
        condition: str,
        trial: int,
        tiles: Sequence[str],
        **extras: np.ndarray,
    ) -> VerdictTable:
        """Columns from engine verdicts; `tiles` gives each verdict's tile ("" = none)."""
        if len(tiles) != len(verdicts):
            raise ValueError("one tile per verdict")
        cols: dict[str, object] = {
            "condition": np.full(len(verdicts), condition),
            "trial": np.full(len(verdicts), trial),
            "tile": np.asarray(tiles, dtype=np.str_) if len(tiles) else np.zeros(0, np.str_),
            "stamp_ns": np.fromiter((v.stamp_ns for v in verdicts), np.int64, len(verdicts)),
            "n_compare": [v.n_compare for v in verdicts],
            "n_agree": [v.n_agree for v in verdicts],
            "n_beams": [v.n_beams for v in verdicts],
            "n_valid": [v.n_valid for v in verdicts],
            "n_masked": [v.n_masked for v in verdicts],
            "gate": np.asarray([v.gate.value for v in verdicts] or np.zeros(0, np.str_)),
            "reason": np.asarray([v.reason for v in verdicts] or np.zeros(0, np.str_)),
            "watchdog": [v.kind is VerdictKind.WATCHDOG for v in verdicts],
        }
        for name in _FLOATS:
            cols[name] = np.fromiter(
                (getattr(v, name) for v in verdicts), np.float64, len(verdicts)
            )
        cols.update({k: v for k, v in extras.items() if k in _EXTRAS})
        return cls.from_columns(**cols)

    # -- CSV ---------------------------------------------------------------------------------

    def csv_columns(self) -> dict[str, list[str]]:
        """`EXPERIMENT_COLUMNS` as text, formatted exactly as `records.verdict_row`."""
        sec, nsec = np.divmod(self.stamp_ns, 1_000_000_000)
        cols: dict[str, list[str]] = {
            "condition": self.condition.tolist(),
            "trial": [str(t) for t in self.trial.tolist()],
            "tile": self.tile.tolist(),
            "stamp": [f"{s}.{ns:09d}" for s, ns in zip(sec.tolist(), nsec.tolist(),
                                                        strict=True)],
        }
        cols.update({n: [repr(x) for x in getattr(self, n).tolist()] for n in _FLOATS})
        cols.update({n: [str(x) for x in getattr(self, n).tolist()] for n in _INTS[:2]})
        cols["gate"] = self.gate.tolist()
        cols["reason"] = self.reason.tolist()
        cols.update({n: [str(x) for x in getattr(self, n).tolist()] for n in _INTS[2:]})
        return {n: cols[n] for n in EXPERIMENT_COLUMNS}

    def csv_rows(self) -> Iterable[list[str]]:
        """Rows in `EXPERIMENT_COLUMNS` order (see :meth:`csv_columns`)."""
        cols = self.csv_columns()
        return (list(r) for r in zip(*cols.values(), strict=True))

    def write_csv(self, path: str | Path) -> None:
        """Write `EXPERIMENT_COLUMNS` (header included) to `path`."""
        write_columns(path, self.csv_columns())


def concat_tables(tables: Sequence[VerdictTable]) -> VerdictTable:
    """Stack tables row-wise in the given order."""
    if not tables:
        return VerdictTable.empty()
    return VerdictTable(
        **{
            f.name: np.concatenate([getattr(t, f.name) for t in tables])
            for f in fields(VerdictTable)
        }
    )


def read_scans_csv(path: str | Path) -> VerdictTable:
    """Read a `scans.csv` written by `VerdictTable.write_csv` (reachability extras are NaN;
    count columns a file lacks are 0)."""
    need = [c for c in EXPERIMENT_COLUMNS if c not in _INTS[2:]]
    by = read_scan_csv(path, need=need)
    try:
        return VerdictTable.from_columns(
            condition=by["condition"],
            trial=[int(x) for x in by["trial"]],
            tile=by["tile"],
            stamp_ns=[parse_stamp_ns(x) for x in by["stamp"]],
            **{n: [float(x) for x in by[n]] for n in _FLOATS},
            **{n: [int(x) for x in by[n]] for n in _INTS if n in by},
            gate=by["gate"],
            reason=by["reason"],
            watchdog=[x == REASON_TIMEOUT for x in by["reason"]],
        )
    except ValueError as exc:
        raise InputError(f"{path}: malformed value ({exc})") from None
