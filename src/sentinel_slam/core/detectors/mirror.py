"""Map-less mirror ghosts: returns behind a seen surface that match the scene mirrored about it.

A planar mirror folds a beam that meets it away from normal incidence; the LiDAR reports the
folded path length, a point behind the mirror. Near normal incidence the mirror returns the
beam itself, so over a few seconds of motion the robot has seen the mirror's line (as the
evidence grid records it: cells with returns from one narrow band of directions, whose mean
return direction is the mirror's normal). A ghost is then a beam that crosses such a cell
before its endpoint *and* whose endpoint, reflected about the line through the crossing with
that normal, lands on a surface the robot has seen directly (within `match_m`): the virtual
scene is the real one folded. Glass differs: a transmitted beam's far end, folded back, lands
in free space.

The crossing test is the evidence grid's with one return enough to mark a surface (the
symmetry check supplies the confidence a single return lacks), on the same grid: the two
detectors share one odom grid and one sampling pass per scan.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from ...paramfields import param
from .. import kernels
from ..session_map import is_session_map
from .base import DetectorResult, ScanContext
from .evidence import shared_evidence

if TYPE_CHECKING:
    from ...params import Params

__all__ = ["Mirror", "MirrorParams", "fold"]


@dataclass(frozen=True)
class MirrorParams:
    """Map-less mirror ghosts: a return behind a surface the robot has seen that matches the
    scene mirrored about that surface (off until enabled; off in the paper)."""

    enabled: bool = param(False, source="the deployment profile switches the three "
                          "map-less detectors on: through sentinel score their false alarms stay "
                          "under 1 % of valid beams on clean simulated and real buildings",
                          doc="run the mirror-symmetry detector")
    when_map: bool = param(False, source="with a reference map the map-aware detectors decide",
                           doc="also run when a reference map is set")
    mask: bool = param(True, source="a folded return draws a phantom room behind the mirror",
                        doc="its flags join the per-beam mask")
    match_m: float = param(0.10, "m", "[E] two cells: the reflected point's cell or its "
                           "neighbour (normal known to ~2 deg)", lo=0.0, lo_open=True,
                           doc="the mirrored endpoint must land this close to a seen surface")


def fold(ex: np.ndarray, ey: np.ndarray, cx: np.ndarray, cy: np.ndarray, normal: np.ndarray
         ) -> tuple[np.ndarray, np.ndarray]:
    """Reflect points (ex, ey) about the lines through (cx, cy) with normal angle `normal`."""
    nx, ny = np.cos(normal), np.sin(normal)
    d = (ex - cx) * nx + (ey - cy) * ny
    return ex - 2.0 * d * nx, ey - 2.0 * d * ny


class Mirror:
    """The mirror-symmetry ghost detector (see the module docstring).

    Per scan: `mirror` = 1 - flagged share of valid beams (NaN without an odom pose),
    `n_mirror` flagged beams."""

    name = "mirror"
    parameters = MirrorParams  # detection.mirror
    # what its flags mean, in summaries
    finding = "mirror ghosts (the scene folded about a seen surface)"
    finding_short = "mirror"
    needs = ("odom_pose",)
    columns = ("n_mirror",)
    column_docs: ClassVar[dict[str, str]] = {
        "mirror": "1 - share of valid beams matching the scene mirrored about a seen surface",
        "n_mirror": "beams flagged as mirror ghosts",
    }

    def __init__(self, params: Params) -> None:
        ev = params.detection.evidence
        self.params = params
        self.ev = ev
        self.p = params.detection.mirror
        self.masks = bool(self.p.mask)
        self._reach = max(1, math.ceil(self.p.match_m / ev.cell_m))
        self.share(None)

    def share(self, shared: dict[str, Any] | None) -> None:
        """Use the odom grid in `shared` (one per stream; None: a private one)."""
        self.odom = shared_evidence(self.params, shared)
        self.odom.want(1)

    def reset(self) -> None:
        self.odom.reset()

    def score(self, ctx: ScanContext) -> DetectorResult:
        n = ctx.n_beams
        if ctx.ref_map is not None and not self.p.when_map \
                and not is_session_map(ctx.ref_map):
            return DetectorResult(reason="map given")
        obs = self.odom.observe(ctx)
        if obs is None:
            return DetectorResult(reason="no odom pose")
        rays, cr = obs.rays, obs.crossings[1]
        g = self.odom.grid
        flags = np.zeros(n, dtype=bool)
        sel = np.flatnonzero(cr.flagged)
        k = kernels.compiled()
        if sel.size and k is not None:
            normal = g.normal(cr.first_loc[sel])
            k.odom_mirror(sel, rays.index, rays.ox, rays.oy, rays.ex, rays.ey, rays.cos_phi,
                          rays.sin_phi, cr.first_d, np.cos(normal), np.sin(normal), g.cell_m,
                          g.occ, g.origin[0], g.origin[1], g.n, self._reach, flags)
        elif sel.size:
            d = cr.first_d[sel]
            nx, ny = rays.cos_phi[sel], rays.sin_phi[sel]
            cx = rays.ox[sel] + d * nx
            cy = rays.oy[sel] + d * ny
            fx, fy = fold(rays.ex[sel], rays.ey[sel], cx, cy, g.normal(cr.first_loc[sel]))
            gx, gy = g.cells(fx, fy)
            seen = g.any_near(gx, gy, self._reach)
            # the folded point must lie in front of the line, on the laser's side
            front = (fx - cx) * nx + (fy - cy) * ny < 0
            flags[rays.index[sel[seen & front]]] = True
        nf = int(np.count_nonzero(flags))
        nv = max(int(rays.index.size), 1)
        return DetectorResult(score=1.0 - nf / nv, flags=flags, values={"n_mirror": float(nf)})
