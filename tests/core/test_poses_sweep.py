"""The pose over a sweep: interpolated between the fed poses that bracket it (each beam at its
own firing time), against a plain loop over the samples, and the extrapolation kept where the
later pose is missing."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sentinel_slam.core.beam_rays import sweep, sweep_end_ns
from sentinel_slam.core.detectors import ScanContext
from sentinel_slam.core.map_consistency import (
    DESKEW_EXTRAPOLATED,
    DESKEW_INTERPOLATED,
    DESKEW_PARTIAL,
)
from sentinel_slam.core.poses import FRAME_ODOM, FedPoses
from sentinel_slam.types import Pose2D, Scan, Transform

T0 = 1_000_000_000_000
MOUNT = (0.12, -0.03, 0.2)     # x m, y m, yaw rad of the laser on base_link
SAMPLE_NS = 20_000_000         # a 50 Hz odometry


def _truth(t_s: float) -> tuple[float, float, float]:
    """A base that drives at 0.3 m/s and starts turning at 1.2 rad/s 0.4 s into the sweep
    (a turn that begins mid-sweep: the first beam's twist says it goes straight)."""
    yaw = 1.2 * max(0.0, t_s - 0.4)
    # the path: straight, then an arc of radius v / w
    if t_s <= 0.4:
        return 0.3 * t_s, 0.0, 0.0
    r = 0.3 / 1.2
    return 0.3 * 0.4 + r * math.sin(yaw), r * (1.0 - math.cos(yaw)), yaw


def _poses(until_s: float, start_s: float = -0.2) -> FedPoses:
    fp = FedPoses(stale_s=0.5, max_gap_s=1.0)
    fp.set_mount(Transform.from_rpy((MOUNT[0], MOUNT[1], 0.0), (0.0, 0.0, MOUNT[2]),
                                    target="base_link", source="laser"))
    prev = None
    for k in range(round(start_s * 1e9 / SAMPLE_NS), round(until_s * 1e9 / SAMPLE_NS) + 1):
        t_ns = T0 + k * SAMPLE_NS
        x, y, yaw = _truth((t_ns - T0) * 1e-9)
        v = w = 0.0
        if prev is not None:  # the odometry feed's backward-difference twist
            dt = (t_ns - prev[0]) * 1e-9
            v = math.hypot(x - prev[1], y - prev[2]) / dt
            w = (yaw - prev[3]) / dt
        fp.feed(Pose2D(x, y, yaw, t_ns), v, w, FRAME_ODOM)
        prev = (t_ns, x, y, yaw)
    return fp


def _scan(n: int = 360, sweep_s: float = 1.0) -> Scan:
    inc = 2 * math.pi / n
    return Scan(np.full(n, 2.0, np.float32), -math.pi, inc, 0.1, 10.0, T0, "laser",
                time_increment=sweep_s / (n - 1), scan_time=sweep_s)


def _reference(fp_samples, t_ns: float) -> tuple[float, float, float]:
    """The laser's pose at `t_ns`: a plain loop for the two samples around it, linear in
    x, y and yaw, then the mount."""
    for i in range(len(fp_samples) - 1):
        (ta, xa, ya, yawa), (tb, xb, yb, yawb) = fp_samples[i], fp_samples[i + 1]
        if ta <= t_ns <= tb:
            f = (t_ns - ta) / (tb - ta)
            x, y, yaw = xa + f * (xb - xa), ya + f * (yb - ya), yawa + f * (yawb - yawa)
            break
    else:
        raise AssertionError("not bracketed")
    mx, my, myaw = MOUNT
    return (x + math.cos(yaw) * mx - math.sin(yaw) * my,
            y + math.sin(yaw) * mx + math.cos(yaw) * my, yaw + myaw)


def _ctx(scan: Scan, motion) -> ScanContext:
    valid = np.isfinite(scan.ranges)
    return ScanContext(scan=scan, valid=valid, limits=(0.1, 10.0), laser_in_odom=motion)


def test_each_beam_of_a_turning_sweep_is_interpolated_between_the_bracketing_poses():
    scan = _scan()
    end = sweep_end_ns(scan)
    assert end == T0 + 1_000_000_000
    fp = _poses(until_s=1.1)
    lm = fp.laser_in(FRAME_ODOM, T0, end)
    assert lm.deskew == DESKEW_INTERPOLATED
    sw = sweep(_ctx(scan, lm))
    samples = [(T0 + k * SAMPLE_NS, *_truth(k * SAMPLE_NS * 1e-9)) for k in range(-10, 56)]
    for j in range(scan.n_beams):
        t = T0 + j * scan.time_increment * 1e9
        rx, ry, ryaw = _reference(samples, t)
        assert sw.ox[j] == pytest.approx(rx, abs=1e-9)
        assert sw.oy[j] == pytest.approx(ry, abs=1e-9)
        assert sw.yaw[j] == pytest.approx(ryaw, abs=1e-9)
        phi = ryaw + scan.angle_min + j * scan.angle_increment
        assert sw.cos_phi[j] == pytest.approx(math.cos(phi), abs=1e-9)
        assert sw.sin_phi[j] == pytest.approx(math.sin(phi), abs=1e-9)
        assert math.atan2(sw.sin_turn[j], sw.cos_turn[j]) == pytest.approx(
            ryaw - sw.yaw[0], abs=1e-9)
    # the chord's twist lands on the last beam's pose under the constant-twist model
    ex, ey, eyaw = _reference(samples, end)
    t = end - T0
    head = lm.yaw + 0.5 * lm.w * t * 1e-9
    assert lm.x + t * 1e-9 * (math.cos(head) * lm.vx - math.sin(head) * lm.vy) == \
        pytest.approx(ex, abs=1e-9)
    assert lm.y + t * 1e-9 * (math.sin(head) * lm.vx + math.cos(head) * lm.vy) == \
        pytest.approx(ey, abs=1e-9)
    assert lm.yaw + lm.w * t * 1e-9 == pytest.approx(eyaw, abs=1e-12)


def test_the_interpolated_sweep_follows_a_turn_the_first_beams_twist_misses():
    scan = _scan()
    end = sweep_end_ns(scan)
    fp = _poses(until_s=1.1)
    inter = sweep(_ctx(scan, fp.laser_in(FRAME_ODOM, T0, end)))
    first = fp.laser_in(FRAME_ODOM, T0)   # no sweep end asked: the first beam's twist
    assert first.deskew == DESKEW_EXTRAPOLATED
    extra = sweep(_ctx(scan, first))
    t = np.arange(scan.n_beams) * scan.time_increment
    true_yaw = np.array([_truth(s)[2] for s in t]) + MOUNT[2]
    err_inter = np.max(np.abs(inter.yaw - true_yaw))
    err_extra = np.max(np.abs(extra.yaw - true_yaw))
    # 50 Hz samples of a turn starting between two of them: under 0.5 mrad; the first beam's
    # twist (straight ahead) misses the whole 0.72 rad of the turn
    assert err_inter < 5e-4
    assert err_extra > 0.7


def test_without_a_pose_after_the_sweep_it_interpolates_what_it_has_and_extrapolates_the_rest():
    scan = _scan()
    end = sweep_end_ns(scan)
    fp = _poses(until_s=0.7)                  # the odometry stops mid-sweep, in the turn
    lm = fp.laser_in(FRAME_ODOM, T0, end)
    assert lm.deskew == DESKEW_PARTIAL
    assert lm.knots is not None
    # the same as poses fed up to the sweep's end, the last one the latest carried there
    # with its own twist (a plain constant-twist step)
    t, x, y, yaw = 0.7, *_truth(0.7)
    prev = _truth(0.7 - SAMPLE_NS * 1e-9)
    v = math.hypot(x - prev[0], y - prev[1]) / (SAMPLE_NS * 1e-9)
    w = (yaw - prev[2]) / (SAMPLE_NS * 1e-9)
    dt = (end - T0) * 1e-9 - t
    ref = _poses(until_s=0.7)
    ref.feed(Pose2D(x + v * math.cos(yaw) * dt, y + v * math.sin(yaw) * dt, yaw + w * dt, end),
             v, w, FRAME_ODOM)
    want = ref.laser_in(FRAME_ODOM, T0, end)
    assert want.deskew == DESKEW_INTERPOLATED
    assert (lm.x, lm.y, lm.yaw, lm.vx, lm.vy, lm.w) == pytest.approx(
        (want.x, want.y, want.yaw, want.vx, want.vy, want.w), abs=1e-12)
    np.testing.assert_allclose(lm.knots.yaw, want.knots.yaw, atol=1e-12)
    # it follows the turn the first beam's twist misses: within what the last 0.3 s add
    got = sweep(_ctx(scan, lm))
    extra = sweep(_ctx(scan, fp.laser_in(FRAME_ODOM, T0)))
    true_yaw = np.array([_truth(s)[2] for s in np.arange(scan.n_beams) * scan.time_increment])
    true_yaw += MOUNT[2]
    assert np.max(np.abs(got.yaw - true_yaw)) < 1e-3   # the turn is steady: its twist holds
    assert np.max(np.abs(extra.yaw - true_yaw)) > 0.7


def test_without_a_pose_inside_the_sweep_it_extrapolates_as_before():
    scan = _scan()
    end = sweep_end_ns(scan)
    fp = _poses(until_s=0.0)                  # the latest pose is the first beam's
    lm = fp.laser_in(FRAME_ODOM, T0, end)
    assert lm.deskew == DESKEW_EXTRAPOLATED
    assert lm.knots is None
    # the pose nearest the first beam (the one at it), with its own twist
    assert lm == fp.laser_in(FRAME_ODOM, T0)
    x, y, yaw = _truth(0.0)
    assert (lm.x, lm.y) == pytest.approx(
        (x + MOUNT[0] * math.cos(yaw) - MOUNT[1] * math.sin(yaw),
         y + MOUNT[0] * math.sin(yaw) + MOUNT[1] * math.cos(yaw)), abs=1e-12)


def test_samples_further_apart_than_max_gap_are_not_interpolated_across():
    fp = FedPoses(stale_s=5.0, max_gap_s=1.0)
    fp.feed(Pose2D(0.0, 0.0, 0.0, T0), 0.1, 0.0, FRAME_ODOM)
    fp.feed(Pose2D(0.3, 0.0, 0.5, T0 + 3_000_000_000), 0.1, 0.0, FRAME_ODOM)  # 3 s later
    lm = fp.laser_in(FRAME_ODOM, T0 + 10_000_000, T0 + 40_000_000)
    assert lm.deskew == DESKEW_EXTRAPOLATED
    assert lm.x == pytest.approx(0.001)  # from the sample before, with its twist
    close = FedPoses(stale_s=5.0, max_gap_s=5.0)
    for p in ((0.0, T0), (0.3, T0 + 3_000_000_000)):
        close.feed(Pose2D(p[0], 0.0, 0.0, p[1]), 0.1, 0.0, FRAME_ODOM)
    assert close.laser_in(FRAME_ODOM, T0 + 10_000_000, T0 + 40_000_000).deskew == \
        DESKEW_INTERPOLATED


def test_a_pose_stamped_before_the_latest_starts_the_history_again():
    fp = FedPoses(stale_s=0.5)
    fp.feed(Pose2D(1.0, 0.0, 0.0, T0 + 5_000_000_000), frame=FRAME_ODOM)
    fp.feed(Pose2D(2.0, 0.0, 0.0, T0), frame=FRAME_ODOM)   # a clock jump back
    assert fp.newest_ns(FRAME_ODOM) == T0
    assert fp.laser_in(FRAME_ODOM, T0).x == 2.0
    assert fp.laser_in(FRAME_ODOM, T0 + 5_000_000_000) is None   # the old time is gone


def test_the_extrapolation_starts_from_the_pose_nearest_the_stamp():
    fp = FedPoses(stale_s=0.5)
    fp.feed(Pose2D(0.0, 0.0, 0.0, T0 - 400_000_000), 1.0, 0.0, FRAME_ODOM)
    fp.feed(Pose2D(5.0, 0.0, 0.0, T0 + 10_000_000), 1.0, 0.0, FRAME_ODOM)
    # without the sweep's end: from the sample 10 ms after, not the one 0.4 s before
    assert fp.laser_in(FRAME_ODOM, T0).x == pytest.approx(5.0 - 0.01)
    assert fp.laser_in(FRAME_ODOM, T0 - 300_000_000).x == pytest.approx(0.1)
