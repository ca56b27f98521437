"""The adapter in front of SLAM: a hysteresis gate on R and the ranges it publishes (SPEC 2.4).

State machine, one step per frame (scan or watchdog tick), thresholds p = pass_above,
q = reject_below, counts a = reject_after, b = restore_after:

- not in REJECT: R > p -> PASS; q <= R <= p -> DEGRADED; R < q -> DEGRADED, except that the
  a-th consecutive frame with R < q enters REJECT. Any frame with R >= q resets that count.
- in REJECT: stay until the b-th consecutive frame with R > p, which is PASS; any frame with
  R <= p resets that count (and the low count restarts from zero on leaving).

Outputs: PASS publishes the input ranges themselves (bit-identical, NaN payloads included);
DEGRADED a float32 copy with N(0, noise_sigma^2) added to the valid beams only (noise drawn
from the caller's seeded Generator, one value per valid beam, so runs are reproducible; the
noisy value is not clipped); REJECT every range +inf (or NaN) with the beam count unchanged, or
nothing for ``reject_output: drop``.
"""

from __future__ import annotations

import math

import numpy as np

from ..params import GateParams
from ..types import GateState

__all__ = ["Gate", "adapt_ranges"]


class Gate:
    """Hysteresis state machine; `step(r)` returns the state for that frame."""

    __slots__ = ("_high", "_low", "pass_above", "reject_after", "reject_below", "restore_after",
                 "state")

    def __init__(self, params: GateParams | None = None) -> None:
        p = params if params is not None else GateParams()
        self.pass_above = float(p.pass_above)
        self.reject_below = float(p.reject_below)
        self.reject_after = int(p.reject_after)
        self.restore_after = int(p.restore_after)
        self.state = GateState.PASS
        self._low = 0   # consecutive frames with R < reject_below (outside REJECT)
        self._high = 0  # consecutive frames with R > pass_above (inside REJECT)

    def reset(self) -> None:
        self.state = GateState.PASS
        self._low = 0
        self._high = 0

    def step(self, r: float) -> GateState:
        """Advance by one frame with reliability `r` (a non-finite r counts as 0)."""
        if not math.isfinite(r):
            r = 0.0
        if self.state is GateState.REJECT:
            if r > self.pass_above:
                self._high += 1
                if self._high >= self.restore_after:
                    self.state = GateState.PASS
                    self._high = 0
                    self._low = 0
            else:
                self._high = 0
            return self.state
        if r < self.reject_below:
            self._low += 1
            if self._low >= self.reject_after:
                self.state = GateState.REJECT
                self._low = 0
                self._high = 0
            else:
                self.state = GateState.DEGRADED
        else:
            self._low = 0
            self.state = GateState.PASS if r > self.pass_above else GateState.DEGRADED
        return self.state


def adapt_ranges(
    state: GateState,
    ranges: np.ndarray,
    valid: np.ndarray,
    params: GateParams,
    rng: np.random.Generator,
) -> np.ndarray | None:
    """The ranges to publish on /scan_adapted for `state` (None = publish nothing).

    `valid` is the geometric valid mask of `ranges` (all False for a malformed scan, which
    therefore gets no noise). The generator is consumed only in DEGRADED.
    """
    if state is GateState.PASS:
        return ranges
    if state is GateState.DEGRADED:
        # float64 input beyond the float32 range becomes +-inf in the float32 output.
        with np.errstate(over="ignore"):
            out = np.array(ranges, dtype=np.float32, copy=True)
            n_valid = int(np.count_nonzero(valid))
            if n_valid and params.noise_sigma > 0.0:
                noise = rng.normal(0.0, params.noise_sigma, size=n_valid)
                out[valid] = ranges[valid].astype(np.float64) + noise
        return out
    if params.reject_output == "drop":
        return None
    fill = np.nan if params.reject_output == "nan" else np.inf
    return np.full(ranges.shape, fill, dtype=np.float32)
