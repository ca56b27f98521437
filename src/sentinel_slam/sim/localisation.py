"""What a localised robot records besides its sensors: the map it localises in, and map -> odom.

A robot running nav2 (AMCL) or slam_toolbox in localisation mode publishes `/map` (the
OccupancyGrid of a clean mapping run) and the TF `map -> odom`, the correction that puts its
odometry frame where the localiser believes it is. The simulator models both, and the detection
analysis uses the same two pieces (so they live here, below the paper's analysis):

- :func:`reference_map`: the clean world's walls the LiDAR sees from the robot's path, as line
  segments (what a clean mapping run records); :func:`rasterised_map` rasterises them at 5 cm
  (:meth:`GridMap.from_segments`).
- :func:`localised_poses`: the localiser-like pose estimate, ground truth plus a Gauss-Markov
  error (``POSE_ERROR``: 2 cm / 1 deg, 1 s correlation time, typical of AMCL / slam_toolbox
  localisation in a mapped room), seeded per trial.
- :func:`map_to_odom`: at every EKF stamp, T_map<-odom = T_map<-base_est T_odom<-base_ekf^-1,
  base_est that estimate interpolated to the EKF's stamps. Chaining map -> odom -> base_link at
  an EKF stamp gives that estimate exactly.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from ..core.grid_map import GridMap
from ..core.map_consistency import SegmentMap, cast_rays
from ..types import Transform

__all__ = [
    "MAP_RESOLUTION_M",
    "POSE_ERROR",
    "PoseError",
    "localised_poses",
    "map_to_odom",
    "rasterised_map",
    "reference_map",
]

MAP_RESOLUTION_M = 0.05  # slam_toolbox's and nav2's default map resolution


@dataclass(frozen=True)
class PoseError:
    """Gauss-Markov pose-estimate error: standard deviations and correlation time."""

    sigma_xy_m: float = 0.02
    sigma_yaw_rad: float = math.radians(1.0)
    tau_s: float = 1.0


POSE_ERROR = PoseError()


def reference_map(world, step_m: float = 0.1, n_rays: int = 720) -> SegmentMap:
    """The clean world's walls in the LiDAR plane that the LiDAR sees from the robot's path
    (cast from points every `step_m` along the waypoints): what a clean mapping run records."""

    clean = world.with_condition("clean") if "clean" in world.conditions else world
    h = clean.lidar.mount.xyz[2]
    walls = [w for w in clean.walls if w.base_m <= h <= w.height_m and w.active_s is None]
    seg = np.array([[*w.p0, *w.p1] for w in walls], dtype=np.float64).reshape(-1, 4)
    wps = np.asarray(clean.path.waypoints, dtype=np.float64)
    pts = [wps[:1]]
    for a, b in itertools.pairwise(wps):
        k = max(1, math.ceil(np.hypot(*(b - a)) / step_m))
        pts.append(a + (b - a) * (np.arange(1, k + 1) / k)[:, None])
    pts = np.vstack(pts)
    ang = np.arange(n_rays) * (2.0 * math.pi / n_rays)
    c, s = np.cos(ang), np.sin(ang)
    seen = np.zeros(len(walls), dtype=bool)
    for x, y in pts:
        local = seg - np.array([x, y, x, y])
        _, idx = cast_rays(c, s, local)
        seen[idx[idx >= 0]] = True
    return SegmentMap(seg[seen])


def localised_poses(run, error: PoseError = POSE_ERROR, seed: int = 0
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                               np.ndarray]:
    """A localiser-like pose estimate of base_link at the ground-truth stamps (50 Hz):
    (stamp_ns, x, y, yaw, v, w); ground truth plus Gauss-Markov error, the EKF's twist."""
    gt = run.ground_truth
    st = np.asarray(gt.stamp_ns, dtype=np.int64)
    n = st.size
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), int(run.trial), 0xD7EC]))
    dt = np.diff(st, prepend=st[:1]) * 1e-9
    a = np.exp(-dt / error.tau_s)
    sig = np.array([error.sigma_xy_m, error.sigma_xy_m, error.sigma_yaw_rad])
    z = rng.standard_normal((n, 3)) * sig
    e = np.empty((n, 3))
    if n:
        e[0] = z[0]
    for k in range(1, n):  # AR(1); 3000 steps a run
        e[k] = a[k] * e[k - 1] + math.sqrt(1.0 - a[k] * a[k]) * z[k]
    ekf = run.odometry_filtered
    es = np.asarray(ekf.stamp_ns, dtype=np.float64)
    v = np.interp(st.astype(np.float64), es, ekf.v)
    w = np.interp(st.astype(np.float64), es, ekf.w)
    return (st, gt.x + e[:, 0], gt.y + e[:, 1], gt.yaw + e[:, 2], v, w)


def rasterised_map(world, resolution_m: float = MAP_RESOLUTION_M, stamp_ns: int = 0) -> GridMap:
    """The clean world's walls seen from the path, as a 5 cm occupancy grid (frame map)."""
    return GridMap.from_segments(reference_map(world).segments, resolution_m, stamp_ns=stamp_ns)


def map_to_odom(run, seed: int | None = None) -> dict[int, Transform]:
    """T_map<-odom at every EKF stamp of `run` (keyed by stamp_ns); `seed` of the pose error
    (default the run's seed, as the detection analysis draws it)."""
    st, x, y, yaw, _, _ = localised_poses(run, POSE_ERROR, run.seed if seed is None else seed)
    ekf = run.odometry_filtered
    te = np.asarray(ekf.stamp_ns, dtype=np.int64)
    tq = te.astype(np.float64)
    ts = st.astype(np.float64)
    ex, ey = np.interp(tq, ts, x), np.interp(tq, ts, y)
    eyaw = np.interp(tq, ts, np.unwrap(yaw))
    # T_map<-odom = T(est) T(ekf)^-1, planar: yaw_mo = yaw_est - yaw_ekf
    dyaw = eyaw - ekf.yaw
    c, s = np.cos(dyaw), np.sin(dyaw)
    tx = ex - (c * ekf.x - s * ekf.y)
    ty = ey - (s * ekf.x + c * ekf.y)
    return {int(te[i]): Transform.from_rpy((float(tx[i]), float(ty[i]), 0.0),
                                           (0.0, 0.0, float(dyaw[i])), "map", ekf.frame)
            for i in range(te.size)}
