"""What a localised robot records besides its sensors: the map it localises in, and map -> odom.

A robot running nav2 (AMCL) or slam_toolbox in localisation mode publishes `/map` (the
OccupancyGrid of a clean mapping run) and the TF `map -> odom`, the correction that puts its
odometry frame where the localiser believes it is. The simulator writes both:

- :func:`rasterised_map`: the walls the LiDAR sees from the robot's path in the clean world (the
  detection analysis' reference map) rasterised at 5 cm (:meth:`GridMap.from_segments`).
- :func:`map_to_odom`: at every EKF stamp, T_map<-odom = T_map<-base_est T_odom<-base_ekf^-1,
  base_est the localiser-like estimate of the detection analysis (ground truth plus a
  Gauss-Markov error of 2 cm / 1 deg, 1 s correlation time), interpolated to the EKF's stamps.
  Chaining map -> odom -> base_link at an EKF stamp gives that estimate exactly.
"""

from __future__ import annotations

import numpy as np

from ..core.grid_map import GridMap
from ..types import Transform

__all__ = ["MAP_RESOLUTION_M", "map_to_odom", "rasterised_map"]

MAP_RESOLUTION_M = 0.05  # slam_toolbox's and nav2's default map resolution


def rasterised_map(world, resolution_m: float = MAP_RESOLUTION_M, stamp_ns: int = 0) -> GridMap:
    """The clean world's walls seen from the path, as a 5 cm occupancy grid (frame map)."""
    from ..paper.analysis.detection import reference_map

    return GridMap.from_segments(reference_map(world).segments, resolution_m, stamp_ns=stamp_ns)


def map_to_odom(run, seed: int | None = None) -> dict[int, Transform]:
    """T_map<-odom at every EKF stamp of `run` (keyed by stamp_ns); `seed` of the pose error
    (default the run's seed, as the detection analysis draws it)."""
    from ..paper.analysis.detection import POSE_ERROR, localised_poses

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
