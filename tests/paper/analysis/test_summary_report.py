"""summary.json, pertile.csv, the claims and report.md from synthetic tables."""

from __future__ import annotations

import csv
import dataclasses
import json

import numpy as np
import pytest

from sentinel_slam.paper.analysis.aggregate import PAPER_TABLE, condition_stats
from sentinel_slam.paper.analysis.claims import check_claims
from sentinel_slam.paper.analysis.report import render_report, robot_lines
from sentinel_slam.paper.analysis.summary import (
    PERTILE_COLUMNS,
    build_summary,
    write_json,
    write_pertile_csv,
)
from sentinel_slam.paper.analysis.table import concat_tables
from sentinel_slam.paper.analysis.tiles import PAPER_TILES
from sentinel_slam.params import Params, params_to_dict

from .conftest import synthetic_run


def _paper_as_data():
    runs = [synthetic_run(c, 0, row["tiles"], per_tile=5, noise=0.0, rng_seed=i)
            for i, (c, row) in enumerate(PAPER_TABLE.items())]
    table = concat_tables(runs)
    stats = {c: condition_stats(table, c) for c in PAPER_TABLE}
    p = Params()
    summary = build_summary(stats, config={"seed": 0, "trials": 1, "duration_s": 60.0},
                            params=params_to_dict(p), profile=p.profile, world="arena",
                            n_verdicts=len(table))
    return table, stats, summary


def test_summary_keys_and_strict_json(tmp_path):
    _, stats, summary = _paper_as_data()
    path = tmp_path / "summary.json"
    write_json(summary, path)
    doc = json.loads(path.read_text())
    for cond in PAPER_TABLE:
        c = doc["conditions"][cond]
        assert set(c["tiles"]) == set(PAPER_TILES)
        for key in ("mean", "min", "failure_zone_mean"):
            assert isinstance(c[key], float)
        assert set(c["states"]) == {"pass", "noise", "reject"}
        assert sorted([n for names in c["states"].values() for n in names]) == sorted(PAPER_TILES)
        assert set(c["pertile"]["T1"]["gate"]) == {"pass", "degraded", "reject"}
    assert doc["scans"] == 5 * 10 * 5
    assert doc["paper"]["glass"]["tiles"]["T5"] == 0.24
    assert doc["separation"] == pytest.approx(stats["clean"].min / stats["glass"].min)
    assert doc["params"]["fusion"]["beta"] == 0.69


def test_paper_table_as_data_agrees_with_itself():
    _, _, summary = _paper_as_data()
    assert summary["comparison"]["state_agreement"] == {"agree": 50, "of": 50}
    verdicts = {c["claim"]: c["verdict"] for c in check_claims(summary)}
    r_geo_claims = [k for k in verdicts if "R_cross" not in k and "Corridor" not in k]
    assert len(r_geo_claims) == 10
    for k in r_geo_claims:
        assert verdicts[k] == "reproduced", k
    assert verdicts["Corridor: scores recover to normal once the acrylic is removed"] == \
        "not evaluated"


def test_claims_fail_on_contrary_data():
    vals = dict(PAPER_TABLE["glass"]["tiles"])
    vals.update({"T4": 0.80, "T5": 0.78})  # two failure-zone tiles only in noise
    table = concat_tables([synthetic_run("glass", 0, vals, noise=0.0),
                           synthetic_run("clean", 0, PAPER_TABLE["clean"]["tiles"], noise=0.0)])
    stats = {c: condition_stats(table, c) for c in ("clean", "glass")}
    summary = build_summary(stats, config={})
    v = {c["claim"]: c for c in check_claims(summary)}
    row = v["Glass drives the failure zone (T4–T8) to reject"]
    assert row["verdict"] == "not reproduced"
    assert "3 of 5 reject" in row["evidence"]
    assert v["Mirror: failure zone in the noise band, no reject"]["verdict"] == "not evaluated"


def test_pertile_csv(tmp_path, two_conditions):
    stats = {c: condition_stats(two_conditions, c) for c in ("clean", "glass")}
    path = tmp_path / "pertile.csv"
    write_pertile_csv(stats, path)
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    assert tuple(rows[0]) == PERTILE_COLUMNS
    assert len(rows) == 1 + 2 * 10
    by = {(r[0], r[1]): r for r in rows[1:]}
    cell = stats["glass"].tiles["T5"]
    assert float(by[("glass", "T5")][2]) == cell.r_geo
    assert int(by[("glass", "T5")][3]) == cell.n_scans
    assert by[("glass", "T5")][4] == "reject"


def test_report_mentions_every_part():
    _, _, summary = _paper_as_data()
    summary["claims"] = check_claims(summary)
    text = render_report(summary, figures=["figures/reliability_map.png"])
    for needle in ("ours beside the paper", "State agreement with the paper: 50 of 50",
                   "Separation", "The paper's claims, checked", "Reachability",
                   "Corridor scenario", "Depth camera material behaviour", "Parameter profile",
                   "![figures/reliability_map.png](figures/reliability_map.png)",
                   "glass prints R̄ = 0.651 but its tiles average 0.603"):
        assert needle in text, needle
    # One row per condition for ours, paper and the difference.
    assert text.count("| ours |") == 5


def _phase(r_geo, r, passed=0.0):
    d = {"mean": r_geo, "std": 0.01, "p10": r_geo - 0.01, "p90": r_geo + 0.01, "n": 100}
    dr = {**d, "mean": r}
    return {"n_scans": 100, "r_geo": d, "r_cross": d, "r": dr,
            "gate": {"pass": passed, "degraded": 1.0 - passed, "reject": 0.0}}


def _corridor_verdicts(normal, acrylic, recovery):
    summary = {"conditions": {}, "corridor": {"phases": {
        "normal": _phase(*normal), "acrylic": _phase(*acrylic), "recovery": _phase(*recovery)}}}
    return [r["verdict"] for r in check_claims(summary) if r["claim"].startswith("Corridor")]


@pytest.mark.parametrize(
    ("normal", "acrylic", "recovery", "drop", "recover"),
    [((0.82, 0.91, 1.0), (0.30, 0.40, 0.0), (0.82, 0.90, 1.0), "reproduced", "reproduced"),
     ((0.50, 0.60, 1.0), (0.45, 0.55, 0.0), (0.50, 0.60, 1.0), "not reproduced", "reproduced"),
     ((0.82, 0.91, 1.0), (0.30, 0.40, 0.0), (0.70, 0.80, 1.0), "reproduced", "not reproduced"),
     # scores recover but the gate does not pass again
     ((0.82, 0.91, 1.0), (0.30, 0.40, 0.0), (0.82, 0.91, 0.5), "reproduced", "not reproduced")],
)
def test_corridor_claims(normal, acrylic, recovery, drop, recover):
    assert _corridor_verdicts(normal, acrylic, recovery) == [drop, recover]


def test_corridor_tiny_drop_is_not_reject():
    # Below the analysis reject line (0.55) but only 0.04 below normal, every scan passed:
    # not what "drops R_geo into reject (0.82 -> 0.28-0.35)" says.
    assert _corridor_verdicts((0.574, 0.70, 1.0), (0.533, 0.64, 1.0),
                              (0.574, 0.70, 1.0))[0] == "not reproduced"
    # A large enough drop with the gate passing every acrylic scan is not it either.
    assert _corridor_verdicts((0.82, 0.91, 1.0), (0.30, 0.70, 1.0),
                              (0.82, 0.91, 1.0))[0] == "not reproduced"
    # The paper's own numbers are.
    assert _corridor_verdicts((0.82, 0.91, 1.0), (0.31, 0.40, 0.1),
                              (0.82, 0.91, 1.0))[0] == "reproduced"


def _summary_of(runs):
    table = concat_tables(runs)
    conds = list(dict.fromkeys(str(c) for c in table.condition))
    return build_summary({c: condition_stats(table, c) for c in conds}, config={})


def test_glass_reject_needs_the_gate():
    # Tile values the paper's, but every glass scan passed by the gate: not "driven to reject".
    glass = synthetic_run("glass", 0, PAPER_TABLE["glass"]["tiles"], noise=0.0)
    glass = dataclasses.replace(glass, verdicts=dataclasses.replace(
        glass.verdicts, gate=np.full(len(glass), "pass")))
    summary = _summary_of([synthetic_run("clean", 0, PAPER_TABLE["clean"]["tiles"], noise=0.0),
                           glass])
    row = next(r for r in check_claims(summary) if r["short"] == "glass rejects")
    assert row["verdict"] == "not reproduced"
    assert "the gate passed 100% of the failure-zone scans" in row["evidence"]


def test_small_reflective_drop_is_not_noise_band():
    # Failure-zone tiles just under 0.90 (a drop of ~0.05 from clean's): in the noise band by
    # the letter, but far from the paper's drop of ~0.18.
    vals = dict(PAPER_TABLE["clean"]["tiles"])
    vals.update(dict.fromkeys(("T4", "T5", "T6", "T7", "T8"), 0.89))
    summary = _summary_of([synthetic_run("clean", 0, PAPER_TABLE["clean"]["tiles"], noise=0.0),
                           synthetic_run("mirror", 0, vals, noise=0.0)])
    rows = {r["short"]: r for r in check_claims(summary)}
    assert rows["mirror noise band"]["verdict"] == "not reproduced"
    assert "% of the paper's" in rows["mirror noise band"]["evidence"]
    # Noise tiles outside the failure zone do not count as the paper's noise tiles.
    vals = dict(PAPER_TABLE["mirror"]["tiles"])
    vals.update({"T4": 0.95, "T5": 0.95, "T2": 0.85, "T10": 0.85})
    summary = _summary_of([synthetic_run("clean", 0, PAPER_TABLE["clean"]["tiles"], noise=0.0),
                           synthetic_run("mirror", 0, vals, noise=0.0)])
    row = {r["short"]: r for r in check_claims(summary)}["reflective 40–50 % noise tiles"]
    assert row["verdict"] == "not reproduced"
    assert "T2, T10 outside the failure zone" in row["evidence"]


def test_report_opens_with_a_generated_summary():
    _, _, summary = _paper_as_data()
    summary["claims"] = check_claims(summary)
    text = render_report(summary)
    head = text[text.index("## Summary"):text.index("## Per-tile R_geo")]
    bullets = [x for x in head.splitlines() if x.startswith("- ")]
    assert len(bullets) == 5
    rows = summary["claims"]
    n_ok = sum(r["verdict"] == "reproduced" for r in rows)
    assert bullets[0].startswith(f"- **{n_ok} of {len(rows)} claims reproduced**")
    # every claim is named in the line of its verdict
    for r in rows:
        line = {"reproduced": bullets[1], "not reproduced": bullets[2],
                "not evaluated": bullets[2]}[r["verdict"]]
        assert r["short"] in line, r["short"]
    assert "50 of 50 tiles" in bullets[3]
    assert "(pass > 0.90, reject < 0.55" in bullets[4]
    assert "(pass > 0.6, reject < 0.3" in bullets[4]
    assert "differ on purpose" in bullets[4]
    # the numbers drive it: a summary with no glass run says so
    summary2 = dict(summary, claims=None, separation=None)
    summary2["conditions"] = {"clean": summary["conditions"]["clean"]}
    head2 = render_report(summary2)
    assert "separation (clean Min / glass Min) not computable" in head2


def test_report_opens_with_what_a_robot_gets():
    table, _, summary = _paper_as_data()
    summary["claims"] = check_claims(summary)
    pr = {"mask/all": {"tp": 90, "fp": 10, "fn": 30}}
    summary["detection"] = {"conditions": {"clean": {"beam_pr": {"mask/all": {
        "tp": 0, "fp": 5, "fn": 0}}, "mask_removed_share": 0.004},
        "glass": {"beam_pr": pr}, "mirror": {"beam_pr": pr}}}
    text = render_report({k: v for k, v in summary.items() if k != "detection"})
    assert text.index("## What a robot gets") < text.index("World `arena`")   # first screen
    assert text.index("## What a robot gets") < text.index("## Summary")
    head = "\n".join(robot_lines(summary))
    bullets = [x for x in head.splitlines() if x.startswith("- ")]
    assert len(bullets) == 5
    assert "precision 0.90 / recall 0.75 over 240 wrong returned beams (glass, mirror)" in \
        bullets[0]
    assert "flags 0.40% of the beams" in bullets[0]
    assert "not run in this experiment (--no-mapless or --no-detection)" in bullets[1]
    assert "not run in this experiment" in bullets[2]
    # the gate's pass share of the failure conditions' failure-zone scans, from the table
    from sentinel_slam.paper.analysis.tiles import FAILURE_ZONE

    fz = np.isin(table.tile, FAILURE_ZONE) & (table.condition != "clean") & ~table.watchdog
    share = np.mean(table.verdicts.gate[fz] == "pass")
    assert f"it passes {100 * share:.0f}% of the failure-zone (T4–T8) scans" in bullets[3]
    assert "did not" not in head
    n_ok = sum(r["verdict"] == "reproduced" for r in summary["claims"])
    assert bullets[4].startswith(f"- **The paper's claims**: {n_ok} of ")
