"""The engine with detection: paper outputs untouched, gate mode mask, the per-beam cross hold,
parameters."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from sentinel_slam.cli import main
from sentinel_slam.core import Engine
from sentinel_slam.core.cross_modal import Comparison, CrossModalScorer, comparison_result
from sentinel_slam.core.detectors.beam_cross import BeamCrossHold, parallax_zone
from sentinel_slam.core.gate import masked_ranges
from sentinel_slam.errors import ParameterError
from sentinel_slam.params import BEAM_SUITE, Params
from sentinel_slam.types import GateState, Pose2D, Scan, Transform, VerdictKind

from .conftest import room_scan

_PAPER_FIELDS = ("stamp_ns", "r_geo", "r_cross", "r", "validity", "variance", "n_beams",
                 "n_valid", "n_compare", "n_agree", "gate", "reason", "kind")


@pytest.fixture(scope="module")
def mirror_run():
    from sentinel_slam.sim import builtin_world, simulate_run

    world = builtin_world("arena", condition="mirror").with_duration(8.0)
    return simulate_run(world, trial=0, seed=0)


def _feed(engine, run, poses=False):
    out = []
    gt = run.ground_truth
    events = []
    if poses:
        events += [(int(s), 0, i) for i, s in enumerate(gt.stamp_ns)]
    events += [(f.stamp_ns, 1, i) for i, f in enumerate(run.depth_frames)]
    events += [(s.stamp_ns, 2, i) for i, s in enumerate(run.scans)]
    for stamp, kind, i in sorted(events):
        if kind == 0:
            engine.feed_pose(Pose2D(float(gt.x[i]), float(gt.y[i]), float(gt.yaw[i]), stamp),
                             float(gt.v[i]), float(gt.w[i]))
        elif kind == 1:
            engine.feed_depth(run.depth_frames[i])
        else:
            out.extend(engine.feed_scan(run.scans[i]))
    return [v for v in out if v.kind is VerdictKind.SCAN]


def test_detection_leaves_every_paper_output_bit_identical(mirror_run):
    paper = _feed(Engine(Params(), mirror_run.camera, mirror_run.extrinsic), mirror_run)
    det = Params().with_detectors(*BEAM_SUITE)
    eng = Engine(det, mirror_run.camera, mirror_run.extrinsic)
    from sentinel_slam.paper.analysis.detection import reference_map

    eng.set_map(reference_map(mirror_run.world), mirror_run.tf_static[0])
    withdet = _feed(eng, mirror_run, poses=True)
    assert len(paper) == len(withdet) == len(mirror_run.scans)
    for a, b in zip(paper, withdet, strict=True):
        for f in _PAPER_FIELDS:
            assert getattr(a, f) == getattr(b, f), f
        assert a.adapted.tobytes() == b.adapted.tobytes()
        assert a.mask is None
        assert a.detection is None
        assert b.mask is not None
        assert b.mask.shape == b.scan.ranges.shape
    d = withdet[-1].detection
    assert set(d) == {"sector", "beam_cross", "map", "ghost"}
    assert 0.0 <= d["sector"].score <= 1.0
    assert 0.0 <= d["map"].score <= 1.0
    assert d["map"].reason == ""
    assert d["ghost"].reason == ""
    # the mirror is in view of the camera and of the map: both find ghosts
    assert sum(v.detection["ghost"].values["n_ghost"] for v in withdet) > 1000
    assert sum(v.detection["beam_cross"].values.get("n_cross_disagree", 0)
               for v in withdet) > 50
    # the mask is the OR of the masking detectors' flags over the valid beams
    for v in withdet[::25]:
        want = np.zeros(v.n_beams, bool)
        for name in ("beam_cross", "map", "ghost"):
            if v.detection[name].flags is not None:
                want |= v.detection[name].flags
        valid = np.isfinite(v.scan.ranges) & (v.scan.ranges > v.scan.range_min) \
            & (v.scan.ranges < v.scan.range_max)
        assert np.array_equal(v.mask, want & valid)


def test_comparison_result_is_score(mirror_run):
    from sentinel_slam.core import score_geometric

    sc = CrossModalScorer(Params().cross_modal, mirror_run.camera, mirror_run.extrinsic)
    for k in range(0, 30, 3):
        scan, frame = mirror_run.scans[k], mirror_run.depth_frames[k // 2]
        valid = score_geometric(scan)[1]
        assert comparison_result(sc.compare(scan, valid, frame), sc.params) == \
            sc.score(scan, valid, frame)
    assert comparison_result("depth size mismatch", sc.params).reason == "depth size mismatch"


def test_gate_mode_mask_publishes_only_the_masked_beams_as_inf(mirror_run):
    p = Params().with_detectors(*BEAM_SUITE).with_values({"gate.mode": "mask"})
    eng = Engine(p, mirror_run.camera, mirror_run.extrinsic)
    from sentinel_slam.paper.analysis.detection import reference_map

    eng.set_map(reference_map(mirror_run.world), mirror_run.tf_static[0])
    vs = _feed(eng, mirror_run, poses=True)
    n_masked = 0
    for v in vs:
        assert v.gate is not GateState.REJECT
        r, a, m = v.scan.ranges, v.adapted, v.mask
        assert a.dtype == r.dtype
        assert a.shape == r.shape
        assert np.all(np.isposinf(a[m]))
        assert a[~m].tobytes() == r[~m].tobytes()          # the rest bit-identical
        n_masked += int(m.sum())
        assert v.n_masked == int(m.sum())
    assert n_masked > 1000


def test_gate_mode_mask_still_rejects_whole_scans():
    p = Params().with_detectors(*BEAM_SUITE).with_values({"gate.mode": "mask"})
    eng = Engine(p)
    bad = np.full(360, np.inf, dtype=np.float32)
    vs = []
    for k in range(8):
        s = Scan(ranges=bad, angle_min=-math.pi, angle_increment=2 * math.pi / 360,
                 range_min=0.1, range_max=12.0, stamp_ns=k * 100_000_000, scan_time=0.1)
        vs += eng.feed_scan(s)
    assert vs[-1].gate is GateState.REJECT
    assert np.all(np.isposinf(vs[-1].adapted))
    assert vs[0].gate is GateState.DEGRADED
    assert np.shares_memory(vs[0].adapted, bad)  # nothing masked: the input itself


def test_masked_ranges_keeps_nan_payloads_and_returns_the_input_when_empty():
    r = np.array([1.0, np.nan, 2.0, 3.0], dtype=np.float32)
    r.view(np.uint32)[1] = 0x7FC00ABC
    assert masked_ranges(r, np.zeros(4, bool)) is r
    out = masked_ranges(r, np.array([False, False, True, False]))
    assert out.view(np.uint32)[1] == 0x7FC00ABC
    assert np.isposinf(out[2])
    assert out[3] == 3.0


def test_hold_shifts_by_the_yaw_change_and_expires():
    n, inc = 360, 2 * math.pi / 360
    hold = BeamCrossHold(0.25)
    beams = np.arange(100, 110)
    ranges = np.full(n, 2.0, dtype=np.float32)
    comp = Comparison(beam=beams, row=beams * 0, col=beams * 0, z=np.full(10, 2.0),
                      d_cam=np.full(10, 1.0), agree=np.zeros(10, bool))
    ext = Transform.identity()
    hold.update(comp, ranges, 0, 0.0, ext)
    same = hold.lookup(100_000_000, n, 0.0, inc)
    assert set(np.flatnonzero(same.covered)) == set(beams.tolist())
    np.testing.assert_allclose(same.r_cam[beams], 1.0)
    turned = hold.lookup(100_000_000, n, 5 * inc, inc)   # turned left 5 beams
    assert set(np.flatnonzero(turned.covered)) == set((beams - 5).tolist())
    assert hold.lookup(300_000_000, n, 0.0, inc) is None   # older than hold_s
    assert hold.lookup(100_000_000, n + 1, 0.0, inc) is None
    dis = same.disagree(ranges, np.ones(n, bool), 0.3, -math.pi, inc)
    assert set(np.flatnonzero(dis)) == set(beams.tolist())   # 2 m where the camera saw 1 m
    agree = same.disagree(np.full(n, 1.1, np.float32), np.ones(n, bool), 0.3, -math.pi, inc)
    assert not agree.any()


def test_parallax_zone_width_follows_baseline_and_ranges():
    n, inc = 720, 2 * math.pi / 720
    r = np.full(n, 2.0)
    r[300:400] = 0.5                       # a near object in front of a far wall
    valid = np.ones(n, bool)
    th = -math.pi + np.arange(n) * inc
    zone = parallax_zone(r, valid, 0.3, (0.1, 0.0), 0.0, -math.pi, inc)
    b = abs(0.1 * math.sin(th[300]))
    w = math.ceil(b * (1 / 0.5 - 1 / 2.0) / inc) + 1
    assert zone[300 - w:300 + w].all()
    assert not zone[300 - w - 2]
    assert not zone[350]
    assert not parallax_zone(r, valid, 0.3, (0.0, 0.0), 0.0, -math.pi, inc)[290]


def test_detector_reasons_without_map_or_pose(det_params):
    eng = Engine(det_params)
    scan, _ = room_scan(1.0, 1.0, 0.0)
    v = eng.feed_scan(scan)[-1]
    assert math.isnan(v.detection["map"].score)
    assert v.detection["map"].reason == "no map"
    assert v.detection["ghost"].reason == "no map"
    assert not v.mask.any()
    from sentinel_slam.core.map_consistency import SegmentMap

    from .conftest import ROOM
    eng.set_map(SegmentMap(ROOM))
    v = eng.feed_scan(room_scan(1.0, 1.0, 0.0, stamp_ns=100_000_000)[0])[-1]
    assert v.detection["map"].reason == "no pose"
    eng.feed_pose(Pose2D(1.0, 1.0, 0.0, 150_000_000))
    v = eng.feed_scan(room_scan(1.0, 1.0, 0.0, stamp_ns=200_000_000)[0])[-1]
    assert v.detection["map"].score == 1.0
    assert v.detection["map"].reason == ""
    assert v.detection["beam_cross"].reason == "no per-beam cross"
    v = eng.feed_scan(room_scan(1.0, 1.0, 0.0, stamp_ns=900_000_000)[0])[-1]
    assert v.detection["map"].reason == "no pose"          # the pose is 0.75 s old


def test_mask_mode_needs_detection(tmp_path, capsys):
    none_masks = {"detection.beam_cross.mask": False, "detection.map.mask": False,
                  "detection.ghost.mask": False}
    with pytest.raises(ParameterError, match=r"gate\.mode"):
        Params().with_values({**none_masks, "gate.mode": "mask"})
    f = tmp_path / "p.yaml"
    # the shipping profile has masking detectors on: the mask gate alone works
    f.write_text(yaml.safe_dump({"sentinel": {"ros__parameters": {"gate": {"mode": "mask"}}}}))
    assert main(["params", "--check", str(f)]) == 0
    assert "gate.mode mask: /scan_adapted drops the beams flagged by" in capsys.readouterr().out
    # no detector that masks: one line naming the key and what to switch on
    f.write_text(yaml.safe_dump({"sentinel": {"ros__parameters": {
        "gate": {"mode": "mask"},
        "detection": {k: {"enabled": False} for k in ("evidence", "mirror", "flicker",
                                                             "scan_mirror", "scan_glass")}
        | {k.split(".")[1]: {"mask": False} for k in none_masks}}}}))
    assert main(["params", "--check", str(f)]) == 2
    err = capsys.readouterr().err
    assert "gate.mode" in err
    assert "detection.<name>.enabled" in err
    assert err.count("\n") == 1
    f.write_text(yaml.safe_dump({"sentinel": {"ros__parameters": {
        "detection": {"sector": {"statistic": "median"}}}}}))
    assert main(["params", "--check", str(f)]) == 2
    assert "detection.sector.statistic" in capsys.readouterr().err
