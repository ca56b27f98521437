"""The one driver: every path's events give the verdicts the engine's own calls give."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from sentinel_slam.core import (
    CameraEvent,
    ClockEvent,
    DepthEvent,
    DetectorResult,
    Driver,
    Engine,
    MapEvent,
    PoseEvent,
    ScanContext,
    ScanEvent,
    TransformEvent,
)
from sentinel_slam.core.driver import TICKS_PER_CHUNK
from sentinel_slam.core.extrinsic import extrinsic_from_params
from sentinel_slam.paramfields import param
from sentinel_slam.params import BEAM_SUITE, Params
from sentinel_slam.ros.tf import TfTree
from sentinel_slam.types import CameraModel, DepthFrame, Pose2D, Scan, Transform, VerdictKind

SEC = 1_000_000_000


def _scan(stamp_ns: int, n: int = 360, r: float = 2.0, frame: str = "laser") -> Scan:
    return Scan(ranges=np.full(n, r, np.float32), angle_min=-math.pi,
                angle_increment=2 * math.pi / n, range_min=0.1, range_max=12.0,
                stamp_ns=stamp_ns, scan_time=0.1, frame=frame)


def _fields(v):
    return (v.stamp_ns, v.kind, v.r_geo, v.r_cross, v.r, v.gate, v.reason, v.n_valid)


@pytest.fixture(scope="module")
def dropout_run():
    from sentinel_slam.sim import builtin_world, simulate_run
    from sentinel_slam.sim.world import FaultSpec

    w = builtin_world("arena", condition="glass").with_duration(6.0)
    w = w.with_faults(FaultSpec(dropouts=((2.0, 1.7),)))   # a USB dropout: timeout ticks
    return simulate_run(w, trial=1, seed=5)


def test_sim_through_the_driver_equals_the_engine_calls(dropout_run):
    run = dropout_run
    ref_eng = Engine(Params(), run.camera, run.extrinsic)
    ref = []
    # the engine's own calls, in the simulator's message order (depth first on a tie)
    for topic, _stamp, value in run.events():
        if isinstance(value, Scan):
            ref.extend(ref_eng.feed_scan(value))
        elif isinstance(value, DepthFrame) and topic.endswith("image_rect_raw"):
            ref_eng.feed_depth(value)
    ref.extend(ref_eng.finish(run.end_ns))
    got = run.drive(Engine(Params(), run.camera, run.extrinsic))
    assert [_fields(v) for v in got] == [_fields(v) for v in ref]
    assert sum(v.kind is VerdictKind.SCAN for v in got) == len(run.scans)
    assert sum(v.kind is VerdictKind.WATCHDOG for v in got) >= 5


def test_only_scans_and_the_clock_move_the_watchdog():
    drv = Driver(Engine(Params()))
    assert [v.kind for v in drv.feed(ScanEvent(_scan(0)))] == [VerdictKind.SCAN]
    # a depth frame 3 s later emits nothing (LiDAR-only engine, no clock)
    frame = DepthFrame(np.zeros((4, 4), np.uint16), "16UC1", 3 * SEC)
    assert drv.feed(DepthEvent(frame)) == []
    assert drv.feed(PoseEvent(Pose2D(0, 0, 0, 3 * SEC))) == []
    ticks = drv.feed(ClockEvent(3 * SEC))
    assert ticks
    assert all(v.kind is VerdictKind.WATCHDOG for v in ticks)
    assert ticks[0].stamp_ns == SEC  # timeout_s after the scan, then every nominal period


def test_a_long_gap_comes_in_bounded_chunks():
    eng = Engine(Params())
    drv = Driver(eng)
    drv.feed(ScanEvent(_scan(0)))
    drv.feed(ScanEvent(_scan(SEC // 10)))
    chunks = list(drv.feed_iter(ScanEvent(_scan(600 * SEC))))
    assert len(chunks) > 2
    assert all(len(c) <= TICKS_PER_CHUNK + 1 for c in chunks)
    flat = [v for c in chunks for v in c]
    assert flat[-1].kind is VerdictKind.SCAN
    assert all(v.kind is VerdictKind.WATCHDOG for v in flat[:-1])
    stamps = [v.stamp_ns for v in flat]
    assert stamps == sorted(stamps)
    # the same verdicts as one engine call
    ref = Engine(Params())
    ref.feed_scan(_scan(0))
    ref.feed_scan(_scan(SEC // 10))
    assert [_fields(v) for v in ref.feed_scan(_scan(600 * SEC))] == [_fields(v) for v in flat]


def _camera() -> CameraModel:
    return CameraModel.from_fov(64, 48, math.radians(87), frame="cam_opt")


def _tf_chain() -> tuple[Transform, ...]:
    base_laser = Transform.from_rpy((0.1, 0.0, 0.2), (0, 0, 0.3), "base_link", "laser")
    base_cam = Transform.from_rpy((0.15, 0.02, 0.25), (-math.pi / 2, 0, -math.pi / 2),
                                  "base_link", "cam_opt")
    return base_laser, base_cam


def test_extrinsic_resolved_once_from_transform_and_camera_events():
    tree = TfTree()
    eng = Engine(Params())
    logs: list[str] = []
    drv = Driver(eng, transforms=tree, log=logs.append)
    drv.feed(CameraEvent(_camera()))
    assert eng.lidar_only                      # no laser frame yet, no chain
    drv.feed(TransformEvent(_tf_chain(), static=True))
    assert eng.lidar_only                      # laser frame unknown until the first scan
    drv.feed(ScanEvent(_scan(0)))
    assert not eng.lidar_only
    base_laser, base_cam = _tf_chain()
    want = (base_cam.inverse() @ base_laser).matrix
    np.testing.assert_allclose(eng.extrinsic.matrix, want, atol=1e-12)
    assert drv.extrinsic_source == "tf_static"
    assert len(logs) == 1
    assert "cam_opt <- laser from tf_static" in logs[0]
    drv.feed(CameraEvent(_camera()))           # the same CameraInfo again: nothing changes
    assert len(logs) == 1


def test_parameter_extrinsic_and_fallback():
    p = Params().with_values({"extrinsic.source": "parameters",
                              "extrinsic.camera_in_laser_xyz": [0.05, 0.0, 0.1]})
    eng = Engine(p)
    drv = Driver(eng, transforms=TfTree())
    drv.feed(ScanEvent(_scan(0)))
    drv.feed(CameraEvent(_camera()))
    assert drv.extrinsic_source == "parameters"
    np.testing.assert_allclose(eng.extrinsic.matrix,
                               extrinsic_from_params(p, "laser", "cam_opt").matrix)
    # tf_static without a chain: no camera unless the fallback is allowed
    eng2 = Engine(Params())
    drv2 = Driver(eng2, transforms=TfTree())
    drv2.feed(ScanEvent(_scan(0)))
    drv2.feed(CameraEvent(_camera()))
    assert eng2.lidar_only
    assert "no cam_opt <- laser" in drv2.camera_missing()


def test_engine_built_with_its_camera_keeps_that_extrinsic():
    p = Params().with_values({"extrinsic.source": "parameters"})
    given = Transform.from_rpy((0.0, 0.0, 0.0), (-math.pi / 2, 0, -math.pi / 2), "cam_opt",
                               "laser")
    eng = Engine(p, _camera(), given)
    drv = Driver(eng, transforms=TfTree())
    drv.feed(ScanEvent(_scan(0)))
    drv.feed(CameraEvent(_camera()))
    assert eng.extrinsic is not None
    np.testing.assert_array_equal(eng.extrinsic.matrix, given.matrix)


def test_pose_map_and_mount_events_reach_the_detectors():
    from sentinel_slam.core.map_consistency import SegmentMap

    p = Params().with_detectors(*BEAM_SUITE)
    eng = Engine(p)
    tree = TfTree()
    drv = Driver(eng, transforms=tree)
    base_laser, _ = _tf_chain()
    room = SegmentMap(np.array([[-3, -3, 3, -3], [3, -3, 3, 3], [3, 3, -3, 3], [-3, 3, -3, -3]],
                               float))
    drv.feed(ScanEvent(_scan(0)))             # learns the laser frame
    drv.feed(TransformEvent((base_laser,), static=True))
    drv.feed(MapEvent(room))
    drv.feed(PoseEvent(Pose2D(1.0, 0.5, 0.2, SEC // 10), 0.0, 0.0))
    m = eng.poses.laser_in("map", SEC // 10)
    c, s = math.cos(0.2), math.sin(0.2)
    assert m.x == pytest.approx(1.0 + c * 0.1)
    assert m.y == pytest.approx(0.5 + s * 0.1)
    assert m.yaw == pytest.approx(0.5)
    v = drv.feed(ScanEvent(_scan(SEC // 10)))[-1]
    assert v.detection["map"].reason in ("", "few map matches")
    assert not math.isnan(v.detection["map"].score)
    assert eng.poses.laser_in("odom", SEC // 10) is None
    drv.feed(MapEvent(None))
    v = drv.feed(ScanEvent(_scan(2 * SEC // 10)))[-1]
    assert v.detection["map"].reason == "no map"


def test_unknown_event_is_a_type_error():
    with pytest.raises(TypeError):
        Driver(Engine(Params())).feed(object())  # type: ignore[arg-type]


def test_sim_odom_poses_give_the_detectors_the_laser_in_odom(dropout_run):
    """With `odom`, the simulator's EKF poses reach the engine: every scan's context has the
    laser's odom pose, within a millimetre of the EKF interpolated at the scan (the provider
    extrapolates the latest 50 Hz sample with its twist)."""
    from sentinel_slam.core.detectors import REGISTRY, registered
    from sentinel_slam.paper.analysis.mapless import run_contexts

    seen: list = []

    @dataclass(frozen=True)
    class ProbeParams:
        enabled: bool = param(False, doc="run the probe")

    class Probe:
        name = "test_probe"
        parameters = ProbeParams
        columns: tuple[str, ...] = ()
        masks = False

        def __init__(self, params) -> None:
            pass

        def reset(self) -> None:
            pass

        def score(self, ctx: ScanContext) -> DetectorResult:
            seen.append(ctx.laser_in_odom)
            return DetectorResult(score=1.0)

    with registered(Probe):
        run = dropout_run
        p = Params().with_detectors(*BEAM_SUITE, "test_probe")
        plain = run.drive(Engine(p, run.camera, run.extrinsic))
        with_odom = run.drive(Engine(p, run.camera, run.extrinsic), odom=True)
    assert "test_probe" not in REGISTRY
    n = len(run.scans)
    assert all(m is None for m in seen[:n])                  # no odom poses fed
    ref = list(run_contexts(run, p))
    got = seen[n:]
    assert len(got) == len(ref) == n
    first_odom = int(run.odometry_filtered.stamp_ns[0])
    for m, c in zip(got, ref, strict=True):
        if c.scan.stamp_ns < first_odom:
            assert m is None                                   # no odometry yet
            continue
        assert m is not None
        assert math.hypot(m.x - c.laser_in_odom.x, m.y - c.laser_in_odom.y) < 1e-3
        assert abs(math.remainder(m.yaw - c.laser_in_odom.yaw, 2 * math.pi)) < 1e-3
    # the odom poses change no verdict
    assert [_fields(v) for v in plain] == [_fields(v) for v in with_odom]
