"""Material-aware ray tracing in the plane: sample what each ray does at each surface it meets.

Shared by the LiDAR (one trace per beam) and the depth camera (one trace per column patch). A ray
continues through transmitting surfaces and folds at specular ones, up to `bounce_limit` extra
interactions; the reported range is the path length travelled to the returning surface (so a ghost
behind a mirror sits at the folded path length, and glass reports what lies behind it).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .geometry import cast_nearest, incidence, reflect
from .materials import OUTCOME_EVENTS, BandOptics, BeamEvent

__all__ = ["TraceResult", "trace_rays"]

_DIFFUSE, _TRANSMIT, _SPECULAR, _SCATTER, _DROP = range(5)


@dataclass(frozen=True, eq=False)
class TraceResult:
    """Per ray: what was measured and why.

    `path_m`: reported distance (inf = no return). `first_event` (BeamEvent) and `first_surface`
    (segment index, -1 none) describe the first surface met; `true_m` is the distance to it (the
    range a perfectly opaque world would give). `last_surface` / `last_theta` belong to the
    surface that produced the return (for noise); `folded` tells whether the path folded.
    `folds`: number of specular folds; `hit_x/hit_y` the end point of the last straight leg
    (the point that actually returned, for scatter/ghost bookkeeping).
    """

    path_m: np.ndarray
    first_event: np.ndarray
    first_surface: np.ndarray
    true_m: np.ndarray
    last_surface: np.ndarray
    last_theta: np.ndarray
    folds: np.ndarray
    scattered: np.ndarray


def trace_rays(
    ox: np.ndarray, oy: np.ndarray, dx: np.ndarray, dy: np.ndarray,
    segs: np.ndarray, normals: np.ndarray, optics: Sequence[BandOptics],
    rng: np.random.Generator, max_path_m: float, bounce_limit: int = 4,
    groups: np.ndarray | None = None,
) -> TraceResult:
    """Trace unit-direction rays through a world of segments with per-segment `optics`.

    `groups` (N,) optional non-negative ints: rays of one group share their random draw at each
    interaction (spatially coherent outcomes, e.g. a depth-camera patch of columns).
    """
    n = ox.shape[0]
    path = np.full(n, np.inf)
    first_event = np.full(n, BeamEvent.NO_HIT, dtype=np.int8)
    first_surface = np.full(n, -1, dtype=np.int16)
    true_m = np.full(n, np.inf)
    last_surface = np.full(n, -1, dtype=np.int16)
    last_theta = np.zeros(n)
    folds = np.zeros(n, dtype=np.int8)
    scattered = np.zeros(n, dtype=bool)

    alive = np.arange(n)
    cx, cy, cdx, cdy = ox.astype(np.float64), oy.astype(np.float64), dx.copy(), dy.copy()
    travelled = np.zeros(n)
    exclude = np.full(n, -1, dtype=np.intp)
    seg_optics = list(optics)
    opt_ids = np.array([id(o) for o in seg_optics])
    uniq = {id(o): o for o in seg_optics}
    scat_lo = np.array([o.scatter_range[0] for o in seg_optics] or [0.0])
    scat_hi = np.array([o.scatter_range[1] for o in seg_optics] or [1.0])

    for bounce in range(bounce_limit + 1):
        if alive.size == 0:
            break
        t, idx = cast_nearest(cx, cy, cdx, cdy, segs, exclude)
        total = travelled + t
        if bounce == 0:
            true_m[:] = t
        hit = np.isfinite(t) & (total <= max_path_m)
        if bounce == 0:
            first_surface[alive[hit]] = idx[hit]
        # Rays that meet nothing (within range) end without a return.
        keep = np.flatnonzero(hit)
        if keep.size == 0:
            break
        alive, cx, cy, cdx, cdy = alive[keep], cx[keep], cy[keep], cdx[keep], cdy[keep]
        t, idx, total = t[keep], idx[keep], total[keep]
        theta = incidence(cdx, cdy, normals, idx)
        if groups is None:
            u = rng.random(alive.size)
        else:
            u = rng.random(int(groups.max()) + 1)[groups[alive]]
        outcome = np.empty(alive.size, dtype=np.int8)
        ids = opt_ids[idx]
        for oid, opt in uniq.items():
            m = ids == oid
            if m.any():
                outcome[m] = opt.sample(theta[m], total[m], u[m])
        if bounce == 0:
            first_event[alive] = OUTCOME_EVENTS[outcome]

        ret = outcome == _DIFFUSE
        sc = outcome == _SCATTER
        if sc.any():
            # Spurious range along the path, as a fraction of the distance to this surface.
            lo, hi = scat_lo[idx[sc]], scat_hi[idx[sc]]
            frac = lo + (hi - lo) * rng.random(int(sc.sum()))
            path[alive[sc]] = total[sc] * frac
            scattered[alive[sc]] = True
            last_surface[alive[sc]] = idx[sc]
            last_theta[alive[sc]] = theta[sc]
        path[alive[ret]] = total[ret]
        last_surface[alive[ret]] = idx[ret]
        last_theta[alive[ret]] = theta[ret]

        go = (outcome == _TRANSMIT) | (outcome == _SPECULAR)
        if not go.any():
            break
        sp = outcome[go] == _SPECULAR
        alive, idx_go, t_go = alive[go], idx[go], t[go]
        cx = cx[go] + cdx[go] * t_go
        cy = cy[go] + cdy[go] * t_go
        cdx, cdy = cdx[go], cdy[go]
        if sp.any():
            rx, ry = reflect(cdx[sp], cdy[sp], normals, idx_go[sp])
            cdx[sp], cdy[sp] = rx, ry
            folds[alive[sp]] += 1
        travelled = total[go]
        exclude = idx_go.astype(np.intp)
    return TraceResult(path, first_event, first_surface, true_m, last_surface, last_theta, folds,
                       scattered)
