"""Detection analysis: labels from the simulator, ROC/AUROC against brute force, a short run
end to end through the engine, the report section and figures."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

from sentinel_slam.paper.analysis import detection as D
from sentinel_slam.paper.analysis import detection_report
from sentinel_slam.params import Params
from sentinel_slam.sim.materials import BeamEvent


@pytest.fixture(scope="module")
def runs():
    from sentinel_slam.sim import builtin_world, simulate_run

    out = {}
    for cond in ("clean", "mirror", "shining"):
        w = builtin_world("arena", condition=cond).with_duration(8.0)
        out[cond] = simulate_run(w, trial=0, seed=0)
    return out


@pytest.fixture(scope="module")
def detections(runs):
    return [D.detect_run(r, Params()) for r in runs.values()]


def auroc_pairs(scores, positive):
    s = np.where(np.isfinite(scores), scores, 1.0)
    pos, neg = s[positive], s[~positive]
    wins = [(1.0 if a < b else 0.5 if a == b else 0.0) for a, b in itertools.product(pos, neg)]
    return float(np.mean(wins))


@pytest.mark.parametrize("seed", range(4))
def test_auroc_is_the_pairwise_probability(seed):
    rng = np.random.default_rng(seed)
    s = np.round(rng.random(80), 1)            # many ties
    s[rng.random(80) < 0.1] = np.nan
    pos = rng.random(80) < 0.4
    assert D.auroc(s, pos) == pytest.approx(auroc_pairs(s, pos))
    fpr, tpr, _thr = D.roc_curve(s, pos)
    assert fpr[0] == tpr[0] == 0.0
    assert fpr[-1] == tpr[-1] == 1.0
    assert np.all(np.diff(fpr) >= 0)
    assert np.all(np.diff(tpr) >= 0)
    area = float(np.sum(np.diff(fpr) * (tpr[1:] + tpr[:-1]) / 2))
    assert area == pytest.approx(D.auroc(s, pos))
    assert np.isnan(D.auroc(s, np.zeros(80, bool)))


def test_labels_follow_the_ray_bookkeeping(runs):
    clean = D.beam_labels(runs["clean"])
    assert not clean.wrong.any()                       # 1 cm noise never reaches a 5 cm cell
    assert np.array_equal(clean.dropped, ~clean.returned)  # every beam sees a wall
    mirror = D.beam_labels(runs["mirror"])
    folded = mirror.returned & (runs["mirror"].beam_events == BeamEvent.SPECULAR)
    assert folded.sum() > 1000
    assert mirror.wrong[folded].mean() > 0.99
    assert np.all(mirror.cause[mirror.wrong & folded] == D.CAUSES.index("folded"))
    diffuse = mirror.returned & (runs["mirror"].beam_events == BeamEvent.DIFFUSE)
    assert mirror.wrong[diffuse].mean() < 0.001
    share = mirror.corrupted_share
    assert share.shape == (len(runs["mirror"].scans),)
    assert np.all(share >= 0.05)
    assert 0.15 < mirror.fov.mean() < 0.3              # 87 deg of 360


def test_reference_map_is_the_clean_walls_the_lidar_sees(runs):
    m = D.reference_map(runs["mirror"].world)
    assert m.n_segments == 8                           # 4 arena walls + 4 obstacle faces
    assert np.all(np.abs(m.segments) < 2.5)            # none of the room walls


def test_localised_poses_have_the_stated_error(runs):
    run = runs["clean"]
    st, x, y, _yaw, _v, _w = D.localised_poses(run, seed=3)
    gt = run.ground_truth
    assert np.array_equal(st, gt.stamp_ns)
    ex = np.concatenate([x - gt.x, y - gt.y])
    assert 0.005 < ex.std() < 0.04
    again = D.localised_poses(run, seed=3)
    assert np.array_equal(again[1], x)


def test_short_runs_end_to_end(detections):
    doc = D.summarise(detections)
    json.dumps(doc)                                     # plain JSON types
    cl, mi = doc["conditions"]["clean"], doc["conditions"]["mirror"]
    assert cl["mask_removed_share"] < 0.01
    pr = mi["beam_pr"]["mask/fov"]
    assert pr["precision"] >= 0.9
    assert pr["recall"] >= 0.9
    assert mi["auroc"]["map"] > 0.95
    assert mi["auroc"]["sector"] > 0.95
    for k in D.SCORES:
        assert k in mi["auroc"]
    assert "mask_fov/mirror" in doc["targets"]


def test_report_section_and_figures(detections, tmp_path):
    doc = D.summarise(detections)
    figs = detection_report.write_figures(detections, doc, tmp_path)
    assert figs == ["figures/detection_roc.png", "figures/detection_beams.png"]
    for f in figs:
        assert (tmp_path / f).stat().st_size > 1000
    text = "\n".join(detection_report.report_lines(doc, figs))
    assert "AUROC" in text
    assert "mirror" in text
    assert "figures/detection_roc.png" in text
    assert detection_report.report_lines(None) == []
