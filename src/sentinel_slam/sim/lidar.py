"""2D LiDAR presets and scan synthesis (range-only, as the drivers publish it)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .materials import BeamEvent
from .trace import trace_rays

__all__ = ["LIDAR_PRESETS", "LidarSpec", "ScanBatch", "simulate_scans"]


@dataclass(frozen=True)
class LidarSpec:
    """A LiDAR as its ROS driver presents it.

    `range_min` / `range_max` are what the driver writes into the message (SENTINEL's validity
    test uses them); `physical_min_m` is the closest range the device actually measures (nearer
    surfaces give no return). `no_return` is the value the driver writes for a beam without a
    return (+inf per REP 117, 0.0 for ydlidar_ros2_driver). Noise: sigma(r) = max(sigma_floor_m,
    sigma_rel * r), times the surface's band factor.
    """

    name: str
    n_beams: int
    angle_min: float
    angle_max: float
    angle_increment: float
    range_min: float
    range_max: float
    physical_min_m: float
    no_return: float
    sigma_floor_m: float
    sigma_rel: float
    rate_hz: float
    frame: str
    qos: str
    band: str = "lidar785"
    source: str = ""

    def angles(self) -> np.ndarray:
        return self.angle_min + np.arange(self.n_beams) * self.angle_increment


def _ccw_full(n: int, closed: bool) -> tuple[float, float, float]:
    if closed:  # sllidar_ros2 with angle compensation: both ends at +-pi, inc = span / (n - 1)
        return -math.pi, math.pi, 2 * math.pi / (n - 1)
    inc = 2 * math.pi / n
    return -math.pi, -math.pi + (n - 1) * inc, inc


_A2 = _ccw_full(1800, True)
_A1 = _ccw_full(360, True)
_X4 = _ccw_full(500, False)

LIDAR_PRESETS: dict[str, LidarSpec] = {
    "rplidar_a2m12": LidarSpec(
        "rplidar_a2m12", 1800, *_A2, range_min=0.05, range_max=12.0, physical_min_m=0.20,
        no_return=math.inf, sigma_floor_m=0.01, sigma_rel=0.005, rate_hz=10.0, frame="laser",
        qos="reliable",
        source="sllidar_ros2 with angle_compensate: 1800 bins over [-pi, pi] CCW, empty = +inf, "
               "range_min 0.05 in the message, frame laser, RELIABLE KeepLast(10) [notes]; "
               "datasheet 0.2-12 m (physical_min_m = 0.2); sigma 1 cm as the mvsim A2 model [S], "
               "0.5 % of range beyond 2 m [E]",
    ),
    "rplidar_a1": LidarSpec(
        "rplidar_a1", 360, *_A1, range_min=0.15, range_max=12.0, physical_min_m=0.15,
        no_return=math.inf, sigma_floor_m=0.01, sigma_rel=0.01, rate_hz=5.5, frame="laser",
        qos="reliable",
        source="A1M8 datasheet: 0.15-12 m, 5.5 Hz, ~1 deg, < 1 % of range [S]",
    ),
    "ydlidar_x4": LidarSpec(
        "ydlidar_x4", 500, *_X4, range_min=0.12, range_max=10.0, physical_min_m=0.12,
        no_return=0.0, sigma_floor_m=0.01, sigma_rel=0.01, rate_hz=10.0, frame="laser_frame",
        qos="best_effort",
        source="X4: 0.12-10 m, 5 kHz at ~10 Hz = ~500 points; ydlidar_ros2_driver SensorDataQoS "
               "(best effort), invalid = 0.0, frame laser_frame [S notes]",
    ),
}


@dataclass(frozen=True, eq=False)
class ScanBatch:
    """Ranges and ray bookkeeping for a batch of scans, (n_scans, n_beams) each."""

    ranges: np.ndarray        # float32, as published (no_return where nothing came back)
    events: np.ndarray        # int8 BeamEvent at the first surface
    surfaces: np.ndarray      # int16 index of the first wall met (-1 none)
    true_ranges: np.ndarray   # float32 distance to the first wall (perfectly opaque world)


def simulate_scans(
    spec: LidarSpec, segs: np.ndarray, normals: np.ndarray, optics: list,
    x0: np.ndarray, y0: np.ndarray, yaw0: np.ndarray,
    x1: np.ndarray, y1: np.ndarray, yaw1: np.ndarray,
    rng: np.random.Generator, bounce_limit: int = 4,
) -> ScanBatch:
    """Scans whose laser pose moves linearly from (x0, y0, yaw0) to (x1, y1, yaw1) over a sweep.

    Beam i is measured at fraction i / (n - 1) of the sweep (the motion distortion of a spinning
    LiDAR); the poses are those of the laser frame in the world.
    """
    m, n = x0.shape[0], spec.n_beams
    frac = np.arange(n) / max(n - 1, 1)
    dyaw = np.angle(np.exp(1j * (yaw1 - yaw0)))
    ox = (x0[:, None] + (x1 - x0)[:, None] * frac).ravel()
    oy = (y0[:, None] + (y1 - y0)[:, None] * frac).ravel()
    ang = (yaw0[:, None] + dyaw[:, None] * frac + spec.angles()[None, :]).ravel()
    dx, dy = np.cos(ang), np.sin(ang)
    tr = trace_rays(ox, oy, dx, dy, segs, normals, optics, rng, spec.range_max * 1.2,
                    bounce_limit)
    r = tr.path_m
    ok = np.isfinite(r)
    # Noise of the surface that returned (scatter already is a spurious range).
    idx = np.flatnonzero(ok & ~tr.scattered)
    if idx.size:
        sig = np.maximum(spec.sigma_floor_m, spec.sigma_rel * r[idx])
        fac = np.ones(idx.size)
        ls = tr.last_surface[idx]
        for s in np.unique(ls):
            mm = ls == s
            fac[mm] = optics[s].sigma_factor(tr.last_theta[idx][mm])
        r[idx] = r[idx] + rng.standard_normal(idx.size) * sig * fac
    ok &= (r >= spec.physical_min_m) & (r <= spec.range_max)
    ranges = np.where(ok, r, spec.no_return).astype(np.float32)
    events = tr.first_event
    events[tr.true_m < spec.physical_min_m] = BeamEvent.BELOW_MIN
    events[~np.isfinite(tr.true_m) | (tr.true_m > spec.range_max)] = BeamEvent.NO_HIT
    return ScanBatch(
        ranges.reshape(m, n), events.reshape(m, n), tr.first_surface.reshape(m, n),
        tr.true_m.astype(np.float32).reshape(m, n),
    )
