"""The experiment's tagged verdict table: CSV form identical to records.verdict_row, exact round
trip, the core table inside."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from sentinel_slam.paper.analysis.table import TaggedTable, concat_tables, read_scans_csv
from sentinel_slam.records import EXPERIMENT_KEYS, scan_columns, verdict_row
from sentinel_slam.types import GateState, Verdict, VerdictKind


def _verdicts():
    return [
        Verdict(stamp_ns=1_700_000_000_000_000_001, r_geo=0.1 + 0.2, r_cross=1 / 3, r=0.7,
                validity=0.999, variance=1e-17, n_beams=10, n_valid=9, n_compare=12,
                n_agree=7, gate=GateState.PASS, reason=""),
        Verdict(stamp_ns=5, r_geo=0.0, r_cross=0.0, r=0.0, validity=0.0, variance=0.0,
                n_beams=0, n_valid=0, n_compare=0, n_agree=0, gate=GateState.REJECT,
                reason="timeout", kind=VerdictKind.WATCHDOG),
        Verdict(stamp_ns=2_000_000_000, r_geo=0.5, r_cross=0.25, r=0.42, validity=0.5,
                variance=2.5, n_beams=10, n_valid=5, n_compare=3, n_agree=1,
                gate=GateState.DEGRADED, reason="few comparable; stale cross"),
    ]


def test_csv_rows_match_verdict_row():
    vs = _verdicts()
    t = TaggedTable.from_verdicts(vs, "glass", 3, ["T4", "", "T10"])
    rows = list(t.csv_rows())
    for v, row, tile in zip(vs, rows, ["T4", "", "T10"], strict=True):
        expected = {"condition": "glass", "trial": "3", "tile": tile, **verdict_row(v)}
        assert dict(zip(scan_columns(prefix=EXPERIMENT_KEYS), row, strict=True)) == expected
    assert t.watchdog.tolist() == [False, True, False]


def test_write_read_round_trip(tmp_path):
    t = TaggedTable.from_verdicts(_verdicts(), "clean", 0, ["T1", "T1", "T2"])
    path = tmp_path / "scans.csv"
    t.write_csv(path)
    with open(path, newline="") as fh:
        assert tuple(next(csv.reader(fh))) == scan_columns(prefix=EXPERIMENT_KEYS)
    back = read_scans_csv(path)
    for name in ("condition", "trial", "tile", "stamp_ns", "r_geo", "r_cross", "r", "validity",
                 "variance", "n_compare", "n_agree", "gate", "reason", "watchdog"):
        assert np.array_equal(getattr(back, name), getattr(t, name)), name


def test_select_and_concat_keep_order():
    a = TaggedTable.from_verdicts(_verdicts(), "clean", 0, ["T1", "T2", "T3"])
    b = TaggedTable.from_verdicts(_verdicts()[:1], "glass", 1, ["T9"])
    c = concat_tables([a, b])
    assert len(c) == 4
    assert c.tile.tolist() == ["T1", "T2", "T3", "T9"]
    assert c.select(c.condition == "glass").trial.tolist() == [1]
    assert len(concat_tables([])) == 0
    assert np.isnan(c.fail_share).all()


def test_the_tagged_table_contains_the_core_table():
    from sentinel_slam.core import VerdictTable

    vs = _verdicts()
    t = TaggedTable.from_verdicts(vs, "glass", 3, ["T4", "", "T10"])
    core = VerdictTable.from_verdicts(vs)
    assert isinstance(t.verdicts, VerdictTable)
    for name in ("stamp_ns", "r_geo", "gate", "reason", "watchdog", "n_masked"):
        assert np.array_equal(getattr(t, name), getattr(core, name)), name
    assert t.condition.tolist() == ["glass"] * 3  # a scalar tag keeps its whole text
    assert t.trial.tolist() == [3] * 3
    assert t.is_scan.tolist() == [True, False, True]
    with pytest.raises(AttributeError):
        t.no_such_column  # noqa: B018


def test_the_tagged_table_travels_between_processes():
    import pickle

    t = TaggedTable.from_verdicts(_verdicts(), "mirror", 1, ["T1", "T2", "T3"],
                                  fail_share=np.array([0.1, np.nan, 0.3]))
    back = pickle.loads(pickle.dumps(t))
    assert back.tile.tolist() == ["T1", "T2", "T3"]
    assert np.array_equal(back.r_geo, t.r_geo)
    assert np.array_equal(back.fail_share, t.fail_share, equal_nan=True)
