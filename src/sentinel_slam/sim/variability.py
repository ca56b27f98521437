"""Trial-to-trial variability of the drive: one `TrialPath` drawn per trial.

On the real robot every trial of a condition drives a slightly different path (start pose in
the start box, where the goal checker stops the robot, the controller's lateral tracking error,
the speed profile). `draw_trial_path` draws all of it once per trial from the trial's own
generator, with a fixed number of draws whatever the parameters (so changing one spread does not
reshuffle the others), and keeps the drawn path at least `clearance_m` from every wall and
obstacle face: a goal offset, a leg's tracking error or, last, the whole spatial spread is
shrunk until it does. Geometry is the same in every condition of a world (conditions only
re-material faces), so the same trial drives the same path in every condition.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .robot import PathSpec, PathVariability, Trajectory, TrialPath, build_trajectory, lateral_modes
from .world import Wall

__all__ = ["SHRINK_STEPS", "TRUNCATE_SIGMA", "clearance", "draw_trial_path", "lateral_sigmas",
           "path_clearance"]

TRUNCATE_SIGMA = 3.0                       # Gaussian draws are clipped at this many sigma
SHRINK_STEPS = (1.0, 0.75, 0.5, 0.25, 0.0)  # shares of a perturbation tried to keep clearance
_SAMPLE_S = 0.02                           # clearance checked along the path every 20 ms (4 mm)
_LEG_SAMPLES = 65
_EPS = 1e-9


def lateral_sigmas(lateral_sigma_m: float) -> tuple[float, float]:
    """Sigmas of the bump and S-curve amplitudes whose leg-averaged RMS is `lateral_sigma_m`.

    Mean square over a leg is 3/8 a1^2 + 1/4 a2^2 (the modes are orthogonal); the S-curve gets
    half the bump's sigma (tracking error is dominated by its slowest component).
    """
    s1 = lateral_sigma_m / math.sqrt(3 / 8 + 1 / 16)
    return s1, s1 / 2


def clearance(points: np.ndarray, segs: np.ndarray) -> np.ndarray:
    """Distance (m) from each point (m, 2) to the nearest segment (k, 4: x0 y0 x1 y1)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 1, 2)
    if segs.size == 0:
        return np.full(p.shape[0], np.inf)
    a, b = segs[None, :, :2], segs[None, :, 2:]
    ab = b - a
    t = np.clip(((p - a) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-18), 0.0, 1.0)
    q = a + t[..., None] * ab
    return np.sqrt(((p - q) ** 2).sum(-1)).min(axis=1)


def wall_segments(walls: Sequence[Wall]) -> np.ndarray:
    """Every wall and obstacle face (whatever its height or active time): the robot must not
    be where a handheld sheet will be either."""
    return np.array([[*w.p0, *w.p1] for w in walls], dtype=np.float64).reshape(-1, 4)


def path_clearance(traj: Trajectory, segs: np.ndarray, duration_s: float) -> float:
    """Smallest distance (m) from base_link to a wall over the run (sampled every 20 ms)."""
    end = min(max(traj.end_s, 0.0), duration_s)
    t = np.append(np.arange(0.0, end, _SAMPLE_S), end)
    x, y, _, _, _ = traj.sample(t)
    return float(clearance(np.column_stack([x, y]), segs).min())


def _trunc(z: np.ndarray | float) -> np.ndarray:
    return np.clip(z, -TRUNCATE_SIGMA, TRUNCATE_SIGMA)


def _leg_points(p0: np.ndarray, p1: np.ndarray, wob: np.ndarray) -> np.ndarray:
    """Points along a leg from p0 to p1 with lateral modes `wob` (the driven shape)."""
    d = p1 - p0
    length = float(np.hypot(*d))
    u = np.linspace(0.0, 1.0, _LEG_SAMPLES)
    if length <= 0:
        return np.repeat(p0[None, :], u.size, axis=0)
    off, _, _ = lateral_modes(u, length, float(wob[0]), float(wob[1]))
    n = np.array([-d[1], d[0]]) / length
    return p0 + u[:, None] * d + off[:, None] * n


def _fit_corners(path: PathSpec, wps: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """Shrink corner radii so each leg of a rounded-corner path still holds both arcs."""
    radius = radius.copy()
    legs = np.diff(wps, axis=0)
    heads = np.arctan2(legs[:, 1], legs[:, 0])
    turn = np.angle(np.exp(1j * np.diff(heads)))
    tan = np.zeros(len(wps))
    tan[1:-1] = np.abs(np.tan(turn / 2))
    for i, d in enumerate(legs):
        length = float(np.hypot(*d))
        need = radius[i] * tan[i] + radius[i + 1] * tan[i + 1]
        if need > length:
            radius[i:i + 2] *= length / need * (1 - 1e-9)
    return radius


def draw_trial_path(
    path: PathSpec, variability: PathVariability | None, walls: Sequence[Wall],
    duration_s: float, rng: np.random.Generator,
) -> TrialPath:
    """One trial's drive (the nominal path when `variability` is zero or None).

    Draws (always the same count): start and goal offsets (n, 2), start yaw, per-leg lateral
    modes (n-1, 2), per-leg speed and per-turn yaw-rate factors, one acceleration factor, the
    start delay, per-corner radius factors.
    """
    var = variability if variability is not None else path.variability
    nominal = TrialPath.nominal(path)
    if var.is_zero:
        return nominal
    wps0 = np.asarray(path.waypoints, dtype=np.float64)
    n = len(wps0)
    nl = max(n - 1, 0)
    z_goal = rng.standard_normal((n, 2))
    z_yaw = rng.standard_normal()
    z_wob = rng.standard_normal((nl, 2))
    z_speed = rng.standard_normal(nl)
    z_turn = rng.standard_normal(nl)
    z_acc = rng.standard_normal()
    u_delay = rng.random()
    z_corner = rng.standard_normal(n)

    offsets = var.goal_sigma_m * _trunc(z_goal)
    offsets[0] = var.start_sigma_m * _trunc(z_goal[0])
    norm = np.hypot(offsets[1:, 0], offsets[1:, 1])
    cap = np.minimum(1.0, var.goal_tolerance_m / np.maximum(norm, 1e-18))
    offsets[1:] *= cap[:, None]
    s1, s2 = lateral_sigmas(var.lateral_sigma_m)
    wobble = _trunc(z_wob) * np.array([s1, s2])
    rounded = not (path.stop_at_waypoints or n < 3)
    corner_dev = var.corner_radius_sigma_frac * _trunc(z_corner) if rounded else np.zeros(n)
    speed_f = 1.0 + var.speed_sigma_frac * _trunc(z_speed)
    turn_f = 1.0 + var.speed_sigma_frac * _trunc(z_turn)
    acc_f = 1.0 + var.accel_sigma_frac * float(_trunc(z_acc))

    segs = wall_segments(walls)
    nominal_traj = build_trajectory(path, duration_s, nominal)
    need = min(var.clearance_m, path_clearance(nominal_traj, segs, duration_s))

    # Each stop point pulled back towards its goal until it keeps clearance.
    for i in range(n):
        for k in SHRINK_STEPS:
            if k == 0.0 or clearance(wps0[i] + k * offsets[i], segs)[0] >= need - _EPS:
                offsets[i] *= k
                break
    # Each leg's tracking error shrunk until the leg keeps clearance (or its chord's).
    wps = wps0 + offsets
    for i in range(nl):
        chord = float(clearance(_leg_points(wps[i], wps[i + 1], np.zeros(2)), segs).min())
        leg_need = min(need, chord)
        for k in SHRINK_STEPS:
            if k == 0.0 or float(clearance(_leg_points(wps[i], wps[i + 1], k * wobble[i]),
                                           segs).min()) >= leg_need - _EPS:
                wobble[i] *= k
                break

    def make(share: float) -> TrialPath:
        w = wps0 + share * offsets
        radius = path.turn_radius_m * (1.0 + share * corner_dev)
        if rounded:
            radius = _fit_corners(path, w, radius)
        return TrialPath(
            waypoints=w, start_yaw_offset=var.start_yaw_sigma * float(_trunc(z_yaw)),
            leg_speed=path.speed_mps * speed_f, turn_rate=path.yaw_rate_rps * turn_f,
            accel=path.accel_mps2 * acc_f, yaw_accel=path.yaw_accel_rps2 * acc_f,
            wobble=share * wobble, corner_radius=radius,
            cruise_speed=path.speed_mps * (float(speed_f[0]) if nl else 1.0),
            start_delay_s=var.start_delay_max_s * float(u_delay), shrink=share,
        )

    # Last resort (a chord or an arc cutting a corner): shrink the whole spatial spread; at 0
    # the geometry is the nominal path's, which holds `need` by construction.
    for share in SHRINK_STEPS:
        tp = make(share)
        if share == 0.0 or path_clearance(build_trajectory(path, duration_s, tp), segs,
                                          duration_s) >= need - 1e-6:
            return tp
    raise AssertionError("unreachable")  # pragma: no cover
