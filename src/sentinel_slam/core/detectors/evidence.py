"""Map-less glass detection: an angle-binned hit evidence grid in the odom frame.

Clear glass returns a range-only LiDAR's beam only near normal incidence (within a few degrees)
and transmits it otherwise. Seen from a moving robot, a pane is therefore a line of cells that
is *hit from one narrow band of viewing directions and seen through from the others*. A wall
cell is hit from every direction it is seen from and never seen through.

The grid (:mod:`..odom_grid`, shared with the mirror detector) keeps, per cell and per
viewing-direction bin, how many returns ended there and how many beams passed over a rolling
time window (`window_s`) in the odom frame.

A beam is flagged when, before its endpoint, it crosses a cell whose surface bins (at least
`min_hits` returns, at least `hit_share` of what the bin saw) lie in a narrow band away from
the beam's own direction (more than one bin apart) and none near it, and behind it passes
`free_cells` cells with no return at all: something there stops beams from elsewhere but not
this one, and the beam came out on the other side (a beam grazing the wall it ends on never
does), and it meets the line of that cell's returns within their extent (plus
`extent_margin_m`): a beam through the empty corner of a cell whose wall ends inside it, or past
a thin object's edge, did not go through a surface. Its reported far end is then behind a
see-through surface. Cells so crossed whose
returns all come from at most two adjacent bins, seen through at least `min_passes` times
from elsewhere, are *probable glass*.

The same grid carries each cell's mean return direction (the surface normal for a pane, whose
returns are all near-normal), which the mirror detector uses to fold endpoints back.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ..beam_rays import Rays, beam_period_s, beam_rays
from ..odom_grid import Crossings, OdomEvidence, OdomGrid, crossings, direction_bin, near_bits
from ..session_map import is_session_map
from .base import DetectorResult, ScanContext, register

if TYPE_CHECKING:
    from ...params import Params

__all__ = ["Crossings", "Evidence", "OdomGrid", "Rays", "beam_period_s", "beam_rays", "crossings",
           "direction_bin", "near_bits"]

SHARED_KEY = "odom_evidence"


def shared_evidence(params: Params, shared: dict[str, Any] | None) -> OdomEvidence:
    """The stream's one odom grid (created on first ask) in `shared`, or a private one."""
    if shared is None:
        return OdomEvidence.from_params(params.detection.evidence)
    return shared.setdefault(SHARED_KEY, OdomEvidence.from_params(params.detection.evidence))


@register(lambda p: p.detection.evidence.enabled)
class Evidence:
    """The evidence-grid see-through detector (see the module docstring).

    Per scan: `evidence` = 1 - flagged share of valid beams (1 = nothing seen through; NaN
    without an odom pose), `n_evidence` flagged beams, `n_glass_cells` probable glass cells
    crossed by this scan."""

    name = "evidence"
    columns = ("n_evidence", "n_glass_cells")

    def __init__(self, params: Params) -> None:
        self.params = params
        self.p = params.detection.evidence
        self.masks = bool(self.p.mask)
        self.share(None)

    def share(self, shared: dict[str, Any] | None) -> None:
        """Use the odom grid in `shared` (one per stream; None: a private one)."""
        self.odom = shared_evidence(self.params, shared)
        self.odom.want(self.p.min_hits)

    @property
    def grid(self) -> OdomGrid:
        """The odom grid, with every scored scan's evidence in it."""
        self.odom.settle()
        return self.odom.grid

    def reset(self) -> None:
        self.odom.reset()

    def score(self, ctx: ScanContext) -> DetectorResult:
        n = ctx.n_beams
        if ctx.ref_map is not None and not self.p.when_map \
                and not is_session_map(ctx.ref_map):
            return DetectorResult(reason="map given")
        seen = self.odom.observe(ctx)
        if seen is None:
            return DetectorResult(reason="no odom pose")
        rays, cr = seen.rays, seen.crossings[self.p.min_hits]
        flags = np.zeros(n, dtype=bool)
        flags[rays.index[cr.flagged]] = True
        n_glass = 0
        if np.any(cr.flagged):
            g = self.odom.grid
            loc = np.unique(cr.first_loc[cr.flagged])
            n_glass = int(np.count_nonzero(
                g.narrow(loc, self.p.min_hits)
                & (g.oblique_passes(loc, self.p.min_hits) >= self.p.min_passes)))
        nf = int(np.count_nonzero(flags))
        nv = max(int(rays.index.size), 1)
        return DetectorResult(score=1.0 - nf / nv, flags=flags,
                              values={"n_evidence": float(nf), "n_glass_cells": float(n_glass)})
