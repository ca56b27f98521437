"""The map detector: beams inconsistent with the reference map at the laser's map pose.

The test itself (ray cast, pose refinement, tolerances) is :mod:`..map_consistency`; the
engine runs it once per scan for every map-based detector (`ScanContext.map_check`). This
detector flags the returns that are not where the map's walls are (a wrong return, or a return
where the map has no wall) and scores 1 - (inconsistent + missing) / beams, where missing are
the beams without a return although the map expects a measurable wall.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from ...paramfields import param
from ..map_consistency import MapResult
from .base import REASON_NO_MAP, DetectorResult, ScanContext

if TYPE_CHECKING:
    from ...params import Params

__all__ = ["REASON_NO_MAP", "REASON_NO_POSE", "MapConsistencyParams", "MapDetector", "map_result"]


@dataclass(frozen=True)
class MapConsistencyParams:
    """Measured vs expected ranges in a reference map at the pose estimate."""

    enabled: bool = param(True, source="a mapped building",
                          doc="run the map test; it needs a reference map (--map) and a map pose")
    mask: bool = param(True, source="a known building",
                       doc="the beams inconsistent with the map join the mask")
    pose_sigma_xy_m: float = param(0.02, "m", "estimate: localisation in a mapped room (AMCL / "
                                   "slam_toolbox localisation: 1-3 cm)", lo=0.0, lo_open=True,
                                   doc="pose-estimate uncertainty: prior of the refinement")
    pose_sigma_yaw_rad: float = param(0.0175, "rad", "estimate: 1 deg, as above", lo=0.0,
                                      lo_open=True)
    map_sigma_m: float = param(0.01, "m", "estimate: what the pose refinement leaves (an "
                               "occupancy grid's half-cell placement is added on top)", lo=0.0,
                               doc="added to the range noise in the residual tolerance")
    refine: bool = param(True, source="localisers leave cm-level pose error",
                         doc="refine the pose on the map (robust point-to-line Gauss-Newton, "
                             "warm-started from the previous scan's correction)")
    max_iterations: int = param(3, "-", "converges in 2-3 steps from a close pose", lo=1,
                                doc="Gauss-Newton steps per scan (stops early when converged)")
    neighbourhood_beams: int = param(2, "beams", "residual yaw and occlusion edges",
                                     lo=0, doc="a beam may match the map surface of a neighbour "
                                               "within this many beams")
    pose_stale_s: float = param(0.5, "s", "5 scan periods at 10 Hz", lo=0.0, lo_open=True,
                                doc="no map scores when the latest pose is older than this")
    beam_divergence_rad: float = param(0.015, "rad", "SICK LMS1xx / NAV245 manuals: spot "
                                       "diameter = range x 0.015 rad + 8 mm (the widest beam of "
                                       "the scanners measured; a narrower one only loosens the "
                                       "test)", lo=0.0,
                                       doc="full beam width: a return may come from anywhere in "
                                           "its footprint, half of it either side of the beam")

REASON_NO_POSE = "no pose"


def map_result(ctx: ScanContext) -> MapResult | str:
    """The scan's map test, or why there is none ("no map", "no pose")."""
    if ctx.ref_map is None:
        return REASON_NO_MAP
    if ctx.laser_in_map is None:
        return REASON_NO_POSE
    if ctx.map_check is None:
        return REASON_NO_MAP  # a map type the engine has no test for
    return ctx.map_check()


class MapDetector:
    """Map consistency as a detector (used only when a reference map is set)."""

    name = "map"
    parameters = MapConsistencyParams  # detection.map
    finding = "off the map"  # what its flags mean, in summaries
    finding_short = "off-map"
    needs = ("map",)
    label = "map consistency"  # in reports
    columns = ("n_map_inconsistent", "n_map_missing")
    column_docs: ClassVar[dict[str, str]] = {
        "map": "1 - share of valid beams inconsistent with the reference map",
        "n_map_inconsistent": "valid beams far from the map's expected range (flagged)",
        "n_map_missing": "beams without a return where the map expects a wall",
    }

    def __init__(self, params: Params) -> None:
        self.needs_map = True
        self.masks = bool(params.detection.map.mask)

    def reset(self) -> None:
        pass

    def score(self, ctx: ScanContext) -> DetectorResult:
        res = map_result(ctx)
        if isinstance(res, str):
            return DetectorResult(reason=res)
        n_inc = int(np.count_nonzero(res.inconsistent))
        n_mis = int(np.count_nonzero(res.missing))
        return DetectorResult(
            score=1.0 - (n_inc + n_mis) / ctx.n_beams, flags=res.inconsistent,
            values={"n_map_inconsistent": n_inc, "n_map_missing": n_mis}, reason=res.reason,
            detail=res,
        )
