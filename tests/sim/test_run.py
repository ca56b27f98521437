"""SimRun: the contract the engine and the experiment rely on, determinism, faults, scores."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sentinel_slam.core import Engine
from sentinel_slam.params import get_profile
from sentinel_slam.sim import BeamEvent, builtin_world, simulate_run
from sentinel_slam.sim.world import FaultSpec
from sentinel_slam.types import CameraModel, DepthFrame, Scan, Transform, VerdictKind


@pytest.fixture(scope="module")
def short_run():
    return simulate_run(builtin_world("arena", "mirror").with_duration(6.0), trial=1, seed=3)


def test_contract_types_and_counts(short_run):
    run = short_run
    assert len(run.scans) == 60
    assert len(run.depth_frames) == 30
    s = run.scans[0]
    assert isinstance(s, Scan)
    assert s.ranges.dtype == np.float32
    assert s.n_beams == 1800
    assert isinstance(s.stamp_ns, int)
    assert s.frame == "laser"
    assert s.angle_min == pytest.approx(-math.pi)
    assert s.angles()[-1] == pytest.approx(math.pi)
    assert s.range_min == pytest.approx(0.05)
    assert s.range_max == pytest.approx(12.0)
    f = run.depth_frames[0]
    assert isinstance(f, DepthFrame)
    assert f.encoding == "16UC1"
    assert f.image.dtype == np.uint16
    assert isinstance(run.camera, CameraModel)
    assert (run.camera.width, run.camera.height) == (
        f.width, f.height)
    assert run.extrinsic.target == "camera_depth_optical_frame"
    assert run.extrinsic.source == "laser"
    pairs = {(t.target, t.source) for t in run.tf_static}
    assert pairs == {("base_link", "laser"), ("base_link", "camera_link"),
                     ("camera_link", "camera_depth_optical_frame")}
    assert len(run.scan_poses) == len(run.scans) == run.beam_events.shape[0]
    assert run.beam_events.dtype == np.int8
    assert run.beam_surfaces.dtype == np.int16
    assert run.true_ranges.shape == (60, 1800)
    assert len(run.ground_truth) == 300
    assert len(run.odometry_filtered) == 300
    assert len(run.wheel_odometry) == 120
    assert len(run.imu) == 408
    assert run.scan_qos == "best_effort"
    assert run.depth_model == "paper"


def test_extrinsic_maps_the_laser_axis_to_the_optical_axis(short_run):
    # A point 1 m ahead of the laser lies ahead of the camera (z forward), centred in x.
    p = short_run.extrinsic.apply(np.array([[1.0, 0.0, 0.0]]))[0]
    assert p[2] == pytest.approx(1.0 - 0.09)
    assert p[0] == pytest.approx(0.0, abs=1e-12)
    assert p[1] == pytest.approx(0.14 - 0.18)   # the laser plane is 4 cm above the camera (y down)
    chain = short_run.tf_static[1] @ short_run.tf_static[2]
    assert isinstance(chain, Transform)


def test_events_are_time_ordered_with_distinct_stamps_per_topic(short_run):
    events = list(short_run.events())
    stamps = [s for _, s, _ in events]
    assert stamps == sorted(stamps)
    per_topic: dict[str, list[int]] = {}
    for topic, st, _ in events:
        per_topic.setdefault(topic, []).append(st)
    for topic, st in per_topic.items():
        assert len(set(st)) == len(st), topic
    assert events[0][0] == "/tf_static"
    i_info = next(i for i, e in enumerate(events) if e[0] == "/camera/depth/camera_info")
    assert events[i_info + 1][0] == "/camera/depth/image_rect_raw"
    assert len(per_topic["/scan"]) == 60


def test_deterministic_per_seed_and_trials_differ():
    w = builtin_world("arena", "glass").with_duration(2.0)
    a, b = simulate_run(w, 2, 5), simulate_run(w, 2, 5)
    c = simulate_run(w, 3, 5)
    assert all(np.array_equal(x.ranges, y.ranges) for x, y in zip(a.scans, b.scans, strict=True))
    assert all(np.array_equal(x.image, y.image)
               for x, y in zip(a.depth_frames, b.depth_frames, strict=True))
    assert np.array_equal(a.odometry_filtered.x, b.odometry_filtered.x)
    assert not all(np.array_equal(x.ranges, y.ranges)
                   for x, y in zip(a.scans, c.scans, strict=True))


def test_beam_bookkeeping_flags_failure_surfaces(short_run):
    run = short_run
    fail = run.failure_beams()
    names = np.array(run.wall_names)
    hit = run.beam_surfaces >= 0
    assert np.all(np.char.startswith(names[run.beam_surfaces[fail]].astype(str), "obstacle."))
    # Mirror beams mostly fold; opaque-wall beams come back true.
    assert np.mean(run.beam_events[fail] == BeamEvent.SPECULAR) > 0.7
    assert np.mean(run.beam_events[hit & ~fail] == BeamEvent.DIFFUSE) > 0.97
    wrong = run.corrupted_beams(0.05)
    assert wrong[fail].mean() > 0.7
    assert wrong[~fail].mean() < 0.03


def test_dropouts_remove_scans_and_are_recorded():
    w = builtin_world("arena").with_duration(5.0)
    w = w.with_faults(FaultSpec(dropouts=((1.0, 1.5),)))
    run = simulate_run(w, 0, 0)
    t = np.array([(s.stamp_ns - run.start_ns) * 1e-9 for s in run.scans])
    assert not np.any((t >= 1.0) & (t < 2.5))
    assert len(run.scans) == 50 - 15
    assert run.dropouts == [(1.0, 1.5)]
    assert run.metadata()["sentinel_sim.dropouts"] == "1:1.5"
    stalls = simulate_run(w.with_faults(FaultSpec(stall_rate_per_min=120.0)), 0, 0)
    assert len(stalls.dropouts) > 0
    assert len(stalls.scans) < 50


def _score(run, params):
    eng = Engine(params, run.camera, run.extrinsic)
    out = []
    for _, stamp, value in run.events():
        if isinstance(value, Scan):
            out.extend(eng.feed_scan(value))
        elif isinstance(value, DepthFrame):
            out.extend(eng.pace(stamp))
            eng.feed_depth(value)
        else:
            out.extend(eng.pace(stamp))
    return [v for v in out if v.kind is VerdictKind.SCAN]


def test_clean_arena_scores_high_and_agrees_with_the_camera():
    run = simulate_run(builtin_world("arena", "clean").with_duration(12.0), 0, 0)
    vs = _score(run, get_profile("paper"))
    r_geo = np.array([v.r_geo for v in vs])
    r_cross = np.array([v.r_cross for v in vs[10:]])   # after the first cross-modal update
    assert r_geo.min() > 0.9
    assert np.median(r_cross) > 0.95
    assert r_cross.min() > 0.85
    assert min(v.n_compare for v in vs[10:]) >= 10


def test_mirror_breaks_agreement_where_the_camera_sees_it():
    # Facing the obstacle's mirror face from T3 (robot heading north, mirror on its left front).
    run = simulate_run(builtin_world("arena", "mirror").with_duration(20.0), 0, 0)
    clean = simulate_run(builtin_world("arena", "clean").with_duration(20.0), 0, 0)
    p = get_profile("paper")
    rc_m = np.array([v.r_cross for v in _score(run, p)])
    rc_c = np.array([v.r_cross for v in _score(clean, p)])
    assert rc_m[10:].min() < rc_c[10:].min() - 0.05


def test_x4_preset_reports_no_return_as_zero_in_its_own_frame():
    w = builtin_world("arena").with_duration(1.0).with_sensors(lidar_preset="ydlidar_x4",
                                                                depth_enabled=False)
    run = simulate_run(w, 0, 0)
    s = run.scans[0]
    assert s.n_beams == 500
    assert s.frame == "laser_frame"
    assert s.range_min == pytest.approx(0.12)
    assert np.all(np.isfinite(s.ranges))            # 0.0, never inf
    assert np.any(s.ranges == 0.0)                  # cardboard drops some returns
    assert run.camera is None
    assert run.depth_frames == []
    assert {t.source for t in run.tf_static} == {"laser_frame"}


def test_depth_model_switch_selects_the_reflective_optics():
    w = builtin_world("arena", "mirror")
    lib = w.materials
    paper = lib["mirror"].band("ir850", "paper").probabilities(0.3)
    lit = lib["mirror"].band("ir850", "").probabilities(0.3)
    assert paper[0] > 0.9
    assert lit[2] > 0.5
    assert lib["glass"].band("ir850", "paper") is lib["glass"].band("ir850", "")
    run = simulate_run(w.with_duration(1.0).with_sensors(depth_model="literature"), 0, 0)
    assert run.depth_model == "literature"
    assert run.metadata()["sentinel_sim.depth_model"] == "literature"


def test_visible_stereo_sees_glass_that_ir_sees_through():
    lib = builtin_world("arena").materials
    assert lib["glass"].band("visible").probabilities(0.5)[0] > 0.5      # a surface
    assert lib["glass"].band("ir850").probabilities(0.5)[1] > 0.5        # transmitted
    w = builtin_world("arena", "glass").with_duration(0.5).with_sensors(
        depth_preset="stereo_visible_640x360")
    run = simulate_run(w, 0, 0)
    assert run.depth_frames[0].image.shape == (360, 640)


def test_corridor_sheets_appear_and_disappear_in_the_scans():
    w = builtin_world("corridor").with_sensors(depth_enabled=False)
    run = simulate_run(w, 0, 0)
    t = np.array([(s.stamp_ns - run.start_ns) * 1e-9 for s in run.scans])
    fail = run.failure_beams().mean(axis=1)
    assert np.all(fail[(t >= 10.0) & (t < 19.9)] == 1.0)   # the sheets surround the robot
    assert np.all(fail[(t < 9.9) | (t >= 20.0)] == 0.0)
    transmit = (run.beam_events == BeamEvent.TRANSMIT).mean(axis=1)
    assert transmit[(t >= 10.0) & (t < 19.9)].mean() > 0.5  # acrylic mostly lets the beam through


def test_the_obstacle_covers_a_small_share_of_each_scan():
    # The geometric fact behind issue 9: from every tile the obstacle is 12-19 % of the scan.
    w = builtin_world("arena", "glass").with_sensors(depth_enabled=False)
    run = simulate_run(w, 0, 0)
    share = run.failure_beams().mean(axis=1)
    tiles = w.tiles_at(np.array([p.x for p in run.scan_poses]),
                       np.array([p.y for p in run.scan_poses]))
    per_tile = [share[tiles == name].mean() for name in w.tile_names]
    assert min(per_tile) > 0.10
    assert max(per_tile) < 0.21
