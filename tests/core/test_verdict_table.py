"""The columnar verdict table: the same values as the verdict objects, rows kept in order, and
its CSV form (records) identical to the per-verdict writer."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from sentinel_slam.core import Engine, VerdictTable, score_batch
from sentinel_slam.core.verdict_table import COUNT_FIELDS, SCORE_FIELDS
from sentinel_slam.params import Params
from sentinel_slam.records import (
    read_table_csv,
    scan_columns,
    table_columns,
    verdict_row,
    write_columns,
)
from sentinel_slam.types import GateState, VerdictKind

from .conftest import make_scan

MS = 1_000_000


def _engine_run(seed: int = 0, n: int = 60):
    """An engine's verdicts over scans with a dropout (watchdog ticks) and a low stretch."""
    rng = np.random.default_rng(seed)
    eng = Engine(Params().with_values({"gate.seed": seed}))
    scans, out, t = [], [], 0
    for i in range(n):
        r = (2.0 + rng.normal(0, 0.05, 360)).astype(np.float32)
        if 20 <= i < 30:
            r[rng.random(360) < 0.9] = np.inf
        sc = make_scan(r, stamp_ns=t, range_min=0.15, scan_time=0.1)
        scans.append(sc)
        out += eng.feed_scan(sc)
        t += 100 * MS if i != 40 else 3 * 10**9
    return scans, out + eng.finish(t + 2 * 10**9)


def _as_loop(verdicts, name):
    # plain-loop reference of one column
    if name == "gate":
        return [v.gate.value for v in verdicts]
    if name == "watchdog":
        return [v.kind is VerdictKind.WATCHDOG for v in verdicts]
    return [getattr(v, name) for v in verdicts]


COLUMNS = ("stamp_ns", *SCORE_FIELDS, *COUNT_FIELDS, "gate", "reason", "watchdog")


def test_from_verdicts_holds_every_value_and_gives_them_back():
    scans, vs = _engine_run()
    assert any(v.kind is VerdictKind.WATCHDOG for v in vs)
    t = VerdictTable.from_verdicts(vs, with_adapted=True)
    assert len(t) == len(vs)
    for name in COLUMNS:
        assert getattr(t, name).tolist() == _as_loop(vs, name), name
    back = t.verdicts(scans)
    for a, b in zip(back, vs, strict=True):
        for f in ("stamp_ns", *SCORE_FIELDS, "n_beams", "n_valid", "n_compare", "n_agree",
                  "gate", "reason", "kind"):
            assert getattr(a, f) == getattr(b, f), f
        assert a.scan is b.scan
        assert (a.adapted is None) == (b.adapted is None)
        if b.adapted is not None:
            assert a.adapted.tobytes() == b.adapted.tobytes()
    assert isinstance(back[0].gate, GateState)


def test_scan_index_counts_scan_rows_only():
    t = VerdictTable.from_columns(stamp_ns=[0, 1, 2, 3, 4],
                                  watchdog=[False, True, True, False, False])
    assert t.scan_index.tolist() == [0, -1, -1, 1, 2]
    assert t.is_scan.tolist() == [True, False, False, True, True]
    assert VerdictTable.empty().scan_index.tolist() == []


def test_score_batch_returns_the_engines_table():
    # LiDAR-only engine vs the batch scorer: one table type, every column identical
    scans, _ = _engine_run(3)
    p = Params().with_values({"gate.seed": 3})
    eng = Engine(p)
    ref = [v for s in scans for v in eng.feed_scan(s)] + eng.finish(None)
    got = score_batch(scans, p)
    want = VerdictTable.from_verdicts(ref)
    assert isinstance(got, VerdictTable)
    for name in COLUMNS:
        assert np.array_equal(getattr(got, name), getattr(want, name)), name


def test_select_and_concat_keep_order_and_adapted():
    _, vs = _engine_run(1)
    t = VerdictTable.from_verdicts(vs, with_adapted=True)
    picked = t.select(t.watchdog)
    assert picked.stamp_ns.tolist() == [v.stamp_ns for v in vs if v.kind is VerdictKind.WATCHDOG]
    assert picked.adapted == tuple(v.adapted for v in vs if v.kind is VerdictKind.WATCHDOG)
    first = t.select(np.arange(3))
    assert first.stamp_ns.tolist() == [v.stamp_ns for v in vs[:3]]
    both = VerdictTable.concat([first, picked])
    assert both.stamp_ns.tolist() == first.stamp_ns.tolist() + picked.stamp_ns.tolist()
    assert both.adapted is not None
    assert len(both.adapted) == len(both)
    plain = VerdictTable.from_verdicts(vs[:2])
    assert VerdictTable.concat([first, plain]).adapted is None
    assert len(VerdictTable.concat([])) == 0


def test_columns_must_have_equal_length():
    with pytest.raises(ValueError, match="r_geo"):
        VerdictTable.from_columns(stamp_ns=[0, 1], r_geo=np.zeros(3))


def test_defaults_of_missing_columns():
    t = VerdictTable.from_columns(stamp_ns=np.arange(3), r=0.5)
    assert t.r.tolist() == [0.5] * 3
    assert t.gate.tolist() == ["pass"] * 3
    assert t.reason.tolist() == [""] * 3
    assert t.n_masked.dtype == np.int64
    assert not t.watchdog.any()
    assert t.adapted is None


def test_table_csv_is_the_per_verdict_writers_and_reads_back(tmp_path):
    _, vs = _engine_run(2)
    t = VerdictTable.from_verdicts(vs)
    cols = table_columns(t)
    assert tuple(cols) == scan_columns()
    rows = [dict(zip(cols, r, strict=True)) for r in zip(*cols.values(), strict=True)]
    assert rows == [verdict_row(v) for v in vs]
    path = tmp_path / "scores.csv"
    write_columns(path, table_columns(t, {"robot": ["r1"] * len(t)}))
    with open(path, newline="") as fh:
        assert next(csv.reader(fh))[:2] == ["robot", "stamp"]
    back, keys = read_table_csv(path, ["robot"])
    assert keys == {"robot": ["r1"] * len(t)}
    for name in COLUMNS:
        assert np.array_equal(getattr(back, name), getattr(t, name)), name
