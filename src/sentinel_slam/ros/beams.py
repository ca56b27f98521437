"""`/sentinel/beams`: one LaserScan per scored scan whose intensities are per-beam reliability.

Same header, geometry and ranges as the input scan; intensity 1 for a trusted beam, 0 for a
beam without a valid return, a beam a detector masked, or every beam of a scan the gate
rejects. Foxglove and RViz colour a LaserScan by its intensities, so the masked beams show.
"""

from __future__ import annotations

import numpy as np

from ..core.geometric import effective_limits
from ..params import Params
from ..types import GateState, Verdict, VerdictKind
from .messages import scan_to_msg

__all__ = ["BEAMS_TOPIC", "beam_reliability", "beams_msg"]

BEAMS_TOPIC = "/sentinel/beams"


def beam_reliability(v: Verdict, params: Params) -> np.ndarray | None:
    """(N,) float32 in [0, 1] for a scan verdict (None for a watchdog tick or a scan whose
    ranges cannot be interpreted)."""
    scan = v.scan
    if v.kind is not VerdictKind.SCAN or scan is None or scan.ranges.ndim != 1:
        return None
    if scan.ranges.dtype.kind not in "fiu":
        return None
    lo, hi = effective_limits(scan, params.geometric)
    r = scan.ranges
    with np.errstate(invalid="ignore"):
        rel = ((r > lo) & (r < hi)).astype(np.float32)
    if v.mask is not None and v.mask.shape == r.shape:
        rel[v.mask] = 0.0
    if v.gate is GateState.REJECT:
        rel[:] = 0.0
    return rel


def beams_msg(v: Verdict, params: Params):
    """The /sentinel/beams LaserScan of a scan verdict, or None."""
    rel = beam_reliability(v, params)
    if rel is None:
        return None
    assert v.scan is not None
    msg = scan_to_msg(v.scan)
    msg.intensities = rel
    return msg
