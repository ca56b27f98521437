"""Engine: LiDAR-only mode, fusion, pairing, rate limit, hold and staleness, outputs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sentinel_slam.core import Engine, score_geometric
from sentinel_slam.errors import ConfigError
from sentinel_slam.params import Params
from sentinel_slam.types import CameraModel, GateState, VerdictKind

from .conftest import depth_frame, forward_extrinsic, make_scan, small_camera

MS = 1_000_000
N = 360
INC = 2 * math.pi / N


def _wall_scan(t_ns, wall_x=2.0, junk=None):
    """A wall at laser x = wall_x ahead (beams within +-60 deg), walls 3 m away elsewhere."""
    th = -math.pi + np.arange(N) * INC
    r = np.full(N, 3.0)
    front = np.abs(th) < math.radians(60)
    r[front] = wall_x / np.cos(th[front])
    if junk is not None:
        r[junk] = np.inf
    return make_scan(r.astype(np.float32), stamp_ns=t_ns, angle_min=-math.pi,
                     angle_increment=INC, scan_time=0.1)


def _wall_depth(t_ns, wall_x=2.0):
    # camera 0.1 m ahead of the laser: optical depth of the wall = wall_x - 0.1
    return depth_frame(np.full((48, 64), round((wall_x - 0.1) * 1000), np.uint16), stamp_ns=t_ns)


def _cam_engine(**values):
    p = Params().with_values(values) if values else Params()
    return Engine(p, small_camera(), forward_extrinsic())


def test_lidar_only_r_equals_r_geo():
    eng = Engine(Params())
    assert eng.lidar_only
    scan = _wall_scan(0)
    (v,) = eng.feed_scan(scan)
    geo, _ = score_geometric(scan)
    assert v.r == v.r_geo == geo.r_geo
    assert (v.r_cross, v.n_compare, v.n_agree) == (0.0, 0, 0)
    assert v.reason == "lidar-only"
    assert v.kind is VerdictKind.SCAN
    assert v.scan is scan
    assert (v.validity, v.variance, v.n_beams, v.n_valid) == (
        geo.validity, geo.variance, geo.n_beams, geo.n_valid)


def test_lidar_only_ignores_depth_and_disabled_cross():
    eng = Engine(Params().with_values({"cross_modal.enabled": False}), small_camera(),
                 forward_extrinsic())
    assert eng.lidar_only
    eng.feed_depth(_wall_depth(0))
    (v,) = eng.feed_scan(_wall_scan(10 * MS))
    assert v.reason == "lidar-only"
    assert v.r == v.r_geo
    assert eng.counters.depth_ignored == 1


def test_camera_without_extrinsic_is_a_config_error():
    with pytest.raises(ConfigError):
        Engine(Params(), camera=small_camera())


def test_no_depth_yet_then_fused():
    eng = _cam_engine()
    (v0,) = eng.feed_scan(_wall_scan(0))
    assert v0.reason == "no depth yet"
    assert v0.r_cross == 0.0
    assert v0.r == pytest.approx(0.69 * v0.r_geo)
    eng.feed_depth(_wall_depth(20 * MS))
    (v1,) = eng.feed_scan(_wall_scan(100 * MS))
    assert v1.reason == ""
    assert v1.r_cross == 1.0
    assert v1.n_compare == v1.n_agree > 10
    assert v1.r == 0.69 * v1.r_geo + (1 - 0.69) * 1.0


def test_fusion_hand_computed():
    eng = _cam_engine()
    eng.feed_scan(_wall_scan(0))
    # depth disagrees on the wall's right half (camera sees 1 m further there)
    img = np.full((48, 64), 1900, np.uint16)
    img[:, 32:] = 2900
    eng.feed_depth(depth_frame(img, stamp_ns=10 * MS))
    (v,) = eng.feed_scan(_wall_scan(100 * MS))
    frac = v.n_agree / v.n_compare
    assert 0.3 < frac < 0.7
    assert v.r_cross == frac
    assert v.r == 0.69 * v.r_geo + (1 - 0.69) * frac


def test_cross_rate_limit_5hz_from_30hz_frames():
    eng = _cam_engine()
    t_scan = 0
    for k in range(90):  # 3 s of 30 Hz depth with 10 Hz scans interleaved
        t = round(k * 1e9 / 30)
        while t_scan <= t:
            eng.feed_scan(_wall_scan(t_scan))
            t_scan += 100 * MS
        eng.feed_depth(_wall_depth(t))
    c = eng.counters
    assert c.depth_frames == 90
    assert c.depth_used == 15  # frames 0, 6, 12, ... (5 Hz)
    assert c.depth_rate_limited == 75


def test_unpaired_frame_does_not_consume_the_rate_slot():
    eng = _cam_engine()
    eng.feed_scan(_wall_scan(0))
    eng.feed_depth(_wall_depth(500 * MS))  # nearest scan is 0.5 s away: > sync tolerance
    assert eng.counters.depth_unpaired == 1
    eng.feed_scan(_wall_scan(550 * MS))
    eng.feed_depth(_wall_depth(560 * MS))
    assert eng.counters.depth_used == 1


def test_pairs_with_nearest_buffered_scan():
    eng = _cam_engine()
    eng.feed_scan(_wall_scan(0, wall_x=2.0))
    eng.feed_scan(_wall_scan(100 * MS, wall_x=4.0))
    # frame stamped 10 ms: nearest scan is the first one (wall at 2 m), which agrees
    eng.feed_depth(_wall_depth(10 * MS, wall_x=2.0))
    (v,) = eng.feed_scan(_wall_scan(200 * MS, wall_x=4.0))
    assert v.r_cross == 1.0
    assert eng.hold.held.stamp_ns == 10 * MS


def test_hold_and_staleness():
    eng = _cam_engine()
    eng.feed_scan(_wall_scan(0))
    eng.feed_depth(_wall_depth(50 * MS))
    for i in range(1, 10):  # scans keep coming (no watchdog), depth frames stop
        (v,) = eng.feed_scan(_wall_scan(i * 100 * MS))
        assert v.r_cross == 1.0
    (v,) = eng.feed_scan(_wall_scan(1050 * MS))  # age exactly 1.0 s: still held
    assert v.r_cross == 1.0
    assert v.reason == ""
    (v,) = eng.feed_scan(_wall_scan(1050 * MS + 1))
    assert v.r_cross == 0.0
    assert v.reason == "stale cross"
    assert (v.n_compare, v.n_agree) == (0, 0)
    assert eng.counters.stale_scans == 1


def test_unusable_depth_frame_gives_reason():
    eng = _cam_engine()
    eng.feed_scan(_wall_scan(0))
    eng.feed_depth(depth_frame(np.zeros((10, 10), np.uint16), stamp_ns=10 * MS))
    (v,) = eng.feed_scan(_wall_scan(100 * MS))
    assert v.r_cross == 0.0
    assert v.reason == "depth size mismatch"
    assert eng.counters.depth_unusable == 1


def test_malformed_scan_reason_and_pairing():
    eng = _cam_engine()
    bad = make_scan([1.0, 2.0], stamp_ns=0, angle_increment=0.0)
    (v,) = eng.feed_scan(bad)
    assert v.r_geo == 0.0
    assert v.reason == "bad angle_increment; no depth yet"
    eng.feed_depth(_wall_depth(10 * MS))
    (v,) = eng.feed_scan(_wall_scan(100 * MS))
    assert v.reason == "scan unusable"
    assert eng.counters.malformed_scans == 1


def test_set_camera_later_switches_mode():
    eng = Engine(Params())
    assert eng.feed_scan(_wall_scan(0))[0].reason == "lidar-only"
    eng.set_camera(small_camera(), forward_extrinsic())
    assert not eng.lidar_only
    assert eng.feed_scan(_wall_scan(100 * MS))[0].reason == "no depth yet"


def test_unset_camera_returns_to_lidar_only():
    eng = _cam_engine()
    eng.set_camera(None, None)
    assert eng.lidar_only
    assert eng.feed_scan(_wall_scan(0))[0].reason == "lidar-only"


def test_set_same_camera_keeps_scorer():
    eng = _cam_engine()
    scorer = eng._scorer
    eng.set_camera(small_camera(), forward_extrinsic())
    assert eng._scorer is scorer
    eng.set_camera(small_camera(f=41.0), forward_extrinsic())
    assert eng._scorer is not scorer


def test_bad_camera_model_never_raises():
    cam = CameraModel(k=np.zeros((3, 3)), width=64, height=48)
    eng = Engine(Params(), cam, forward_extrinsic())
    eng.feed_scan(_wall_scan(0))
    eng.feed_depth(_wall_depth(10 * MS))
    (v,) = eng.feed_scan(_wall_scan(100 * MS))
    assert v.reason == "bad camera model"


def test_outputs_per_gate_state():
    eng = Engine(Params())
    good = _wall_scan(0)
    (v,) = eng.feed_scan(good)
    assert v.gate is GateState.PASS
    assert v.adapted is good.ranges
    # two thirds of the beams invalid: v = 1/3, R_geo ~ 0.57 in the degraded band
    part = _wall_scan(100 * MS, junk=slice(0, 2 * N // 3))
    (v,) = eng.feed_scan(part)
    assert v.gate is GateState.DEGRADED
    valid = score_geometric(part)[1]
    assert v.adapted.view(np.uint32)[~valid].tolist() == part.ranges.view(np.uint32)[
        ~valid].tolist()
    assert np.all(v.adapted[valid] != part.ranges[valid])
    empty = _wall_scan(200 * MS, junk=slice(None))
    gates = [eng.feed_scan(make_scan(empty.ranges, stamp_ns=(300 + i) * MS))[0] for i in range(5)]
    assert [g.gate for g in gates] == [GateState.DEGRADED] * 4 + [GateState.REJECT]
    assert np.isposinf(gates[-1].adapted).all()
    assert gates[-1].adapted.shape == (N,)


def test_reject_output_drop_and_nan():
    for mode in ("drop", "nan"):
        eng = Engine(Params().with_values({"gate.reject_output": mode}))
        empty = np.full(N, np.inf, np.float32)
        v = [eng.feed_scan(make_scan(empty, stamp_ns=i * MS))[0] for i in range(5)][-1]
        assert v.gate is GateState.REJECT
        if mode == "drop":
            assert v.adapted is None
        else:
            assert np.isnan(v.adapted).all()
            assert v.adapted.shape == (N,)


def test_degradation_reproducible_run_to_run_and_seeded():
    def run(seed):
        eng = Engine(Params().with_values({"gate.seed": seed}))
        return [eng.feed_scan(_wall_scan(i * 100 * MS, junk=slice(0, 2 * N // 3)))[0].adapted
                for i in range(5)]

    a, b, c = run(0), run(0), run(1)
    assert all(x.tobytes() == y.tobytes() for x, y in zip(a, b, strict=True))
    assert any(x.tobytes() != y.tobytes() for x, y in zip(a, c, strict=True))
    assert a[0].tobytes() != a[1].tobytes()  # the generator advances


def test_bad_ranges_publish_nothing():
    from sentinel_slam.types import Scan

    scan = Scan(ranges=np.array(["a", "b"]), angle_min=0.0, angle_increment=0.1,
                range_min=0.1, range_max=5.0, stamp_ns=0)
    (v,) = Engine(Params()).feed_scan(scan)
    assert v.reason == "bad ranges; lidar-only"
    assert v.adapted is None
    assert v.r == 0.0


def test_clock_jump_back_empties_the_pairing_buffer():
    eng = _cam_engine()
    eng.feed_scan(_wall_scan(5000 * MS))
    eng.feed_scan(_wall_scan(100 * MS))  # bag loop
    eng.feed_depth(_wall_depth(5010 * MS))
    assert eng.counters.depth_unpaired == 1
    eng.feed_depth(_wall_depth(110 * MS))
    assert eng.counters.depth_used == 1
