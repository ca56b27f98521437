"""A scan's beams as rays in the odom frame: each beam at its own firing pose.

The laser moves during a sweep (0.1 s at 10 Hz: 4.5 deg while turning at 45 deg/s), so each
beam is placed with the pose at its firing time under the constant twist of the scan
context's `laser_in_odom` (first-order, as a driver-side deskew does). :func:`sweep` gives
every beam's pose and direction, :func:`beam_rays` the valid beams with their ranges and
endpoints; both are computed once per scan context however many detectors ask (the map-less
evidence grid, :mod:`.odom_grid`, the flicker detector and the session map read them).

The sweep runs in a compiled kernel when numba is available (see :mod:`.kernels`); the numpy
path gives the same numbers. When the pose provider had the poses bracketing the sweep
(`laser_in_odom.knots`, see :mod:`.poses`), each beam's pose is interpolated from them at its
firing time instead (numpy: a turn that starts or stops within a 1-4 Hz sweep is followed, not
extrapolated from the first beam's twist).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import kernels

__all__ = ["TAYLOR_MAX_RAD", "Rays", "Sweep", "beam_period_s", "beam_rays", "cos_sin_small",
           "scan_directions", "sweep", "sweep_end_ns"]


@dataclass(frozen=True, eq=False)
class Rays:
    """The valid beams of one scan in the odom frame, deskewed with the sweep's twist.

    `index` are the beam indices; `ox, oy` the laser position when the beam fired, `phi` the
    beam's direction (rad), `r` its range (m), `ex, ey` its endpoint; `cos_phi, sin_phi` the
    direction's cosine and sine as the endpoint used them (np.cos / np.sin of `phi` when not
    given)."""

    index: np.ndarray
    ox: np.ndarray
    oy: np.ndarray
    phi: np.ndarray
    r: np.ndarray
    ex: np.ndarray
    ey: np.ndarray
    cos_phi: np.ndarray | None = None
    sin_phi: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.cos_phi is None:
            object.__setattr__(self, "cos_phi", np.cos(self.phi))
        if self.sin_phi is None:
            object.__setattr__(self, "sin_phi", np.sin(self.phi))


@dataclass(frozen=True, eq=False)
class Sweep:
    """Every beam of one scan at its firing time in the odom frame, under the constant twist
    of `laser_in_odom`: the laser's position `ox, oy` and yaw, how far it has turned since
    the first beam (`cos_turn, sin_turn` of yaw - yaw[0]), and the beam's direction `phi`
    with its cosine and sine."""

    ox: np.ndarray
    oy: np.ndarray
    yaw: np.ndarray
    phi: np.ndarray
    cos_phi: np.ndarray
    sin_phi: np.ndarray
    cos_turn: np.ndarray
    sin_turn: np.ndarray


def beam_period_s(scan) -> float:
    """Time between consecutive beams: the driver's time_increment, else the sweep time
    spread over the beams, else 0 (no deskew)."""
    n = scan.ranges.shape[0]
    if scan.time_increment > 0:
        return float(scan.time_increment)
    if scan.scan_time > 0 and n > 1:
        return float(scan.scan_time) / (n - 1)
    return 0.0


def sweep_end_ns(scan) -> int:
    """The stamp of the scan's last beam: its stamp plus the beam period times the beams after
    the first (the stamp itself without a beam period)."""
    n = scan.ranges.shape[0]
    return int(scan.stamp_ns) + round(beam_period_s(scan) * max(n - 1, 0) * 1e9)


# Beyond this turn within one sweep (rad) the turn's cosine and sine come from libm, below it
# from their Taylor series (13th / 14th power, truncation < 1e-19): numpy's float64 cos and sin
# are scalar libm calls (~10 ns each), four per beam otherwise.
TAYLOR_MAX_RAD = 0.25


def cos_sin_small(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """cos and sin of angles |a| <= TAYLOR_MAX_RAD by their Taylor series, Horner's order (the
    compiled kernel evaluates the same expressions)."""
    a2 = a * a
    c = 1.0 + a2 * (-1.0 / 2.0 + a2 * (1.0 / 24.0 + a2 * (-1.0 / 720.0 + a2 * (
        1.0 / 40320.0 + a2 * (-1.0 / 3628800.0 + a2 * (1.0 / 479001600.0))))))
    s = a * (1.0 + a2 * (-1.0 / 6.0 + a2 * (1.0 / 120.0 + a2 * (-1.0 / 5040.0 + a2 * (
        1.0 / 362880.0 + a2 * (-1.0 / 39916800.0 + a2 * (1.0 / 6227020800.0)))))))
    return c, s


_DIRS: dict[tuple[int, float, float], tuple[np.ndarray, np.ndarray]] = {}


def scan_directions(n: int, angle_min: float, inc: float) -> tuple[np.ndarray, np.ndarray]:
    """cos and sin of the beams' bearings in the laser frame (angle_min + i inc), computed
    once per scan geometry."""
    key = (int(n), float(angle_min), float(inc))
    got = _DIRS.get(key)
    if got is None:
        if len(_DIRS) > 16:
            _DIRS.clear()
        th = angle_min + np.arange(n) * inc
        got = _DIRS[key] = (np.cos(th), np.sin(th))
    return got


_LAST: list[tuple[Any, Sweep | None]] = [(None, None)]   # the last context asked, its sweep


def sweep(ctx) -> Sweep | None:
    """Every beam's firing pose (:class:`Sweep`), or None without an odom pose; computed once
    per scan context however many detectors ask.

    The laser's pose moves during the sweep (0.1 s at 10 Hz: 4.5 deg while turning at 45
    deg/s), so each beam uses the pose at its own firing time under the constant twist of
    `ctx.laser_in_odom` (first-order, as a driver-side deskew does)."""
    last_ctx, last = _LAST[0]
    if last_ctx is ctx:
        return last
    lm = ctx.laser_in_odom
    if lm is None or not lm.is_finite():
        return None
    sc = ctx.scan
    n = sc.ranges.shape[0]
    a0, inc = float(sc.angle_min), float(sc.angle_increment)
    period = beam_period_s(sc)
    cth, sth = scan_directions(n, a0, inc)
    yaw0, w = float(lm.yaw), float(lm.w)
    cy0, sy0 = math.cos(yaw0), math.sin(yaw0)
    k = kernels.compiled()
    out = np.empty((8, n))
    if lm.knots is not None:
        _sweep_knots(period, lm.knots, yaw0, a0, inc, cy0, sy0, cth, sth, out)
    elif k is not None:
        k.odom_sweep(period, float(lm.x), float(lm.y), yaw0, float(lm.vx), float(lm.vy), w,
                     a0, inc, cy0, sy0, cth, sth, TAYLOR_MAX_RAD, out)
    else:
        _sweep_numpy(period, float(lm.x), float(lm.y), yaw0, float(lm.vx), float(lm.vy), w,
                     a0, inc, cy0, sy0, cth, sth, out)
    res = Sweep(*out)
    _LAST[0] = (ctx, res)
    return res


def _sweep_numpy(period, x, y, yaw0, vx, vy, w, a0, inc, cy0, sy0, cth, sth, out) -> None:
    """The numpy path of the compiled ``odom_sweep`` (the same expressions, element-wise)."""
    j = np.arange(cth.shape[0])
    t = j * period
    turn = w * t
    half = 0.5 * w * t
    if np.max(np.abs(turn), initial=0.0) <= TAYLOR_MAX_RAD:
        cd, sd = cos_sin_small(turn)
        ch, sh = cos_sin_small(half)
    else:
        cd, sd = np.cos(turn), np.sin(turn)
        ch, sh = np.cos(half), np.sin(half)
    cm, sm = cy0 * ch - sy0 * sh, sy0 * ch + cy0 * sh
    out[0] = x + t * (cm * vx - sm * vy)
    out[1] = y + t * (sm * vx + cm * vy)
    out[2] = yaw = yaw0 + turn
    out[3] = yaw + a0 + j * inc
    cyaw, syaw = cy0 * cd - sy0 * sd, sy0 * cd + cy0 * sd
    out[4] = cyaw * cth - syaw * sth
    out[5] = syaw * cth + cyaw * sth
    out[6] = cd
    out[7] = sd


def _sweep_knots(period, knots, yaw0, a0, inc, cy0, sy0, cth, sth, out) -> None:
    """The sweep with each beam's pose interpolated between the knots
    (:class:`~.map_consistency.SweepKnots`): the base linearly in time, then its mount. The
    turn since the first beam gives every rotation (one cosine and sine per beam, by its
    Taylor series while small); no compiled kernel: numpy's interpolation dominates."""
    n = cth.shape[0]
    t = np.arange(n) * period
    kt = knots.t_s
    bx, by = np.interp(t, kt, knots.x), np.interp(t, kt, knots.y)
    turn = np.interp(t, kt, knots.yaw - knots.yaw[0])
    if np.max(np.abs(turn), initial=0.0) <= TAYLOR_MAX_RAD:
        cd, sd = cos_sin_small(turn)
    else:
        cd, sd = np.cos(turn), np.sin(turn)
    mx, my, _ = knots.mount
    cb0, sb0 = math.cos(float(knots.yaw[0])), math.sin(float(knots.yaw[0]))
    cb, sb = cb0 * cd - sb0 * sd, sb0 * cd + cb0 * sd
    out[0] = bx + cb * mx - sb * my
    out[1] = by + sb * mx + cb * my
    out[2] = yaw = yaw0 + turn
    out[3] = yaw + a0 + np.arange(n) * inc
    cyaw, syaw = cy0 * cd - sy0 * sd, sy0 * cd + cy0 * sd
    out[4] = cyaw * cth - syaw * sth
    out[5] = syaw * cth + cyaw * sth
    out[6] = cd
    out[7] = sd


_LAST_RAYS: list[tuple[Any, Rays | None]] = [(None, None)]


def beam_rays(ctx) -> Rays | None:
    """The scan's valid beams in the odom frame (:func:`sweep`), or None without an odom
    pose; computed once per scan context (the detectors share it: do not modify it)."""
    last_ctx, last = _LAST_RAYS[0]
    if last_ctx is ctx:
        return last
    sw = sweep(ctx)
    if sw is None:
        return None
    idx = np.flatnonzero(ctx.valid)
    r = ctx.scan.ranges[idx].astype(np.float64)
    ox, oy, c, s = sw.ox[idx], sw.oy[idx], sw.cos_phi[idx], sw.sin_phi[idx]
    rays = Rays(idx, ox, oy, sw.phi[idx], r, ox + r * c, oy + r * s, c, s)
    _LAST_RAYS[0] = (ctx, rays)
    return rays
