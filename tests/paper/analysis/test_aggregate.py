"""Per-tile aggregation against a plain-loop reference, states, separation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sentinel_slam.paper.analysis.aggregate import (
    PAPER_TABLE,
    condition_stats,
    separation,
    state_of,
)
from sentinel_slam.paper.analysis.tiles import FAILURE_ZONE, PAPER_TILES

from .conftest import CLEAN, synthetic_run


@pytest.mark.parametrize(
    ("value", "state"),
    [(0.95, "pass"), (math.nextafter(0.90, 1), "pass"), (0.90, "noise"), (0.55, "noise"),
     (math.nextafter(0.55, 0), "reject"), (0.0, "reject"), (None, None), (math.nan, None)],
)
def test_state_thresholds(value, state):
    assert state_of(value) == state


def test_tile_means_match_a_loop(two_conditions):
    t = two_conditions
    cs = condition_stats(t, "clean")
    for tile in PAPER_TILES:
        vals = [t.r_geo[i] for i in range(len(t))
                if t.condition[i] == "clean" and t.tile[i] == tile and not t.watchdog[i]]
        cross = [t.r_cross[i] for i in range(len(t))
                 if t.condition[i] == "clean" and t.tile[i] == tile and not t.watchdog[i]]
        cell = cs.tiles[tile]
        assert cell.n_scans == len(vals)
        assert cell.r_geo == pytest.approx(sum(vals) / len(vals), rel=1e-12)
        assert cell.r_cross == pytest.approx(sum(cross) / len(cross), rel=1e-12)
        assert sum(cell.gate_share.values()) == pytest.approx(1.0)
    # Watchdog ticks (3, in T3 of trial 1) are counted but not averaged.
    assert cs.tiles["T3"].n_watchdog == 3
    assert cs.tiles["T3"].n_scans == 37
    assert cs.trials == (0, 1)
    vals = cs.values()
    assert cs.mean == pytest.approx(np.mean(list(vals.values())))
    assert cs.min == min(vals.values())
    assert cs.min_tile == min(vals, key=vals.get)
    assert cs.failure_zone_mean == pytest.approx(np.mean([vals[n] for n in FAILURE_ZONE]))
    states = cs.states()
    assert sorted([n for names in states.values() for n in names]) == sorted(PAPER_TILES)
    for s, names in states.items():
        assert all(state_of(vals[n]) == s for n in names)


def test_missing_tiles_are_none_and_excluded():
    t = synthetic_run("mirror", 0, {"T1": 0.97, "T2": 0.6})
    cs = condition_stats(t, "mirror")
    assert cs.tiles["T5"].r_geo is None
    assert cs.tiles["T5"].state is None
    assert cs.tiles["T5"].gate_share["pass"] is None
    assert cs.as_dict()["n_tiles"] == 2
    assert cs.failure_zone_mean is None
    assert cs.mean == pytest.approx((cs.tiles["T1"].r_geo + cs.tiles["T2"].r_geo) / 2)


def test_unassigned_scans_counted():
    t = synthetic_run("clean", 0, CLEAN)
    tiles = t.tile.copy()
    tiles[:5] = ""
    from dataclasses import replace
    cs = condition_stats(replace(t, tile=tiles), "clean")
    assert cs.n_unassigned == 5
    assert cs.tiles["T1"].n_scans == 15


def test_separation(two_conditions):
    stats = {c: condition_stats(two_conditions, c) for c in ("clean", "glass")}
    sep = separation(stats)
    assert sep["value"] == pytest.approx(stats["clean"].min / stats["glass"].min)
    assert sep["reason"] is None
    only = separation({"clean": stats["clean"]})
    assert only["value"] is None
    assert "glass" in only["reason"]


def test_paper_table_is_the_spec():
    # The printed means agree with the printed tiles except glass (0.651 printed, tiles give
    # 0.603) and shining (0.823 vs 0.815): the paper's own arithmetic, kept as printed and
    # flagged in the report.
    for cond, row in PAPER_TABLE.items():
        vals = list(row["tiles"].values())
        assert len(vals) == 10
        assert min(vals) == row["min"]
        off = abs(np.mean(vals) - row["mean"]) >= 0.0015
        assert off == (cond in ("glass", "shining")), cond
