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

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from ...paramfields import param
from .. import kernels
from ..beam_rays import Rays, beam_period_s, beam_rays
from ..odom_grid import Crossings, OdomEvidence, OdomGrid, crossings, direction_bin, near_bits
from ..odom_grid import warm as warm_odom_grid
from ..session_map import is_session_map
from .base import DetectorResult, ScanContext

if TYPE_CHECKING:
    from ...params import Params

__all__ = ["Crossings", "Evidence", "EvidenceParams", "OdomGrid", "Rays", "beam_period_s",
           "beam_rays", "crossings", "direction_bin", "near_bits"]


@dataclass(frozen=True)
class EvidenceParams:
    """Map-less glass and see-through detection: an angle-binned hit evidence grid in the odom
    frame, kept over a rolling time window (off until enabled; off in the paper)."""

    enabled: bool = param(False, source="the deployment profile switches the three "
                          "map-less detectors on: through sentinel score their false alarms stay "
                          "under 1 % of valid beams on clean simulated and real buildings",
                          doc="run the evidence-grid detector")
    when_map: bool = param(False, source="with a reference map the map-aware detectors decide",
                           doc="also run when a reference map is set")
    mask: bool = param(True, source="a beam through a surface seen from elsewhere is not to be "
                        "mapped", doc="its flags join the per-beam mask")
    cell_m: float = param(0.05, "m", "slam_toolbox's default map resolution (one cell)",
                          lo=0.0, lo_open=True, doc="grid cell size")
    size_m: float = param(24.0, "m", "[E] twice the RPLidar A2's 12 m range: bounded memory",
                          lo=1.0, doc="side of the square odom-frame window held in memory")
    window_s: float = param(10.0, "s", "[E] EKF drift ~1 cm per 10 s in simulation, well under a "
                            "cell, so older evidence is dropped before drift matters",
                            lo=0.0, lo_open=True, doc="evidence older than this is forgotten")
    direction_bins: int = param(36, "bins", "[E] 10 deg: glass returns within ~4 deg of normal "
                                "fill most of one bin, so its returns outweigh its pass-throughs "
                                "there", lo=3, hi=64, doc="viewing-direction bins per cell")
    min_hits: int = param(2, "returns", "[E] one stray return is not a surface",
                          lo=1, doc="returns from one direction bin that make a cell a surface")
    hit_share: float = param(0.3, "-", "[E] a pane measured ~0.5 in the 10 deg bins straddling "
                             "its normal (returns within ~4 deg, pass-throughs beyond); a phantom "
                             "from folds seen now and then stays lower", lo=0.0, hi=1.0,
                             doc="returns / (returns + pass-throughs) of a surface bin")
    margin_m: float = param(0.10, "m", "two cells: the endpoint's own cell and noise / drift",
                            lo=0.0, doc="crossings this close before the endpoint are ignored")
    max_range_m: float = param(8.0, "m", "[E] beyond ~8 m a 0.5 deg heading error moves a point "
                               "more than a cell", lo=0.0, lo_open=True,
                               doc="crossings beyond this range are not tested")
    free_cells: int = param(2, "cells", "[E] 10 cm: a beam grazing the wall it ends on stays "
                            "in that wall's cells", lo=0,
                            doc="free cells a flagged beam must pass behind the crossed surface")
    min_passes: int = param(3, "beams", "[E] a pane is seen through from several directions",
                            lo=1, doc="oblique pass-throughs that make a hit cell probable glass")
    extent_margin_m: float = param(0.01, "m", "[E] the range noise of the returns (RPLidar ~1 cm) "
                                   "and the odometry's drift within the window", lo=0.0,
                                   doc="a crossing beam must meet the surface's line within the "
                                   "extent of the cell's returns plus this")

SHARED_KEY = "odom_evidence"


def shared_evidence(params: Params, shared: dict[str, Any] | None) -> OdomEvidence:
    """The stream's one odom grid (created on first ask) in `shared`, or a private one."""
    if shared is None:
        return OdomEvidence.from_params(params.detection.evidence)
    return shared.setdefault(SHARED_KEY, OdomEvidence.from_params(params.detection.evidence))


class Evidence:
    """The evidence-grid see-through detector (see the module docstring).

    Per scan: `evidence` = 1 - flagged share of valid beams (1 = nothing seen through; NaN
    without an odom pose), `n_evidence` flagged beams, `n_glass_cells` probable glass cells
    crossed by this scan."""

    name = "evidence"
    parameters = EvidenceParams  # detection.evidence
    # what its flags mean, in summaries
    finding = "probable glass (beams through a surface seen from elsewhere)"
    finding_short = "glass"
    needs = ("odom_pose",)
    columns = ("n_evidence", "n_glass_cells")
    column_docs: ClassVar[dict[str, str]] = {
        "evidence": "1 - share of valid beams seen through a surface seen from elsewhere",
        "n_evidence": "beams flagged as passing through a surface (probable glass)",
        "n_glass_cells": "probable glass cells of the evidence grid this scan crosses",
    }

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

    @staticmethod
    def warm_up() -> None:
        """The odom grid's compiled kernels (the mirror detector shares the grid)."""
        warm_odom_grid()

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
            k = kernels.compiled()
            if k is not None:
                n_glass = int(k.odom_glass_count(
                    cr.flagged, cr.first_loc, g.hits, g.passes, g.n_bins,
                    np.uint64((1 << g.n_bins) - 1), int(self.p.min_hits), g.hit_share,
                    int(self.p.min_passes)))
            else:
                loc = np.unique(cr.first_loc[cr.flagged])
                n_glass = int(np.count_nonzero(
                    g.narrow(loc, self.p.min_hits)
                    & (g.oblique_passes(loc, self.p.min_hits) >= self.p.min_passes)))
        nf = int(np.count_nonzero(flags))
        nv = max(int(rays.index.size), 1)
        return DetectorResult(score=1.0 - nf / nv, flags=flags,
                              values={"n_evidence": float(nf), "n_glass_cells": float(n_glass)})
