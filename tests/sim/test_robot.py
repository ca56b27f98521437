"""Path following, wheel odometry from ticks, IMU and the EKF."""

from __future__ import annotations

import numpy as np
import pytest

from sentinel_slam.sim import builtin_world
from sentinel_slam.sim.robot import (
    build_trajectory,
    run_ekf,
    simulate_imu,
    simulate_wheel_odometry,
)


@pytest.fixture(scope="module")
def arena():
    return builtin_world("arena")


def test_path_visits_every_tile_in_order_within_the_run(arena):
    tr = build_trajectory(arena.path, arena.duration_s)
    t = np.arange(0, arena.duration_s, 0.05)
    x, y, _, v, _w = tr.sample(t)
    assert tr.end_s <= arena.duration_s
    assert v.max() == pytest.approx(0.2, abs=1e-9)
    assert v.min() >= 0
    seen = [arena.tile_at(a, b) for a, b in zip(x, y, strict=True)]
    order = [s for i, s in enumerate(seen) if i == 0 or s != seen[i - 1]]
    assert order == [f"T{i}" for i in range(1, 11)]
    # Continuous motion: no jumps in position between 50 ms samples.
    assert np.max(np.hypot(np.diff(x), np.diff(y))) <= 0.2 * 0.05 + 1e-9


def test_rounded_corners_keep_speed_and_turn_smoothly(arena):
    from dataclasses import replace

    path = replace(arena.path, stop_at_waypoints=False, turn_radius_m=0.15, dwell_s=0.0)
    tr = build_trajectory(path, 40.0)
    t = np.arange(0, tr.end_s - 1e-3, 0.01)
    x, y, _yaw, v, w = tr.sample(t)
    assert np.allclose(v, 0.2)
    assert np.max(np.abs(w)) == pytest.approx(0.2 / 0.15, rel=1e-6)
    assert np.max(np.hypot(np.diff(x), np.diff(y))) <= 0.2 * 0.01 + 1e-9


def _odom_error(track, tr):
    t = track.stamp_ns * 1e-9   # these tracks start at stamp 0
    gx, gy, _, _, _ = tr.sample(t)
    x0, y0, th0 = (a[0] for a in tr.sample(np.array([0.0]))[:3])
    c, s = np.cos(-th0), np.sin(-th0)
    ox = c * (gx - x0) - s * (gy - y0)
    oy = s * (gx - x0) + c * (gy - y0)
    return np.hypot(ox - track.x, oy - track.y)


def test_ekf_beats_raw_wheel_odometry(arena):
    tr = build_trajectory(arena.path, arena.duration_s)
    rng = np.random.default_rng(0)
    wheel = simulate_wheel_odometry(tr, arena.robot, arena.duration_s, 0, rng)
    imu = simulate_imu(tr, arena.robot, arena.duration_s, 0, rng)
    ekf = run_ekf(wheel, imu, 50.0, arena.duration_s, 0)
    assert len(wheel) == 1200
    assert len(imu) == 68 * 60
    assert len(ekf) == 3000
    e_wheel = _odom_error(wheel, tr)
    e_ekf = _odom_error(ekf, tr)
    assert e_ekf.mean() < 0.5 * e_wheel.mean()
    assert e_wheel[-1] > 0.05   # the wheel odometry really drifts (slip, radius error)


def test_wheel_radius_error_shows_on_straight_lines(arena):
    from dataclasses import replace

    tr = build_trajectory(arena.path, arena.duration_s)
    robot = replace(arena.robot, yaw_slip=(0.0, 0.0), wheel_noise=0.0)
    wheel = simulate_wheel_odometry(tr, robot, arena.duration_s, 0, np.random.default_rng(0))
    travelled = np.sum(np.hypot(np.diff(wheel.x), np.diff(wheel.y)))
    t = np.arange(0, arena.duration_s, 0.001)
    _, _, _, v, _ = tr.sample(t)
    true_dist = v.sum() * 0.001
    assert travelled / true_dist == pytest.approx(0.040 / 0.039, rel=0.01)


def test_imu_has_bias_noise_and_quantisation(arena):
    tr = build_trajectory(arena.path, arena.duration_s)
    imu = simulate_imu(tr, arena.robot, 10.0, 0, np.random.default_rng(2))
    q = np.radians(arena.robot.imu_resolution_dps)
    assert np.allclose(imu.wz / q, np.rint(imu.wz / q))
    # The robot dwells at rest first: any non-zero reading is bias + noise.
    assert np.any(imu.wz[:50] != 0.0)
