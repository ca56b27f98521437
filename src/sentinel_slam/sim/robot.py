"""Robot motion and proprioception: the path and robot a world file describes, path following,
wheel odometry from encoder ticks, IMU, EKF.

The trajectory is analytic (piecewise: dwell, turn in place, straight line, arc, each with a
trapezoidal speed profile), so ground truth can be sampled at any time. Wheel odometry integrates
encoder tick counts the way a diff-drive controller does (nominal wheel radius, calibrated
skid multiplier), while the true wheels have a smaller radius and slip more on turns. The IMU
reports yaw rate with a per-run bias, white noise and quantisation. The EKF is a
robot_localization-style filter on (x, y, yaw, v, w) fusing wheel twist and IMU yaw rate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import WorldError

__all__ = ["DEFAULT_VARIABILITY", "ImuTrack", "OdomTrack", "PathSpec", "PathVariability",
           "RobotSpec", "Trajectory", "TrialPath", "build_trajectory", "lateral_modes", "run_ekf",
           "simulate_imu", "simulate_wheel_odometry", "stamps_us"]



@dataclass(frozen=True)
class PathVariability:
    """How one trial's drive differs from the nominal path, as on the real robot.

    Nav2 following goals T1 -> T10 never drives the same path twice: the robot is placed by hand
    in the start box, the goal checker accepts a stop anywhere within the goal tolerance, the
    controller (DWB / Regulated Pure Pursuit) tracks a leg with a few cm of lateral error, and
    the speed profile varies. Every value is drawn once per trial from the trial's seeded
    generator (the same draw in every condition, so conditions stay paired by trial); Gaussian
    draws are truncated at 3 sigma. All zero reproduces the nominal path exactly. Lengths in
    metres, angles in radians, fractions relative to the path's nominal value.
    """

    goal_sigma_m: float = 0.0        # per-axis offset of where the robot stops at each goal
    goal_tolerance_m: float = 0.25   # hard cap on a goal offset (Nav2 xy_goal_tolerance)
    lateral_sigma_m: float = 0.0     # RMS lateral tracking error along a leg (zero at its ends)
    speed_sigma_frac: float = 0.0    # per leg cruise speed and per turn yaw rate
    accel_sigma_frac: float = 0.0    # per trial linear and yaw acceleration
    start_sigma_m: float = 0.0       # per-axis offset of the start pose in the start box
    start_yaw_sigma: float = 0.0     # start heading offset (rad)
    start_delay_max_s: float = 0.0   # the first goal is sent uniformly in [0, max] after start
    corner_radius_sigma_frac: float = 0.0  # per corner turn radius (rounded-corner paths only)
    clearance_m: float = 0.18        # robot centre to any wall or obstacle face, at least

    @property
    def is_zero(self) -> bool:
        return not any((self.goal_sigma_m, self.lateral_sigma_m, self.speed_sigma_frac,
                        self.accel_sigma_frac, self.start_sigma_m, self.start_yaw_sigma,
                        self.start_delay_max_s, self.corner_radius_sigma_frac))

    def describe(self) -> str:
        """One line for provenance (bag custom_data)."""
        if self.is_zero:
            return "off"
        return (f"goal={self.goal_sigma_m:g}m lateral={self.lateral_sigma_m:g}m "
                f"speed={self.speed_sigma_frac:g} accel={self.accel_sigma_frac:g} "
                f"start={self.start_sigma_m:g}m yaw={math.degrees(self.start_yaw_sigma):g}deg "
                f"delay<={self.start_delay_max_s:g}s corner={self.corner_radius_sigma_frac:g} "
                f"clearance={self.clearance_m:g}m")


# What a world file gets when `path.variability` is absent (see arena.yaml for the reasons).
DEFAULT_VARIABILITY = PathVariability(
    goal_sigma_m=0.03, goal_tolerance_m=0.25, lateral_sigma_m=0.01, speed_sigma_frac=0.05,
    accel_sigma_frac=0.10, start_sigma_m=0.03, start_yaw_sigma=math.radians(3.0),
    start_delay_max_s=1.0, corner_radius_sigma_frac=0.2, clearance_m=0.18,
)


@dataclass(frozen=True)
class PathSpec:
    """Waypoints driven in order: stop at each (Nav2 goals) or round the corners.

    `dwell_s` is the pause at each waypoint in stop mode; None ("auto") spreads the time left in
    the run evenly over the waypoints so the path ends at the run's end.
    """

    waypoints: np.ndarray  # (n, 2)
    speed_mps: float
    accel_mps2: float
    yaw_rate_rps: float
    yaw_accel_rps2: float
    stop_at_waypoints: bool
    turn_radius_m: float
    dwell_s: float | None
    start_yaw: float | None  # None: face the first leg
    variability: PathVariability = PathVariability()  # per-trial spread (default: none)


@dataclass(frozen=True)
class RobotSpec:
    track_m: float
    wheel_radius_m: float          # true radius
    wheel_radius_nominal_m: float  # what the odometry node assumes
    ticks_per_rev: int
    skid_multiplier: float         # calibrated wheel-separation multiplier used by the odometry
    yaw_slip: tuple[float, float]  # per-trial extra wheel rotation on turns (uniform range)
    wheel_noise: float             # relative wheel-speed noise (per 50 ms)
    wheel_rate_hz: float
    imu_rate_hz: float
    imu_bias_sigma_dps: float
    imu_noise_density_dps_rthz: float
    imu_resolution_dps: float
    ekf_rate_hz: float
    ground_truth_rate_hz: float

def stamps_us(start_ns: int, t_s: np.ndarray) -> np.ndarray:
    """Integer-nanosecond stamps rounded to whole microseconds.

    Every simulated stamp is a multiple of 1 us, so the bag writer can order messages of equal
    stamp by adding a per-topic offset of a few nanoseconds without ever crossing another stamp.
    """
    return start_ns + np.rint(np.asarray(t_s, dtype=np.float64) * 1e6).astype(np.int64) * 1000


@dataclass(frozen=True, eq=False)
class OdomTrack:
    """Planar odometry samples (arrays of equal length): pose in `frame`, twist in the body."""

    stamp_ns: np.ndarray
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    v: np.ndarray
    w: np.ndarray
    frame: str = "odom"
    child_frame: str = "base_link"
    pose_var: tuple[float, float, float] = (0.0, 0.0, 0.0)  # x, y, yaw variances (m^2, rad^2)
    twist_var: tuple[float, float] = (0.0, 0.0)             # v, w variances

    def __len__(self) -> int:
        return int(self.stamp_ns.size)


@dataclass(frozen=True, eq=False)
class ImuTrack:
    """IMU samples: yaw rate (rad/s) and body accelerations (m/s^2, gravity on z)."""

    stamp_ns: np.ndarray
    wz: np.ndarray
    ax: np.ndarray
    ay: np.ndarray
    frame: str = "imu_link"
    wz_var: float = 0.0
    acc_var: float = 0.0

    def __len__(self) -> int:
        return int(self.stamp_ns.size)


# --- trajectory ------------------------------------------------------------------------------

def _trapezoid(dist: float, vmax: float, amax: float) -> tuple[float, float, float]:
    """(duration, ramp time, peak speed) of a rest-to-rest move of `dist`."""
    if dist <= 0:
        return 0.0, 0.0, 0.0
    if vmax <= 0:
        raise WorldError("path: speed_mps must be > 0 when the path has more than one waypoint")
    t_ramp = vmax / amax
    if dist >= vmax * t_ramp:
        return dist / vmax + t_ramp, t_ramp, vmax
    t_ramp = math.sqrt(dist / amax)
    return 2 * t_ramp, t_ramp, amax * t_ramp


def _profile(tau: np.ndarray, dur: float, t_ramp: float, vpk: float
             ) -> tuple[np.ndarray, np.ndarray]:
    """Distance and speed at times `tau` into a trapezoidal move."""
    a = vpk / t_ramp if t_ramp > 0 else 0.0
    tau = np.clip(tau, 0.0, dur)
    total = vpk * (dur - t_ramp)
    s = np.where(tau < t_ramp, 0.5 * a * tau * tau,
                 np.where(tau <= dur - t_ramp, vpk * (tau - 0.5 * t_ramp),
                          total - 0.5 * a * (dur - tau) ** 2))
    v = np.where(tau < t_ramp, a * tau, np.where(tau <= dur - t_ramp, vpk, a * (dur - tau)))
    return s, v


@dataclass(frozen=True)
class _Piece:
    kind: str      # "dwell" | "turn" | "line" | "arc"
    t0: float
    dur: float
    t_ramp: float
    peak: float
    x: float
    y: float
    yaw: float
    length: float  # metres (line/arc) or radians (turn, signed)
    radius: float = 0.0
    turn_sign: float = 1.0
    wobble: tuple[float, float] = (0.0, 0.0)  # lateral mode amplitudes of a line (m)


class Trajectory:
    """Ground-truth motion of base_link; `sample(t)` gives (x, y, yaw, v, w) at times t (s)."""

    def __init__(self, pieces: list[_Piece], end_s: float) -> None:
        self.pieces = pieces
        self.starts = np.array([p.t0 for p in pieces])
        self.end_s = end_s

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, ...]:
        t = np.asarray(t, dtype=np.float64)
        x, y, yaw = np.empty_like(t), np.empty_like(t), np.empty_like(t)
        v, w = np.zeros_like(t), np.zeros_like(t)
        which = np.clip(np.searchsorted(self.starts, t, side="right") - 1, 0, len(self.pieces) - 1)
        for i in np.unique(which):
            p = self.pieces[i]
            m = which == i
            tau = t[m] - p.t0
            if p.kind == "dwell":
                x[m], y[m], yaw[m] = p.x, p.y, p.yaw
                continue
            s, sp = _profile(tau, p.dur, p.t_ramp, p.peak)
            if p.kind == "turn":
                sign = 1.0 if p.length >= 0 else -1.0
                x[m], y[m], yaw[m], w[m] = p.x, p.y, p.yaw + sign * s, sign * sp
            elif p.kind == "line" and p.wobble == (0.0, 0.0):
                x[m] = p.x + s * math.cos(p.yaw)
                y[m] = p.y + s * math.sin(p.yaw)
                yaw[m], v[m] = p.yaw, sp
            elif p.kind == "line":
                # Tracking error: offset d(s) to the left of the chord, zero with zero slope at
                # both ends, so the stops and the turns in place are unchanged.
                d, dd, d2 = lateral_modes(s / p.length, p.length, *p.wobble)
                c, sn = math.cos(p.yaw), math.sin(p.yaw)
                x[m] = p.x + s * c - d * sn
                y[m] = p.y + s * sn + d * c
                yaw[m] = p.yaw + np.arctan(dd)
                v[m] = sp * np.sqrt(1.0 + dd * dd)
                w[m] = d2 * sp / (1.0 + dd * dd)
            else:  # arc of radius r, turning left (+1) or right (-1)
                r, sg = p.radius, p.turn_sign
                phi = s / r
                cxr = p.x - sg * r * math.sin(p.yaw)
                cyr = p.y + sg * r * math.cos(p.yaw)
                hd = p.yaw + sg * phi
                x[m] = cxr + sg * r * np.sin(hd)
                y[m] = cyr - sg * r * np.cos(hd)
                yaw[m], v[m], w[m] = hd, sp, sg * sp / r
        yaw = np.angle(np.exp(1j * yaw))
        return x, y, yaw, v, w


def lateral_modes(u: np.ndarray, length: float, a1: float, a2: float
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Lateral offset d (m), slope dd/ds and curvature d2/ds2 (1/m) at fractions `u` of a leg.

    Two smooth shapes that vanish with zero slope at both ends: a one-sided bump
    sin^2(pi u) (RMS 0.612) and an S-curve sin(pi u) sin(2 pi u) (RMS 0.5), orthogonal.
    """
    pu = np.pi * np.asarray(u, dtype=np.float64)
    s1, c1, s2, c2 = np.sin(pu), np.cos(pu), np.sin(2 * pu), np.cos(2 * pu)
    pi, pi2 = math.pi, math.pi ** 2
    d = a1 * s1 * s1 + a2 * s1 * s2
    dd = (a1 * pi * s2 + a2 * (pi * c1 * s2 + 2 * pi * s1 * c2)) / length
    d2 = (a1 * 2 * pi2 * c2 + a2 * (-5 * pi2 * s1 * s2 + 4 * pi2 * c1 * c2)) / length ** 2
    return d, dd, d2


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


@dataclass(frozen=True, eq=False)
class TrialPath:
    """What one trial actually drives: the nominal path with its per-trial spread applied.

    Built by `sim.variability.draw_trial_path`; `TrialPath.nominal(path)` is the path as
    written (every trial the same), which `build_trajectory` turns into exactly the nominal
    trajectory.
    """

    waypoints: np.ndarray       # (n, 2) start pose and the points where the robot stops (m)
    start_yaw_offset: float     # added to the start heading (rad; stop-and-turn paths)
    leg_speed: np.ndarray       # (n-1,) cruise speed of each leg (m/s; stop-and-turn paths)
    turn_rate: np.ndarray       # (n-1,) yaw-rate limit of the turn before each leg (rad/s)
    accel: float                # linear acceleration (m/s^2)
    yaw_accel: float            # yaw acceleration (rad/s^2)
    wobble: np.ndarray          # (n-1, 2) lateral tracking-error mode amplitudes per leg (m)
    corner_radius: np.ndarray   # (n,) turn radius at each waypoint (rounded-corner paths; m)
    cruise_speed: float         # the one speed of a rounded-corner path (m/s)
    start_delay_s: float        # extra wait before the first goal (s)
    shrink: float = 1.0         # share of the drawn spatial spread kept to hold clearance

    @classmethod
    def nominal(cls, path: PathSpec) -> TrialPath:
        n = len(path.waypoints)
        nl = max(n - 1, 0)
        return cls(
            waypoints=path.waypoints, start_yaw_offset=0.0,
            leg_speed=np.full(nl, path.speed_mps), turn_rate=np.full(nl, path.yaw_rate_rps),
            accel=path.accel_mps2, yaw_accel=path.yaw_accel_rps2, wobble=np.zeros((nl, 2)),
            corner_radius=np.full(n, path.turn_radius_m), cruise_speed=path.speed_mps,
            start_delay_s=0.0,
        )


def build_trajectory(path: PathSpec, duration_s: float, trial: TrialPath | None = None
                     ) -> Trajectory:
    """Drive the waypoints: stop-and-turn (Nav2 goals) or rounded corners at constant speed.

    `trial` (default: the nominal path) gives the waypoints actually reached, per-leg speeds,
    lateral tracking error and start delay of one trial.
    """
    tp = trial if trial is not None else TrialPath.nominal(path)
    wps = tp.waypoints
    legs = np.diff(wps, axis=0)
    headings = [math.atan2(d[1], d[0]) for d in legs]
    yaw0 = path.start_yaw if path.start_yaw is not None else (headings[0] if headings else 0.0)
    pieces: list[_Piece] = []
    t = 0.0
    x, y, yaw = float(wps[0, 0]), float(wps[0, 1]), yaw0

    if path.stop_at_waypoints or len(wps) < 3:
        if tp.start_yaw_offset:
            yaw0 = yaw = _wrap(yaw0 + tp.start_yaw_offset)
        # Duration without pauses first, so that "auto" dwell fills the run.
        moves = []
        cur = yaw0
        for i, (d, h) in enumerate(zip(legs, headings, strict=False)):
            dyaw = _wrap(h - cur)
            moves.append((dyaw, float(np.hypot(*d)), h, float(tp.turn_rate[i]),
                          float(tp.leg_speed[i]), tp.wobble[i]))
            cur = h
        busy = sum(_trapezoid(abs(a), rate, tp.yaw_accel)[0]
                   + _trapezoid(L, speed, tp.accel)[0] for a, L, _, rate, speed, _ in moves)
        n_stops = len(wps)
        dwell = path.dwell_s
        if dwell is None:
            dwell = max(0.0, (duration_s - busy - tp.start_delay_s) / n_stops)
        for k, (dyaw, length, h, rate, speed, wob) in enumerate(moves):
            first = dwell + tp.start_delay_s if k == 0 else dwell
            pieces.append(_Piece("dwell", t, first, 0, 0, x, y, yaw, 0.0))
            t += first
            if abs(dyaw) > 1e-9:
                dur, tr, pk = _trapezoid(abs(dyaw), rate, tp.yaw_accel)
                pieces.append(_Piece("turn", t, dur, tr, pk, x, y, yaw, dyaw))
                t += dur
                yaw = h
            if length > 0:
                dur, tr, pk = _trapezoid(length, speed, tp.accel)
                pieces.append(_Piece("line", t, dur, tr, pk, x, y, yaw, length,
                                     wobble=(float(wob[0]), float(wob[1]))))
                t += dur
                x, y = x + length * math.cos(yaw), y + length * math.sin(yaw)
        pieces.append(_Piece("dwell", t, max(duration_s - t, 0.0) + 1e6, 0, 0, x, y, yaw, 0.0))
        return Trajectory(pieces, t)

    # Rounded corners: legs shortened by each arc's tangent length, driven at constant speed
    # (no ramps: the robot is already moving when the run starts).
    v0 = tp.cruise_speed
    if path.speed_mps <= 0 or v0 <= 0:
        raise WorldError("path: rounded-corner paths need speed_mps > 0")
    radius = [float(r) for r in tp.corner_radius]
    trims = [0.0]
    for i in range(1, len(headings)):
        turn = _wrap(headings[i] - headings[i - 1])
        trims.append(abs(radius[i] * math.tan(turn / 2)) if radius[i] > 0 else 0.0)
    trims.append(0.0)
    lead = (path.dwell_s or 0.0) + tp.start_delay_s
    if lead:
        pieces.append(_Piece("dwell", t, lead, 0, 0, x, y, yaw, 0.0))
        t += lead
    yaw = headings[0]
    for i, (d, h) in enumerate(zip(legs, headings, strict=False)):
        length = float(np.hypot(*d)) - trims[i] - trims[i + 1]
        if length < -1e-9:
            raise WorldError("path.turn_radius_m: too large for the path's legs")
        if length > 0:
            wob = tp.wobble[i]
            pieces.append(_Piece("line", t, length / v0, 0.0, v0, x, y, yaw, length,
                                 wobble=(float(wob[0]), float(wob[1]))))
            t += length / v0
            x, y = x + length * math.cos(yaw), y + length * math.sin(yaw)
        if i + 1 < len(headings):
            turn = _wrap(headings[i + 1] - h)
            r = radius[i + 1]
            if abs(turn) > 1e-9 and r > 0:
                arc = abs(turn) * r
                sg = math.copysign(1.0, turn)
                pieces.append(_Piece("arc", t, arc / v0, 0.0, v0, x, y, yaw, arc, r, sg))
                t += arc / v0
                cxr, cyr = x - sg * r * math.sin(yaw), y + sg * r * math.cos(yaw)
                yaw = yaw + sg * arc / r
                x, y = cxr + sg * r * math.sin(yaw), cyr - sg * r * math.cos(yaw)
            yaw = headings[i + 1]
    pieces.append(_Piece("dwell", t, max(duration_s - t, 0.0) + 1e6, 0, 0, x, y, _wrap(yaw), 0.0))
    return Trajectory(pieces, t)


# --- proprioception --------------------------------------------------------------------------

_FINE_HZ = 1000.0


def simulate_wheel_odometry(
    traj: Trajectory, robot: RobotSpec, duration_s: float, start_ns: int,
    rng: np.random.Generator,
) -> OdomTrack:
    """Integrate encoder ticks (as a diff-drive controller does) into odometry at wheel_rate_hz."""
    n_fine = round(duration_s * _FINE_HZ) + 1
    tf = np.arange(n_fine) / _FINE_HZ
    _, _, _, v, w = traj.sample(tf)
    slip = rng.uniform(*robot.yaw_slip)
    b_true = robot.track_m * robot.skid_multiplier * (1.0 + slip)
    # Slowly varying wheel-speed noise (floor texture), constant over 50 ms blocks.
    blocks = np.arange(n_fine) // 50
    nl = 1.0 + robot.wheel_noise * rng.standard_normal(int(blocks[-1]) + 1)[blocks]
    nr = 1.0 + robot.wheel_noise * rng.standard_normal(int(blocks[-1]) + 1)[blocks]
    v_l = (v - w * b_true / 2) * nl
    v_r = (v + w * b_true / 2) * nr
    rad_per_tick = 2 * math.pi / robot.ticks_per_rev
    ang_l = np.concatenate([[0.0], np.cumsum(v_l[:-1]) / _FINE_HZ]) / robot.wheel_radius_m
    ang_r = np.concatenate([[0.0], np.cumsum(v_r[:-1]) / _FINE_HZ]) / robot.wheel_radius_m
    period = 1.0 / robot.wheel_rate_hz
    n_out = math.floor(duration_s / period + 1e-9)
    t_out = (np.arange(n_out) + 0.5) * period  # half-period phase: distinct from other topics
    fi = np.minimum(np.rint(t_out * _FINE_HZ).astype(np.int64), n_fine - 1)
    ticks_l = np.floor(ang_l[fi] / rad_per_tick)
    ticks_r = np.floor(ang_r[fi] / rad_per_tick)
    d_l = np.diff(np.concatenate([[0.0], ticks_l])) * rad_per_tick * robot.wheel_radius_nominal_m
    d_r = np.diff(np.concatenate([[0.0], ticks_r])) * rad_per_tick * robot.wheel_radius_nominal_m
    b_nom = robot.track_m * robot.skid_multiplier
    ds = (d_l + d_r) / 2
    dth = (d_r - d_l) / b_nom
    dt = np.diff(np.concatenate([[0.0], t_out]))
    yaw = np.cumsum(dth)
    mid = yaw - dth / 2
    x = np.cumsum(ds * np.cos(mid))
    y = np.cumsum(ds * np.sin(mid))
    stamps = stamps_us(start_ns, t_out)
    return OdomTrack(stamps, x, y, np.angle(np.exp(1j * yaw)), ds / dt, dth / dt, "odom",
                     "base_link", (1e-3, 1e-3, 1e-2), (1e-3, 3e-2))


def simulate_imu(
    traj: Trajectory, robot: RobotSpec, duration_s: float, start_ns: int,
    rng: np.random.Generator,
) -> ImuTrack:
    """Yaw rate at imu_rate_hz with a constant bias, white noise and quantisation."""
    period = 1.0 / robot.imu_rate_hz
    n = math.floor(duration_s / period + 1e-9)
    t = (np.arange(n) + 0.25) * period
    _, _, _yaw, v, w = traj.sample(t)
    _, _, _, v2, _ = traj.sample(t + 1e-3)
    bias = math.radians(robot.imu_bias_sigma_dps) * rng.standard_normal()
    sigma = math.radians(robot.imu_noise_density_dps_rthz) * math.sqrt(robot.imu_rate_hz / 2)
    wz = w + bias + sigma * rng.standard_normal(n)
    if robot.imu_resolution_dps > 0:
        q = math.radians(robot.imu_resolution_dps)
        wz = np.rint(wz / q) * q
    ax = (v2 - v) / 1e-3 + 0.05 * rng.standard_normal(n)
    ay = v * w + 0.05 * rng.standard_normal(n)
    stamps = stamps_us(start_ns, t)
    return ImuTrack(stamps, wz, ax, ay, "imu_link", max(sigma, 1e-6) ** 2 + bias**2, 0.05**2)


def run_ekf(
    wheel: OdomTrack, imu: ImuTrack, rate_hz: float, duration_s: float, start_ns: int,
    q_acc: float = 0.5, q_alpha: float = 2.0,
) -> OdomTrack:
    """EKF on (x, y, yaw, v, w): predict with constant velocities, update v, w from the wheel
    twist and w from the IMU, publish at `rate_hz` (robot_localization's two_d_mode ekf_node)."""
    period = 1.0 / rate_hz
    n_out = math.floor(duration_s / period + 1e-9)
    t_out_ns = stamps_us(start_ns, (np.arange(n_out) + 0.75) * period)
    # Merge the streams in time order: (stamp, kind, index).
    kinds = np.concatenate([np.zeros(len(wheel), np.int8), np.ones(len(imu), np.int8),
                            np.full(n_out, 2, np.int8)])
    stamps = np.concatenate([wheel.stamp_ns, imu.stamp_ns, t_out_ns])
    idxs = np.concatenate([np.arange(len(wheel)), np.arange(len(imu)), np.arange(n_out)])
    order = np.lexsort((kinds, stamps))
    r_wv, r_ww = wheel.twist_var
    r_iw = imu.wz_var
    wv, ww, iw = wheel.v.tolist(), wheel.w.tolist(), imu.wz.tolist()
    st, kd, ix = stamps[order].tolist(), kinds[order].tolist(), idxs[order].tolist()
    # Scalar code: a 5x5 filter run 8,000 times per minute is faster in plain floats than numpy.
    x = y = th = v = w = 0.0
    P = [[0.0] * 5 for _ in range(5)]
    for i in range(5):
        P[i][i] = 1e-6
    t_prev = start_ns
    ox, oy, oth, ov, ow = (np.zeros(n_out) for _ in range(5))
    pvar = np.zeros((n_out, 3))
    for s, k, j in zip(st, kd, ix, strict=False):
        dt = (s - t_prev) * 1e-9
        if dt > 0:
            c, sn = math.cos(th), math.sin(th)
            x += v * c * dt
            y += v * sn * dt
            th += w * dt
            # F = I + J dt with J[0][2] = -v s, J[0][3] = c, J[1][2] = v c, J[1][3] = s, J[2][4] = 1
            a02, a03, a12, a13, a24 = -v * sn * dt, c * dt, v * c * dt, sn * dt, dt
            # FP = F @ P
            FP = [row[:] for row in P]
            for col in range(5):
                FP[0][col] += a02 * P[2][col] + a03 * P[3][col]
                FP[1][col] += a12 * P[2][col] + a13 * P[3][col]
                FP[2][col] += a24 * P[4][col]
            # P = FP @ F^T
            for r in range(5):
                row = FP[r]
                row[0] += a02 * row[2] + a03 * row[3]
                row[1] += a12 * row[2] + a13 * row[3]
                row[2] += a24 * row[4]
            P = FP
            P[3][3] += (q_acc * dt) ** 2 + 1e-9
            P[4][4] += (q_alpha * dt) ** 2 + 1e-9
            t_prev = s
        if k == 2:
            ox[j], oy[j], oth[j], ov[j], ow[j] = x, y, th, v, w
            pvar[j] = (P[0][0], P[1][1], P[2][2])
            continue
        meas = [(3, wv[j], r_wv), (4, ww[j], r_ww)] if k == 0 else [(4, iw[j], r_iw)]
        for comp, z, rv in meas:
            innov = z - (v if comp == 3 else w)
            sden = P[comp][comp] + rv
            gain = [P[r][comp] / sden for r in range(5)]
            x += gain[0] * innov
            y += gain[1] * innov
            th += gain[2] * innov
            v += gain[3] * innov
            w += gain[4] * innov
            pc = P[comp][:]
            for r in range(5):
                gr = gain[r]
                if gr != 0.0:
                    row = P[r]
                    for col in range(5):
                        row[col] -= gr * pc[col]
    oth = np.angle(np.exp(1j * oth))
    var = tuple(float(a) for a in pvar.mean(axis=0)) if n_out else (0.0, 0.0, 0.0)
    return OdomTrack(t_out_ns, ox, oy, oth, ov, ow, "odom", "base_link",
                     var, (r_wv, min(r_ww, r_iw)))  # type: ignore[arg-type]
