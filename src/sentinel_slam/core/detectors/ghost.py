"""Ghost detection: returns that lie behind a known wall.

An opaque wall returns nothing from behind itself. A return farther along a beam than the first
wall of the reference map in that direction therefore did not come from where the scan puts it:
a mirror folded the beam and the sensor reports the folded path length (a ghost behind the
mirror, Koch et al.; slam_toolbox#198's flipped fragments), or a pane let it through to
whatever lies behind (the glass story). This is the one-sided half of the map test
(:mod:`.map_consistency`): it flags only returns *behind* their wall, beyond the same tolerance,
so an unmapped object in front of a wall (a person, a box) is map-inconsistent but not a ghost.
The mask may use either; a scene that changes favours this one.

Mirror-symmetric structure without a map (a reflected copy of the room in the scan) is not
detected here: the two tests need the map's walls.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from ...paramfields import param
from ..map_consistency import MapResult
from .base import DetectorResult, ScanContext
from .map import map_result

if TYPE_CHECKING:
    from ...params import Params

__all__ = ["GhostDetector", "GhostParams", "ghost_flags", "ghost_score"]


@dataclass(frozen=True)
class GhostParams:
    """Mirror ghosts and see-through returns: a return behind a known wall."""

    enabled: bool = param(True, source="mirror ghosts lie behind the mirror",
                          doc="run the ghost test; it needs a reference map (--map), whose walls "
                              "are known")
    mask: bool = param(True, source="no return lies behind a wall",
                       doc="the returns behind a known wall join the mask")


def ghost_flags(result: MapResult) -> np.ndarray:
    """(N,) bool: the valid returns behind their expected wall (see :class:`MapResult`)."""
    return result.behind


def ghost_score(flags: np.ndarray) -> float:
    """1 - share of the scan's beams that are ghosts (1 = none)."""
    n = flags.shape[0]
    return 1.0 - float(np.count_nonzero(flags)) / n if n else 1.0


class GhostDetector:
    """Returns behind a known wall as a detector (needs a reference map and a map pose)."""

    name = "ghost"
    parameters = GhostParams  # detection.ghost
    finding = "behind a known wall (ghosts, see-through)"  # what its flags mean, in summaries
    finding_short = "ghost"
    needs = ("map",)
    label = "ghost (behind a wall)"  # in reports
    columns = ("n_ghost",)
    column_docs: ClassVar[dict[str, str]] = {
        "ghost": "1 - share of beams returning from behind a known wall",
        "n_ghost": "returns behind a known wall (mirror ghosts, see-through; flagged)",
    }

    def __init__(self, params: Params) -> None:
        self.needs_map = True
        self.masks = bool(params.detection.ghost.mask)

    def reset(self) -> None:
        pass

    def score(self, ctx: ScanContext) -> DetectorResult:
        res = map_result(ctx)
        if isinstance(res, str):
            return DetectorResult(reason=res)
        g = ghost_flags(res)
        return DetectorResult(score=ghost_score(g), flags=g,
                              values={"n_ghost": int(np.count_nonzero(g))}, reason=res.reason)
