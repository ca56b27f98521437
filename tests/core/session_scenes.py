"""Small synthetic scenes for the session map: a room with an optional glass pane, scanned by
a plain ray caster (glass returns a beam only within `glass_cone_rad` of its normal and lets
every other one through to what lies behind it)."""

from __future__ import annotations

import math

import numpy as np

from sentinel_slam.core.beam_rays import Rays

ROOM = ((0.0, 0.0, 8.0, 0.0), (8.0, 0.0, 8.0, 6.0), (8.0, 6.0, 0.0, 6.0), (0.0, 6.0, 0.0, 0.0))
PANE = (2.0, 3.0, 6.0, 3.0)   # a glass partition across the room


def walls(glass: bool) -> list[tuple[tuple[float, float, float, float], str]]:
    return [(w, "wall") for w in ROOM] + [(PANE, "glass" if glass else "wall")]


def cast(x: float, y: float, phi: np.ndarray, scene, glass_cone_rad: float = math.radians(4)
         ) -> tuple[np.ndarray, np.ndarray]:
    """Ranges (inf: none) and whether each beam went through a pane first."""
    n = phi.size
    c, s = np.cos(phi), np.sin(phi)
    best = np.full(n, np.inf)
    through = np.zeros(n, bool)
    hits = []
    for (x0, y0, x1, y1), mat in scene:
        ex, ey = x1 - x0, y1 - y0
        den = c * (-ey) - s * (-ex)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = ((x0 - x) * (-ey) - (y0 - y) * (-ex)) / den
            u = (c * (y0 - y) - s * (x0 - x)) / den
        ok = (np.abs(den) > 1e-12) & (t > 1e-6) & (u >= 0) & (u <= 1)
        nrm = math.atan2(ex, -ey)
        inc = np.abs(np.arcsin(np.clip(np.abs(np.cos(phi - nrm)), 0, 1)) - math.pi / 2)
        hits.append((np.where(ok, t, np.inf), mat, inc))
    glass_t = np.full(n, np.inf)
    for t, mat, inc in hits:
        if mat == "glass":
            ret = t < np.inf
            ret &= inc <= glass_cone_rad
            best = np.minimum(best, np.where(ret, t, np.inf))
            glass_t = np.minimum(glass_t, t)
        else:
            best = np.minimum(best, t)
    through = glass_t < best
    return best, through


def scan_rays(x: float, y: float, scene, n_beams: int = 1800) -> tuple[Rays, np.ndarray]:
    phi = -math.pi + np.arange(n_beams) * (2 * math.pi / n_beams)
    r, through = cast(x, y, phi, scene)
    ok = np.isfinite(r) & (r < 12.0)
    idx = np.flatnonzero(ok)
    ox, oy = np.full(idx.size, x), np.full(idx.size, y)
    rr, pp = r[idx], phi[idx]
    c, s = np.cos(pp), np.sin(pp)
    return Rays(idx, ox, oy, pp, rr, ox + rr * c, oy + rr * s, c, s), through


def drive(passes: int = 2, step_m: float = 0.1, y: float = 1.5):
    """Laser positions along y = `y` from x 1 to 7 and back, `passes` times."""
    xs = np.arange(1.0, 7.0 + 1e-9, step_m)
    out = []
    for k in range(passes):
        seq = xs if k % 2 == 0 else xs[::-1]
        out.extend((float(v), y) for v in seq)
    return out
