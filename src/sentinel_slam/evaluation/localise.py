"""Scan-to-map localisation with small_gicp, `/odometry/filtered` as the motion prior.

The paper's SLAM ran slam_toolbox in localisation mode on a clean pre-built map. This is the
same loop with a maintained registration library instead of Karto's matcher:

    prediction_k = estimate_{k-1} ∘ (odom_{k-1}^-1 ∘ odom_k)      # odometry increment
    estimate_k   = register(scan_k -> reference map, init = prediction_k)  or prediction_k

A scan is registered as it comes (a DEGRADED scan with its added noise included); a scan with
nothing usable in it (a REJECT scan's +inf ranges, nothing published, too few valid beams)
leaves the pose on odometry alone, as slam_toolbox does when the gate suppresses the scan. A
registration that fails its sanity checks (not converged, too little overlap, a jump no
odometry error could explain) is not trusted either, and the pose stays on the prediction.

Why point-to-point ICP on z = 0 points: small_gicp estimates GICP/plane covariances in 3D, and
planar scans give degenerate ones (z has zero spread, so every plane normal is +z and the
point-to-plane residual vanishes; small_gicp's `RestrictDoFFactor` that would fix this is C++
only). Extruding the scan into vertical walls makes GICP well-posed but was 3x slower and less
robust to ghost returns in the arena, so ICP it is. Scans are motion-compensated with the
odometry's motion over the sweep (constant velocity, as KISS-ICP does).
"""

from __future__ import annotations

import enum
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from ..types import Scan
from .poses import compose, deskewed_points, matrix_to_pose, pose_to_matrix, relative, wrap_angle
from .reference import ReferenceMap

__all__ = [
    "Localisation",
    "LocaliserConfig",
    "ScanToMapLocaliser",
    "Status",
    "odometry_only",
]


class Status(enum.IntEnum):
    """What happened to the pose at one scan."""

    REGISTERED = 0      # the registration was accepted
    NO_SCAN = 1         # nothing to register (odometry only / scan suppressed or not published)
    FEW_POINTS = 2      # fewer valid beams than `min_points` (a REJECT scan's +inf ranges)
    NOT_CONVERGED = 3   # small_gicp did not converge
    LOW_OVERLAP = 4     # too few inliers within the correspondence distance
    JUMP = 5            # the correction from the prediction is implausibly large
    INITIAL = 6         # the first scan: the known initial pose


@dataclass(frozen=True)
class LocaliserConfig:
    """Registration settings (metres, radians).

    `max_correspondence_m` is the outlier cut: a beam whose nearest map point is farther is
    ignored. 0.1 m is twice the map grid and far above the odometry's drift over one scan
    period (mm), so it never limits a correct match; it is also what decides how much a ghost
    return can pull the match (see the evaluation report).
    """

    source_voxel_m: float = 0.02
    max_correspondence_m: float = 0.10
    max_iterations: int = 30
    min_points: int = 30
    min_inlier_ratio: float = 0.3
    max_jump_m: float = 0.25
    max_jump_rad: float = 0.35
    deskew: bool = True

    def __post_init__(self) -> None:
        for name in ("source_voxel_m", "max_correspondence_m", "max_jump_m", "max_jump_rad"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ConfigError(f"localiser.{name} must be > 0, got {v}")
        if self.max_iterations < 1 or self.min_points < 3:
            raise ConfigError("localiser needs max_iterations >= 1 and min_points >= 3")
        if not 0.0 <= self.min_inlier_ratio <= 1.0:
            raise ConfigError(f"localiser.min_inlier_ratio must lie in [0, 1], "
                              f"got {self.min_inlier_ratio}")


@dataclass(frozen=True, eq=False)
class Localisation:
    """Estimated base_link poses in the map frame, one per scan, and what produced each."""

    stamps_ns: np.ndarray  # (N,) int64
    poses: np.ndarray      # (N, 3) x, y, yaw
    status: np.ndarray     # (N,) int8 Status

    def counts(self) -> dict[str, int]:
        return {s.name.lower(): int(np.count_nonzero(self.status == s)) for s in Status}


def odometry_only(stamps_ns: np.ndarray, odom: np.ndarray, initial: np.ndarray) -> Localisation:
    """Dead reckoning: the odometry track re-anchored at the known initial pose."""
    odom = np.asarray(odom, dtype=np.float64)
    poses = compose(np.asarray(initial, np.float64), relative(odom[0], odom))
    status = np.full(len(odom), Status.NO_SCAN, dtype=np.int8)
    status[0] = Status.INITIAL
    return Localisation(np.asarray(stamps_ns, np.int64), poses, status)


class ScanToMapLocaliser:
    """Registers scans against one reference map (the target is preprocessed once)."""

    def __init__(self, reference: ReferenceMap, config: LocaliserConfig | None = None) -> None:
        import small_gicp

        self.config = config or LocaliserConfig()
        self.reference = reference
        if len(reference.points_xy) < self.config.min_points:
            raise ConfigError(f"reference map of '{reference.world}' has only "
                              f"{len(reference.points_xy)} points")
        self._sg = small_gicp
        self._target = small_gicp.PointCloud(reference.points_xyz())
        self._tree = small_gicp.KdTree(self._target)

    def register(self, points_xy: np.ndarray, init: np.ndarray) -> tuple[np.ndarray, Status]:
        """Pose of the base (map frame) whose points match the map, starting from `init`."""
        cfg = self.config
        if len(points_xy) < cfg.min_points:
            return init, Status.FEW_POINTS
        src = np.column_stack([points_xy, np.zeros(len(points_xy))])
        cloud, _ = self._sg.preprocess_points(src, downsampling_resolution=cfg.source_voxel_m,
                                              num_neighbors=10)
        if cloud.size() < cfg.min_points:
            return init, Status.FEW_POINTS
        res = self._sg.align(
            self._target, cloud, self._tree, init_T_target_source=pose_to_matrix(init),
            registration_type="ICP", max_correspondence_distance=cfg.max_correspondence_m,
            max_iterations=cfg.max_iterations,
        )
        if not res.converged:
            return init, Status.NOT_CONVERGED
        if res.num_inliers < cfg.min_inlier_ratio * cloud.size():
            return init, Status.LOW_OVERLAP
        est = matrix_to_pose(np.asarray(res.T_target_source))
        d = relative(init, est)
        if np.hypot(d[0], d[1]) > cfg.max_jump_m or abs(d[2]) > cfg.max_jump_rad:
            return init, Status.JUMP
        return est, Status.REGISTERED

    def run(
        self,
        scans: Sequence[Scan],
        ranges: Sequence[np.ndarray | None],
        odom_start: np.ndarray,
        odom_end: np.ndarray,
        mount: np.ndarray,
        initial: np.ndarray,
    ) -> Localisation:
        """Localise a scan stream.

        `ranges[k]` is what the stream publishes for scan k (None = nothing); `odom_start` /
        `odom_end` (N, 3) the odometry pose at each scan's stamp and at the end of its sweep;
        `mount` the laser on base_link; `initial` the known pose at the first scan.
        """
        n = len(scans)
        if not (len(ranges) == n == len(odom_start) == len(odom_end)):
            raise ValueError("scans, ranges and odometry must align")
        poses = np.empty((n, 3))
        status = np.empty(n, dtype=np.int8)
        zero = np.zeros(3)
        for k in range(n):
            if k == 0:
                # The start pose is given (slam_toolbox's initial pose) and kept exact.
                poses[0], status[0] = np.asarray(initial, dtype=np.float64), Status.INITIAL
                continue
            pred = compose(poses[k - 1], relative(odom_start[k - 1], odom_start[k]))
            r = ranges[k]
            if r is None:
                poses[k], status[k] = pred, Status.NO_SCAN
                continue
            sweep = relative(odom_start[k], odom_end[k]) if self.config.deskew else zero
            pts, _, _ = deskewed_points(scans[k], r, mount, sweep)
            est, st = self.register(pts, pred)
            poses[k] = (est[0], est[1], wrap_angle(est[2]))
            status[k] = st
        stamps = np.array([s.stamp_ns for s in scans], dtype=np.int64)
        return Localisation(stamps, poses, status)
