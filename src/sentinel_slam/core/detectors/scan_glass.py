"""A glass pane within one scan: a square-on patch with see-through returns on both sides.

Clear glass returns a LiDAR's beam only near normal incidence and transmits it otherwise: the
beams through it return from whatever lies behind, farther than the pane along their bearing.
How far from normal the pane still returns depends on the scanner (a few degrees on
triangulation scanners, up to ~30 degrees on sensitive time-of-flight ones), so the cone is a
parameter band, not one value.

In one scan a pane is then (:mod:`.single_scan`): a *patch* of at least `min_patch_beams`
returns square-on to the laser (on the line perpendicular to their middle bearing, half of
their span within [`cone_min_rad`, `cone_max_rad`]: the incidence at which the pane stopped
returning), and beyond both of its ends at once returns farther than its line: the first
return past each end lies at least `min_depth_m` behind it (a see-through continuation, not an
opening some way off), and `min_through_beams` on each side. A wall next to a doorway has
returns beyond its line on one side only, and a wall seen square-on keeps returning past any
cone. A person, a leg or a pillar in front of a room matches that shape, which is why the pane
must also be *seen again along its line*: a single return on the line further out between two
see-through returns at least `min_depth_m` beyond it (the pane's dust or a mullion, returning
now and then at any incidence), or the frame or wall it is set in (returns on the line spanning
`frame_m` along it where the see-through stops, each within the plain tolerance across the
line). A surface that merely crosses the line does not count: its returns bunch at one point,
and run on to either side.

The see-through returns on each side, from the patch out to the farthest sighting of the pane
or its frame (at most `max_extent_m` along the line), are flagged. A free-standing pane that
nothing marks beyond its patch is not flagged at all: in one scan its extent is unknown.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from ...paramfields import param
from ..session_map import is_session_map
from .base import DetectorResult, ScanContext
from .single_scan import (
    BEYOND,
    ON,
    ScanGeometry,
    SingleScanCue,
    first_step_class,
    jumps,
    patch_lines,
    walk,
)

if TYPE_CHECKING:
    pass

__all__ = ["ScanGlass", "ScanGlassParams"]


@dataclass(frozen=True)
class ScanGlassParams:
    """Single-scan glass panes: a square-on patch of returns with see-through returns beyond
    its line on both sides (on in deployment; off in the paper)."""

    enabled: bool = param(False, source="on in the deployment profile: precise on every "
                          "simulated failure run, rare on real buildings; a first visit or a "
                          "robot standing still gives the evidence grid no motion",
                          doc="run the single-scan glass-pane detector")
    when_map: bool = param(False, source="with a reference map the map-aware detectors decide",
                           doc="also run when a reference map is set")
    mask: bool = param(True, source="a beam through a pane draws what lies behind it",
                        doc="its flags join the per-beam mask")
    cone_min_rad: float = param(0.0436, "rad", "[E] 2.5 deg: a pane returning only within less is "
                                "a point, not a patch", lo=0.0, hi=1.5,
                                doc="smallest half-span (incidence where the pane stops "
                                    "returning) of a pane's square-on patch")
    cone_max_rad: float = param(0.5236, "rad", "30 deg: glass returns on sensitive "
                                "time-of-flight scanners; a few deg on triangulation ones",
                                lo=0.0, lo_open=True, hi=1.5,
                                doc="largest half-span of a pane's square-on patch")
    min_patch_beams: int = param(3, "beams", "[E] three returns make a line", lo=2,
                                 doc="returns a square-on patch needs")
    straight_n_sigma: float = param(2.0, "-", "[E] RMS off the line of a flat surface is 1 sigma",
                                    lo=0.0, lo_open=True,
                                    doc="the patch's returns within this many sigma (RMS) of "
                                        "the line perpendicular to its middle bearing")
    min_through_beams: int = param(3, "beams", "[E] more than a stray far return",
                                   lo=1, doc="see-through returns needed beyond each end")
    max_extent_m: float = param(3.0, "m", "[E] a glass door or a partition's pane",
                                lo=0.0, lo_open=True,
                                doc="farthest a pane is followed along its line from its patch")
    frame_m: float = param(0.3, "m", "[E] a wall continuing the line; one crossing it at "
                           "more than ~20 deg keeps its returns within 5 cm of the line over "
                           "less", lo=0.0, lo_open=True,
                           doc="span along the line of consecutive returns on it that end a pane")
    min_depth_m: float = param(0.15, "m", "[E] what is seen through a pane lies some way "
                               "behind it; 3 sigma of a surface seen at grazing incidence (its "
                               "noise x3) is ~10 cm", lo=0.0,
                               doc="the first return past a candidate's end lies at least this far "
                                   "beyond its line")
    max_gap_beams: int = param(3, "beams", "[E] glass drops ~1 in 5 beams near normal",
                               lo=0, doc="beams without a return bridged within one surface")


class ScanGlass(SingleScanCue):
    """The single-scan glass-pane detector (see the module docstring).

    Per scan: `scan_glass` = 1 - flagged share of valid beams, `n_scan_glass` flagged beams,
    `scan_glass_panes` panes found."""

    name = "scan_glass"
    parameters = ScanGlassParams  # detection.scan_glass
    # what its flags mean, in summaries
    finding = "seen through a pane (one scan: a square-on patch, see-through both sides)"
    finding_short = "pane"
    columns = ("n_scan_glass", "scan_glass_panes")
    column_docs: ClassVar[dict[str, str]] = {
        "scan_glass": "1 - share of valid beams seen through a pane found in this scan",
        "n_scan_glass": "beams flagged as seen through a square-on pane of this scan",
        "scan_glass_panes": "panes found in this scan",
    }


    def score(self, ctx: ScanContext) -> DetectorResult:
        if ctx.ref_map is not None and not self.p.when_map \
                and not is_session_map(ctx.ref_map):
            return DetectorResult(reason="map given")
        # beams without a return are NaN throughout: one errstate for the whole scan
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            flags, panes = self.flags(self.geometry(ctx))
        nf = int(np.count_nonzero(flags))
        nv = max(int(np.count_nonzero(ctx.valid)), 1)
        return DetectorResult(score=1.0 - nf / nv, flags=flags,
                              values={"n_scan_glass": float(nf),
                                      "scan_glass_panes": float(panes)})

    def flags(self, g: ScanGeometry) -> tuple[np.ndarray, int]:
        p, d = self.p, self.d
        out = np.zeros(g.n, dtype=bool)
        left, right = jumps(g, p.max_gap_beams, p.min_depth_m)
        lines, patch = patch_lines(g, p.min_patch_beams, p.straight_n_sigma, p.cone_min_rad,
                                   p.cone_max_rad, only=left & right)
        if not lines.size:
            return out, 0
        first = first_step_class(g, lines, d.n_sigma, d.min_error_m, d.range_sigma_m,
                                 d.range_sigma_rel, p.max_gap_beams, p.min_depth_m)
        # both ends of the patch: see-through right away
        both = np.zeros(int(patch.max()) + 1, dtype=np.int64)
        np.add.at(both, patch, (first == BEYOND).astype(np.int64))
        keep = both[patch] == 2
        if not keep.any():
            return out, 0
        lines, patch = lines.take(keep), patch[keep]
        w = walk(g, lines, p.max_extent_m, p.frame_m, d.n_sigma, d.min_error_m,
                 d.range_sigma_m, d.range_sigma_rel)
        beyond = w.inside & (w.cls == BEYOND)
        n_steps = w.cls.shape[1]
        steps = np.arange(n_steps)[None, :]
        end = np.count_nonzero(w.inside, axis=1)
        # a sighting of the pane: a return on its line between two see-through returns
        # clearly beyond it (dust or a mullion), not a surface crossing the line (its
        # returns run on to either side, noise flipping them on and off the line)
        clear = beyond & (w.dr > p.min_depth_m)
        seen = np.zeros_like(clear)
        seen[:, 1:-1] = (w.cls[:, 1:-1] == ON) & clear[:, :-2] & clear[:, 2:]
        last_seen = np.where(seen.any(axis=1), n_steps - np.argmax(seen[:, ::-1], axis=1), 0)
        # flagged up to the frame, or up to (and including the beams before) the last sighting
        reach = np.where(w.framed, end, last_seen)
        side_ok = (np.count_nonzero(beyond, axis=1) >= p.min_through_beams) & (reach > 0)
        sides = np.zeros(int(patch.max()) + 1, dtype=np.int64)
        np.add.at(sides, patch, (np.count_nonzero(beyond, axis=1)
                                 >= p.min_through_beams).astype(np.int64))
        pane = sides[patch] == 2
        use = pane & side_ok
        hit = beyond & (steps < reach[:, None]) & use[:, None]
        out[w.beam[hit]] = True
        return out, int(np.unique(patch[use]).size)
