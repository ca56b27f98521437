"""Trajectory metrics with evo: APE and RPE, translation and rotation, per scan.

The estimate is a localisation in the map frame the ground truth lives in, so APE is taken
without any alignment (aligning would hide exactly the drift we measure). Poses are planar
(z = 0, yaw only). RPE uses pairs `rpe_delta_frames` scans apart (10 = 1 s at 10 Hz), every
scan starting a pair (`all_pairs`), so each pair can be attributed to the tile it starts in.
evo is imported lazily (the `eval` extra).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["TrajectoryErrors", "error_stats", "pooled_stats", "trajectory_errors"]


@dataclass(frozen=True, eq=False)
class TrajectoryErrors:
    """Per-pose APE and per-pair RPE of one estimate against the ground truth."""

    ape_trans_m: np.ndarray   # (N,) |t_est - t_ref|
    ape_rot_deg: np.ndarray   # (N,) angle of R_ref^T R_est
    rpe_trans_m: np.ndarray   # (M,) translation error of the relative motion over a pair
    rpe_rot_deg: np.ndarray   # (M,)
    rpe_start: np.ndarray     # (M,) index of each pair's first pose
    rpe_delta_frames: int


def _evo_trajectory(t_s: np.ndarray, poses: np.ndarray):
    from evo.core.trajectory import PoseTrajectory3D

    yaw = np.asarray(poses[:, 2], dtype=np.float64)
    xyz = np.column_stack([poses[:, 0], poses[:, 1], np.zeros(len(poses))])
    quat = np.column_stack([np.cos(yaw / 2), np.zeros(len(yaw)), np.zeros(len(yaw)),
                            np.sin(yaw / 2)])  # w, x, y, z
    return PoseTrajectory3D(positions_xyz=xyz, orientations_quat_wxyz=quat, timestamps=t_s)


def trajectory_errors(stamps_ns: np.ndarray, estimate: np.ndarray, truth: np.ndarray,
                      rpe_delta_frames: int = 10) -> TrajectoryErrors:
    """evo's APE and RPE (translation in metres, rotation in degrees) of `estimate` (N, 3).

    Both trajectories are associated by stamp with `evo.core.sync` (they share the scan
    stamps, so nothing may be lost; a mismatch raises ValueError).
    """
    from evo.core import metrics, sync

    est = np.asarray(estimate, dtype=np.float64)
    ref = np.asarray(truth, dtype=np.float64)
    st = np.asarray(stamps_ns, dtype=np.int64)
    if not (len(est) == len(ref) == len(st)) or len(st) < 2:
        raise ValueError("estimate, truth and stamps must align and hold >= 2 poses")
    t_s = (st - st[0]) * 1e-9
    traj_ref, traj_est = sync.associate_trajectories(
        _evo_trajectory(t_s, ref), _evo_trajectory(t_s, est), max_diff=1e-4)
    if traj_ref.num_poses != len(st):
        raise ValueError("trajectory association dropped poses")
    data = (traj_ref, traj_est)

    def ape(rel) -> np.ndarray:
        m = metrics.APE(rel)
        m.process_data(data)
        return np.asarray(m.error, dtype=np.float64)

    def rpe(rel, delta: int):
        m = metrics.RPE(rel, delta=delta, delta_unit=metrics.Unit.frames, all_pairs=True)
        m.process_data(data)
        return np.asarray(m.error, dtype=np.float64), np.asarray(m.delta_ids, dtype=np.int64)

    a_t = ape(metrics.PoseRelation.translation_part)
    a_r = ape(metrics.PoseRelation.rotation_angle_deg)
    delta = int(rpe_delta_frames)
    if len(st) > delta:
        r_t, ends = rpe(metrics.PoseRelation.translation_part, delta)
        r_r, _ = rpe(metrics.PoseRelation.rotation_angle_deg, delta)
        starts = ends - delta
    else:
        r_t = r_r = np.zeros(0)
        starts = np.zeros(0, dtype=np.int64)
    return TrajectoryErrors(a_t, a_r, r_t, r_r, starts, delta)


def error_stats(err: np.ndarray) -> dict[str, float | int | None]:
    """RMSE, mean, median, max and count of an error array (None when empty)."""
    e = np.asarray(err, dtype=np.float64)
    if e.size == 0:
        return {"rmse": None, "mean": None, "median": None, "max": None, "n": 0}
    return {"rmse": float(np.sqrt(np.mean(e * e))), "mean": float(e.mean()),
            "median": float(np.median(e)), "max": float(e.max()), "n": int(e.size)}


def pooled_stats(errors: Sequence[TrajectoryErrors],
                 tiles: Sequence[np.ndarray] | None = None) -> dict[str, object]:
    """Statistics pooled over runs (every scan weighs the same), overall and per tile.

    `tiles[i]` names the tile of each pose of run i ("" outside every tile); a RPE pair belongs
    to the tile of its first pose.
    """
    def cat(name: str) -> np.ndarray:
        arrs = [getattr(e, name) for e in errors]
        return np.concatenate(arrs) if arrs else np.zeros(0)

    out: dict[str, object] = {
        "ape_trans_m": error_stats(cat("ape_trans_m")),
        "ape_rot_deg": error_stats(cat("ape_rot_deg")),
        "rpe_trans_m": error_stats(cat("rpe_trans_m")),
        "rpe_rot_deg": error_stats(cat("rpe_rot_deg")),
    }
    if tiles is not None:
        names = sorted({str(n) for t in tiles for n in np.unique(t) if n},
                       key=lambda n: (len(n), n))
        per: dict[str, Mapping[str, object]] = {}
        for name in names:
            sel = [(e, np.asarray(t) == name) for e, t in zip(errors, tiles, strict=True)]
            per[name] = {
                "ape_trans_m": error_stats(np.concatenate([e.ape_trans_m[m] for e, m in sel])),
                "ape_rot_deg": error_stats(np.concatenate([e.ape_rot_deg[m] for e, m in sel])),
                "rpe_trans_m": error_stats(np.concatenate(
                    [e.rpe_trans_m[m[e.rpe_start]] for e, m in sel])),
                "rpe_rot_deg": error_stats(np.concatenate(
                    [e.rpe_rot_deg[m[e.rpe_start]] for e, m in sel])),
            }
        out["tiles"] = per
    return out
