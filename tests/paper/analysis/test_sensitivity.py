"""The sensitivity sweep: closed form and gate replay against the engine, and its outputs."""

from __future__ import annotations

import json

import numpy as np
import pytest

from real_recordings import real_data_dir
from sentinel_slam.core import Engine
from sentinel_slam.core.gate import Gate
from sentinel_slam.paper.analysis import sensitivity as sens
from sentinel_slam.paper.analysis.table import TaggedTable
from sentinel_slam.paper.experiment import ARENA, load_sim_world, tilemap_of
from sentinel_slam.params import GateParams, get_profile
from sentinel_slam.types import GateState, VerdictKind

REAL = real_data_dir()
_CODE = {GateState.PASS: 0, GateState.DEGRADED: 1, GateState.REJECT: 2}


def _loop_gate(r, pass_above, reject_below, counts, group):
    """Plain reference: the engine's Gate class stepped frame by frame."""
    out = []
    gate = None
    for t, x in enumerate(r):
        if gate is None or group[t] != group[t - 1]:
            gate = Gate(GateParams(pass_above=pass_above, reject_below=reject_below))
        gate.reject_after, gate.restore_after = (int(c) for c in counts[t])
        out.append(_CODE[gate.step(float(x))])
    return np.array(out)


def test_replay_gate_matches_the_gate_class():
    rng = np.random.default_rng(5)
    t_n = 400
    # bursts of low and high values so every transition (enter / leave REJECT) happens
    r = np.clip(np.repeat(rng.uniform(0, 1, t_n // 8), 8) + rng.normal(0, 0.1, t_n), 0, 1)
    r[17] = np.nan  # a non-finite R counts as 0
    counts = np.column_stack([rng.integers(1, 6, t_n), rng.integers(1, 11, t_n)])
    group = np.repeat([0, 1, 2, 3], t_n // 4)
    settings = [(0.6, 0.3), (0.5, 0.2), (0.8, 0.4), (0.7, 0.69)]
    pa = np.array([s[0] for s in settings])
    rb = np.array([s[1] for s in settings])
    got = sens.replay_gate(np.tile(r, (len(settings), 1)), pa, rb, counts, group)
    for k, (p, j) in enumerate(settings):
        want = _loop_gate(r, p, j, counts, group)
        assert np.array_equal(got[k], want), settings[k]
        assert {0, 1, 2} <= set(want.tolist()) or k  # the first setting visits every state


@pytest.fixture(scope="module")
def glass_run():
    world = load_sim_world(ARENA, "glass", 22.0)  # reaches the failure zone (T4 from ~18 s)
    from sentinel_slam.sim import simulate_run

    return world, simulate_run(world, trial=0, seed=1)


def _table_and_rows(world, run, family):
    """The experiment's path: the family's engine -> verdict table -> sweep rows."""
    engine = Engine(family, run.camera, run.extrinsic)
    verdicts = run.drive(engine)
    scan = [v.kind is VerdictKind.SCAN for v in verdicts]
    xy = np.array([(p.x, p.y) for p in run.scan_poses])
    x = np.zeros(len(verdicts))
    y = np.zeros(len(verdicts))
    x[np.flatnonzero(scan)], y[np.flatnonzero(scan)] = xy[:, 0], xy[:, 1]
    tiles = tilemap_of(world).assign(x, y)
    table = TaggedTable.from_verdicts(verdicts, "glass", 0, tiles)
    cols = sens.sim_columns(verdicts, [family])[0]
    return table, sens.rows_from_experiment(table, cols, family)


@pytest.mark.parametrize("family", ["paper", "deployment"])
@pytest.mark.parametrize(
    "override",
    [{"geometric.alpha": 0.4, "fusion.beta": 0.5, "gate.pass_above": 0.8,
      "gate.reject_below": 0.4},
     {"geometric.alpha": 0.9, "fusion.beta": 1.0, "gate.pass_above": 0.5,
      "gate.reject_below": 0.2}],
)
def test_grid_points_match_a_direct_engine_run(glass_run, family, override):
    world, run = glass_run
    base = get_profile(family)
    limit_key = ("geometric.var_max" if base.geometric.variance_model == "absolute"
                 else "geometric.rel_var_max")
    point = base.with_values({**override, limit_key: 0.5})
    _, rows = _table_and_rows(world, run, base)
    # The engine itself at the grid point, on the same simulated run.
    direct, _ = _table_and_rows(world, run, point)
    alpha = np.array([0.6, override["geometric.alpha"]])
    limit = np.array([0.5, 2.0])
    rg = sens.r_geo_grid(rows, alpha, limit)[1, 0]
    np.testing.assert_allclose(rg, direct.r_geo, rtol=0, atol=1e-12)
    r = sens.r_grid(rows, rg, np.array([override["fusion.beta"]]))[0]
    np.testing.assert_allclose(r, direct.r, rtol=0, atol=1e-12)
    states = sens.replay_gate(r[None, :], np.array([override["gate.pass_above"]]),
                              np.array([override["gate.reject_below"]]), rows.counts,
                              rows.group)[0]
    want = np.array([{"pass": 0, "degraded": 1, "reject": 2}[str(g)] for g in direct.gate])
    assert np.array_equal(states, want)
    # the stacked per-run replay gives the same failure-zone share as the engine's gate
    shares, mism = sens.zone_not_passed(
        rows, r[None, None, :], np.array([override["gate.pass_above"]]),
        np.array([override["gate.reject_below"]]), np.zeros((1, 4), dtype=np.int64))
    zone = ~direct.watchdog & np.isin(direct.tile, ["T4", "T5", "T6", "T7", "T8"])
    assert mism is None
    assert zone.any()
    assert shares["glass"][0] == pytest.approx(np.mean(direct.gate[zone] != "pass"),
                                                   abs=1e-12)


def test_sweep_document_and_outputs(glass_run, tmp_path):
    world, run = glass_run
    fams = {}
    for name in sens.FAMILIES:
        p = get_profile(name)
        _, rows = _table_and_rows(world, run, p)
        fams[name] = (p, rows, {})
    doc = sens.sweep(fams)
    json.dumps(doc, allow_nan=False)  # strict JSON
    for fam in doc["families"].values():
        ax = fam["axes"]
        own = fam["own"]
        assert own["alpha"] in ax["alpha"]
        assert own["limit"] in ax["limit"]
        # the engine agrees with the closed form at the family's own point
        assert fam["checks"]["sim_r_geo_max_abs_diff"] <= 1e-12
        assert fam["checks"]["sim_r_max_abs_diff"] <= 1e-12
        assert fam["checks"]["sim_gate_mismatches"] == 0
        # only glass ran: no clean reference, so no separation or AUROC to show
        assert fam["auroc"] == {}
    lines = sens.report_lines(doc, "figures/sensitivity.png")
    text = "\n".join(lines)
    assert "| alpha | **0.6** |" in text
    assert "No real" not in text  # no note unless the caller adds one
    path = tmp_path / sens.write_figure(doc, tmp_path)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_auroc_and_separation_against_a_direct_count():
    # two conditions, hand-made rows: AUROC by counting pairs, separation by tile means
    rng = np.random.default_rng(2)
    n = 60
    cond = np.array(["clean"] * n + ["glass"] * n)
    tile = np.array((["T5"] * 30 + ["T1"] * 30) * 2)
    v = np.concatenate([rng.uniform(0.9, 1.0, n), rng.uniform(0.4, 1.0, n)])
    q = rng.uniform(0.0, 3.0, 2 * n)
    rows = sens.SweepRows(
        group=np.repeat([0, 1], n), is_scan=np.ones(2 * n, bool), v=v, q=q,
        n_valid=np.full(2 * n, 180), ok=np.ones(2 * n, bool), r_cross=rng.uniform(0, 1, 2 * n),
        camera=True, condition=cond, tile=tile, counts=np.tile([5, 10], (2 * n, 1)),
        engine_r_geo=np.full(2 * n, np.nan), engine_r=np.full(2 * n, np.nan),
        engine_gate=np.full(2 * n, -1, np.int8))
    p = get_profile("paper")
    doc = sens.sweep({"paper": (p, rows, {})}, sens.Grid(alpha=(0.6,), var_max=(2.0,),
                                                        beta=(0.69,), pass_above=(0.6,),
                                                        reject_below=(0.3,)))
    fam = doc["families"]["paper"]
    s = np.maximum(0, 1 - q / 2.0)
    rg = 0.6 * v + 0.4 * s
    r = np.minimum(0.69 * rg + 0.31 * rows.r_cross, 1.0)
    f = r[(cond == "glass") & (tile == "T5")]
    c = r[(cond == "clean") & (tile == "T5")]
    pairs = sum((x < y) + 0.5 * (x == y) for x in f for y in c)
    assert fam["auroc"]["glass"][0][0][0] == pytest.approx(pairs / (f.size * c.size), abs=1e-12)
    means = {(k, t): rg[(cond == k) & (tile == t)].mean() for k in ("clean", "glass")
             for t in ("T1", "T5")}
    sep = min(means["clean", "T1"], means["clean", "T5"]) / min(means["glass", "T1"],
                                                                 means["glass", "T5"])
    assert fam["separation"][0][0] == pytest.approx(sep, abs=1e-12)


@pytest.mark.skipif(not REAL.is_dir(), reason="real recordings not available (../shared absent)")
def test_real_recording_grid_point_matches_score_bag():
    from sentinel_slam.apps.scoring import score_bag

    bag = sens.real_recordings(REAL)["aces3"]
    for name in sens.FAMILIES:
        base = get_profile(name)
        rows = sens.rows_from_bag(bag, base, "aces3")
        point = base.with_values({"geometric.alpha": 0.8, "gate.pass_above": 0.7,
                                     "gate.reject_below": 0.2})
        want: list = []
        score_bag(bag, None, point, lidar_only=True, progress=False, on_verdict=want.append)
        want_rg = np.array([v.r_geo for v in want])
        want_gate = np.array([_CODE[v.gate] for v in want])
        limit = np.array([base.geometric.var_max if name == "paper"
                          else base.geometric.rel_var_max])
        rg = sens.r_geo_grid(rows, np.array([0.8]), limit)[0, 0]
        np.testing.assert_allclose(rg, want_rg, rtol=0, atol=1e-12)
        states = sens.replay_gate(rg[None, :], np.array([0.7]), np.array([0.2]), rows.counts,
                                  rows.group)[0]
        assert np.array_equal(states, want_gate), name
