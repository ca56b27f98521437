"""The experiment report's profiles side by side (issue 8): the same simulated scans scored by a
second profile, the separation measures beside the experiment's own."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sentinel_slam.cli import main
from sentinel_slam.core import Engine
from sentinel_slam.paper import experiment as ex
from sentinel_slam.paper.analysis.report import render_report
from sentinel_slam.paper.profiles import auc_lower
from sentinel_slam.params import get_profile
from sentinel_slam.types import VerdictKind

SHORT = ["--conditions", "clean,glass", "--trials", "1", "--duration", "6",
         "--corridor-trials", "0", "--quiet", "--jobs", "1"]


@pytest.fixture(scope="module")
def result():
    config = ex.ExperimentConfig(conditions=("clean", "glass"), trials=1, corridor_trials=0)
    paper = get_profile("paper")
    outputs = [ex.run_one(t) for t in ex.plan(config, paper)]
    return outputs, ex.analyse(outputs, config, paper)


def test_second_profile_r_geo_is_the_engine_s(result):
    outputs, _ = result
    o = outputs[1]  # glass
    assert [q.profile for q in o.task.compare] == ["deployment"]
    world = ex.load_sim_world("arena", "glass", None)
    from sentinel_slam.sim import simulate_run

    run = simulate_run(world, trial=0, seed=0)
    eng = Engine(get_profile("deployment"), run.camera, run.extrinsic)
    ref = np.array([v.r_geo for v in run.drive(eng) if v.kind is VerdictKind.SCAN])
    np.testing.assert_array_equal(o.compare_r_geo[0], ref)
    assert not np.array_equal(o.compare_r_geo[0], o.table.r_geo[~o.table.watchdog])


def test_summary_side_by_side(result):
    outputs, res = result
    doc = res.summary["profiles"]
    assert doc["profiles"] == ["paper", "deployment"]
    paper, dep = doc["results"]["paper"], doc["results"]["deployment"]
    # the experiment's own profile: the same per-tile statistics as the main tables
    for c in ("clean", "glass"):
        assert paper[c]["min"] == pytest.approx(res.summary["conditions"][c]["min"], abs=1e-12)
    assert paper["glass"]["separation"] == pytest.approx(res.summary["separation"], abs=1e-12)
    # AUC recomputed from the columns
    zone = list(doc["failure_zone"])
    tiles = {c: np.concatenate([o.table.tile[~o.table.watchdog] for o in outputs
                                if o.task.condition == c]) for c in ("clean", "glass")}
    rg = {c: np.concatenate([o.compare_r_geo[0] for o in outputs if o.task.condition == c])
          for c in ("clean", "glass")}
    want = auc_lower(rg["glass"][np.isin(tiles["glass"], zone)],
                     rg["clean"][np.isin(tiles["clean"], zone)])
    assert dep["glass"]["auc"] == pytest.approx(want, abs=1e-12)
    assert dep["clean"]["separation"] == pytest.approx(1.0)


def test_report_section_and_its_sentence(result):
    _, res = result
    text = render_report(res.summary)
    assert "## Profiles side by side" in text
    assert "| glass | deployment |" in text
    assert "`deployment` against `paper`: AUC " in text
    # the summary read back from JSON re-renders the same report
    back = json.loads(json.dumps(_json(res.summary)))
    assert render_report(back) == text


def _json(doc):
    from sentinel_slam.paper.analysis.summary import json_ready

    return json_ready(doc)


def test_no_comparison_when_profiles_equal_or_none():
    paper = get_profile("paper")
    cfg = ex.ExperimentConfig(conditions=("clean",), trials=1, corridor_trials=0,
                              compare_profiles=("paper",))
    assert ex.compare_params(cfg, paper) == ()
    cfg = ex.ExperimentConfig(compare_profiles=("paper", "deployment"))
    assert [q.profile for q in ex.compare_params(cfg, get_profile("deployment"))] == ["paper"]


def test_cli_profile_options(tmp_path, capsys):
    out = tmp_path / "dep"
    assert main(["experiment", "--out", str(out), "--profile", "deployment", *SHORT]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["profile"] == "deployment"
    assert s["profiles"]["profiles"] == ["deployment", "paper"]
    report = (out / "report.md").read_text()
    assert "## Profiles side by side" in report
    assert "reject < 0.3 after 0.5 s (in scan periods, at least 2 frames), restore after 1 s" \
        in report
    none = tmp_path / "none"
    assert main(["experiment", "--out", str(none), "--compare-profiles", "none", *SHORT]) == 0
    s = json.loads((none / "summary.json").read_text())
    assert s["profile"] == "paper"  # the paper's experiment, whatever the shipping default
    assert s.get("profiles") is None
    assert "Profiles side by side" not in (none / "report.md").read_text()
    capsys.readouterr()
    assert main(["experiment", "--out", str(tmp_path / "x"), "--compare-profiles",
                 "paper,office", *SHORT]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "unknown profile 'office'" in err[0]
    assert not (tmp_path / "x").exists()
    with pytest.raises(SystemExit) as exc:  # argparse: not allowed with --params
        main(["experiment", "--out", str(tmp_path / "y"), "--profile", "paper", "--params",
              str(tmp_path / "p.yaml"), *SHORT])
    assert exc.value.code == 2
    assert "not allowed with" in capsys.readouterr().err
