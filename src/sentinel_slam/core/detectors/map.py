"""The map detector: beams inconsistent with the reference map at the laser's map pose.

The test itself (ray cast, pose refinement, tolerances) is :mod:`..map_consistency`; the
engine runs it once per scan for every map-based detector (`ScanContext.map_check`). This
detector flags the returns that are not where the map's walls are (a wrong return, or a return
where the map has no wall) and scores 1 - (inconsistent + missing) / beams, where missing are
the beams without a return although the map expects a measurable wall.
"""

from __future__ import annotations

import numpy as np

from ...params import Params
from ..map_consistency import MapResult
from .base import REASON_NO_MAP, DetectorResult, ScanContext, register

__all__ = ["REASON_NO_MAP", "REASON_NO_POSE", "MapDetector", "map_result"]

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


@register(lambda p: p.detection.map.enabled)
class MapDetector:
    """Map consistency as a detector (used only when a reference map is set)."""

    name = "map"
    label = "map consistency"  # in reports
    columns = ("n_map_inconsistent", "n_map_missing")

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
