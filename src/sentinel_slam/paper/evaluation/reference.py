"""The clean reference map the localiser registers against (the paper's pre-built map).

The paper ran slam_toolbox in localisation mode on a map built beforehand in the clean arena.
Here the map is built the same way, from scans rather than from the wall list: one clean
simulated run of the same world (its own trial number, so it is not one of the evaluated runs)
is placed at its ground-truth poses, beam by beam across each sweep, and the valid beam
endpoints are voxel-averaged (`voxel_m`), which also averages the range noise out of the walls.
The registration target is these voxel centroids. The walls the clean run actually sees are
recorded too: they define the ground-truth map (see :mod:`.occupancy`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .poses import compose, deskewed_points, planar_mount, relative

__all__ = ["REFERENCE_TRIAL", "ReferenceMap", "build_reference", "reference_from_run"]

# Trial number of the map-building run: far from any evaluated trial (0..N-1).
REFERENCE_TRIAL = 9999
# A wall counts as seen by the clean run once this many beams return from it.
_MIN_WALL_HITS = 20


@dataclass(frozen=True, eq=False)
class ReferenceMap:
    """Registration target (voxel centroids, map frame, metres) and its provenance."""

    world: str
    points_xy: np.ndarray          # (N, 2) voxel centroids
    voxel_m: float
    n_scans: int
    observed_walls: tuple[str, ...]  # walls the clean run's LiDAR returned from
    source: str

    def points_xyz(self) -> np.ndarray:
        """The target as the N x 3 (z = 0) cloud small_gicp takes."""
        return np.column_stack([self.points_xy, np.zeros(len(self.points_xy))])


def voxel_centroids(points_xy: np.ndarray, voxel_m: float) -> np.ndarray:
    """Mean of the points in each occupied square voxel (deterministic order)."""
    if len(points_xy) == 0:
        return np.zeros((0, 2))
    key = np.floor(points_xy / voxel_m).astype(np.int64)
    _, inv, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    inv = inv.ravel()
    sx = np.bincount(inv, weights=points_xy[:, 0])
    sy = np.bincount(inv, weights=points_xy[:, 1])
    return np.column_stack([sx / counts, sy / counts])


def reference_from_run(run, voxel_m: float = 0.04) -> ReferenceMap:
    """Build the map from a (clean) SimRun at its ground-truth poses."""
    mount = planar_mount(run.tf_static[0])
    stamps = np.array([s.stamp_ns for s in run.scans], dtype=np.int64)
    t = (stamps - run.start_ns) * 1e-9
    x0, y0, yaw0, _, _ = run.trajectory.sample(t)
    scan_time = np.array([s.scan_time or 0.0 for s in run.scans])
    x1, y1, yaw1, _, _ = run.trajectory.sample(t + scan_time)
    start = np.column_stack([x0, y0, yaw0])
    sweep = relative(start, np.column_stack([x1, y1, yaw1]))
    chunks = []
    for k, scan in enumerate(run.scans):
        pts, _, _ = deskewed_points(scan, scan.ranges, mount, sweep[k])
        if len(pts):
            chunks.append(compose(start[k], np.column_stack([pts, np.zeros(len(pts))]))[:, :2])
    allp = np.vstack(chunks) if chunks else np.zeros((0, 2))
    surf = run.beam_surfaces
    hits = np.bincount(surf[surf >= 0].ravel(), minlength=len(run.world.walls))
    seen = tuple(w.name for w, h in zip(run.world.walls, hits, strict=True)
                 if h >= _MIN_WALL_HITS and w.active_s is None)
    return ReferenceMap(
        world=run.world.name, points_xy=voxel_centroids(allp, voxel_m), voxel_m=float(voxel_m),
        n_scans=len(run.scans), observed_walls=seen,
        source=f"clean run of '{run.world.name}' (trial {run.trial}, seed {run.seed}, "
               f"{len(run.scans)} scans) at ground-truth poses, {voxel_m * 100:g} cm voxels",
    )


def build_reference(world_name: str, seed: int, duration_s: float | None = None,
                    voxel_m: float = 0.04, trial: int = REFERENCE_TRIAL) -> ReferenceMap:
    """Simulate the clean map-building run of a built-in world and build its map."""
    from ...sim import builtin_world, simulate_run

    world = builtin_world(world_name, condition="clean")
    if duration_s is not None:
        world = world.with_duration(duration_s)
    return reference_from_run(simulate_run(world, trial=trial, seed=seed), voxel_m)
