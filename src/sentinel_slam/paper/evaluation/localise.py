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

Why point-to-plane ICP on a thin extruded target: small_gicp estimates normals and
covariances in 3D, and a planar (z = 0) cloud gives degenerate ones (every normal +z, so the
point-to-plane residual vanishes; small_gicp's `RestrictDoFFactor` that would fix this is C++
only). The walls are vertical, so the map is extruded into a few thin layers (±4 cm): its
normals then lie in the plane, across the walls, and the z = 0 scan points register
point-to-plane against them. Point-to-point ICP on the voxel centroids instead stalls up to
~1 cm / 0.7 deg short of the optimum (the 4 cm spacing along the walls makes local minima),
and GICP needs the source extruded too at 5x the cost for no gain. z, roll and pitch are
unobservable this way and dropped (the result is projected to SE(2)). Scans are
motion-compensated with the odometry's motion over the sweep (constant velocity, as KISS-ICP
does).
"""

from __future__ import annotations

import enum
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ...errors import ConfigError
from ...types import Scan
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
    target_layers_m: tuple[float, ...] = (-0.04, -0.02, 0.0, 0.02, 0.04)
    normal_neighbours: int = 20
    max_correspondence_m: float = 0.10
    max_iterations: int = 50
    # Tighter than small_gicp's defaults (1 mm, 0.1 deg): point-to-point ICP creeps along
    # walls in small steps and would otherwise stop short by ~0.1-0.8 deg.
    translation_eps_m: float = 1e-4
    rotation_eps_rad: float = 1e-4
    min_points: int = 30
    min_inlier_ratio: float = 0.3
    max_jump_m: float = 0.25
    max_jump_rad: float = 0.35
    deskew: bool = True

    def __post_init__(self) -> None:
        for name in ("source_voxel_m", "max_correspondence_m", "max_jump_m", "max_jump_rad",
                     "translation_eps_m", "rotation_eps_rad"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ConfigError(f"localiser.{name} must be > 0, got {v}")
        if len(self.target_layers_m) < 2 or self.normal_neighbours < 5:
            raise ConfigError("localiser needs >= 2 target layers and >= 5 normal neighbours")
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
        xy = reference.points_xy
        layers = [np.column_stack([xy, np.full(len(xy), z)]) for z in self.config.target_layers_m]
        self._target = small_gicp.PointCloud(np.vstack(layers))
        self._tree = small_gicp.KdTree(self._target)
        small_gicp.estimate_normals(self._target, self._tree,
                                    num_neighbors=self.config.normal_neighbours)

    def register(self, points_xy: np.ndarray, init: np.ndarray) -> tuple[np.ndarray, Status]:
        """Pose of the base (map frame) whose points match the map, starting from `init`."""
        cfg = self.config
        if len(points_xy) < cfg.min_points:
            return init, Status.FEW_POINTS
        src = np.column_stack([points_xy, np.zeros(len(points_xy))])
        cloud = self._sg.voxelgrid_sampling(src, cfg.source_voxel_m)
        if cloud.size() < cfg.min_points:
            return init, Status.FEW_POINTS
        res = self._sg.align(
            self._target, cloud, self._tree, init_T_target_source=pose_to_matrix(init),
            registration_type="PLANE_ICP", max_correspondence_distance=cfg.max_correspondence_m,
            max_iterations=cfg.max_iterations, rotation_epsilon=cfg.rotation_eps_rad,
            translation_epsilon=cfg.translation_eps_m,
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
