"""Objects in a scan: consecutive returns on one surface.

Two detectors flag a return that is shorter than what they expect: the map test (shorter than
the map's wall in space the map knows is free) and flicker (shorter than what the last second's
views agree on). Either can be a failure (foil's multipath puts a spurious range in front of
the surface) or an object the map or the views lack: a person stepping in, a chair, an opened
door's leaf, a pane the map missed. The difference is physical. An object returns a surface:
neighbouring beams land on it, each within the gap a surface leaves between two beams (the
adaptive breakpoint detector of Borges and Aldon, 2004). Spurious ranges are independent from
beam to beam and almost never line up three in a row. An object is a true return, and masking
it would hide an obstacle from whatever reads the adapted scan (a costmap): so a short return
in a run of at least ``detection.object_min_beams`` on one surface is never flagged.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from ..params import DetectionParams

__all__ = ["full_circle", "surface_gaps", "surface_runs", "unmapped_objects"]


def full_circle(n: int, inc: float) -> bool:
    """The scan's last beam is the first one's neighbour (a 360 deg scanner)."""
    return n > 2 and n * abs(inc) >= 2.0 * math.pi - 0.5 * abs(inc)


def surface_gaps(r: np.ndarray, sigma_r: np.ndarray, inc: float, n_sigma: float,
                 break_angle_rad: float) -> np.ndarray:
    """(N,) the largest distance (m) between the return of beam i - 1 and that of beam i for
    both to lie on one surface (the adaptive breakpoint detector of Borges and Aldon, 2004):
    the gap a surface leaves between two beams `inc` apart when seen at the grazing angle
    `break_angle_rad` from beam i - 1's range, plus n_sigma range noise. Entry 0 compares with
    the last beam (a full circle)."""
    prev = np.roll(r, 1)
    room = math.sin(break_angle_rad - inc)
    if room <= 0.0:
        return np.full(r.shape[0], np.inf)
    with np.errstate(invalid="ignore"):
        return prev * (math.sin(inc) / room) + n_sigma * sigma_r


def surface_runs(short: np.ndarray, qx: np.ndarray, qy: np.ndarray, gap_m: np.ndarray,
                 min_beams: int, circular: bool = False) -> np.ndarray:
    """(N,) bool: the `short` beams that are one of at least `min_beams` consecutive short
    beams whose return points (qx, qy) are each within `gap_m` of the previous one (entry i
    bounds the step from beam i - 1); `circular`: the last beam precedes the first."""
    n = short.shape[0]
    if n == 0 or not short.any():
        return np.zeros(n, dtype=bool)
    # a full circle is cut at a beam that is not short, where no run can cross
    start = int(np.argmin(short)) if circular and not short.all() else 0
    idx = np.roll(np.arange(n), -start)
    sh, x, y = short[idx], qx[idx], qy[idx]
    g = gap_m[idx]
    with np.errstate(invalid="ignore"):
        link = sh[1:] & sh[:-1] & (np.hypot(np.diff(x), np.diff(y)) <= g[1:])
    new = np.ones(n, dtype=bool)
    new[1:] = ~link
    run = np.cumsum(new) - 1
    length = np.bincount(run)
    out = np.zeros(n, dtype=bool)
    out[idx] = sh & (length[run] >= min_beams)
    return out


def unmapped_objects(short: np.ndarray, r: np.ndarray, cb: np.ndarray, sb: np.ndarray,
                     ox: np.ndarray | float, oy: np.ndarray | float, sigma_r: np.ndarray,
                     inc: float, p: DetectionParams) -> np.ndarray:
    """(N,) bool: the `short` beams (ranges `r`, unit directions `cb, sb` from origins `ox,
    oy`, range noise `sigma_r`, `inc` rad apart) that lie on one surface with at least
    ``p.object_min_beams`` - 1 other short beams next to them (none when that is 0)."""
    if p.object_min_beams <= 0 or not short.any():
        return np.zeros(short.shape[0], dtype=bool)
    with np.errstate(invalid="ignore"):          # inf x 0 on beams without a return
        qx = r * cb + ox
        qy = r * sb + oy
    gap = surface_gaps(r, sigma_r, abs(inc), p.n_sigma, p.object_break_angle_rad)
    return surface_runs(short, qx, qy, gap, p.object_min_beams, full_circle(r.shape[0], inc))
