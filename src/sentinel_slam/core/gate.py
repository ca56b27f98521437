"""The adapter in front of SLAM: a hysteresis gate on R and the ranges it publishes.

State machine, one step per frame (scan or watchdog tick), thresholds p = pass_above,
q = reject_below, counts a = reject_after, b = restore_after:

- not in REJECT: R > p -> PASS; q <= R <= p -> DEGRADED; R < q -> DEGRADED, except that the
  a-th consecutive frame with R < q enters REJECT. Any frame with R >= q resets that count.
- in REJECT: stay until the b-th consecutive frame with R > p, which is PASS; any frame with
  R <= p resets that count (and the low count restarts from zero on leaving).

Counts in seconds (off in the paper profile): the paper's 5 / 10 frames are 0.5 s /
1.0 s at its 10 Hz LiDAR. With ``gate.reject_after_s`` (``restore_after_s``) > 0 the count is
max(``gate.min_frames``, the smallest n with n P >= 0.99 x the time), P the nominal scan period
the watchdog knows (:meth:`Gate.set_period_ns`, before each step). That is the paper's 5 / 10 at
10 Hz (the 1 % absorbs a measured period a hair under 100 ms), and a 3 s recording is not held in
REJECT for 30 s after a dropout. Until a period is known the frame counts apply.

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
from .kernels import compiled

# native-endian floats go to the compiled kernel; anything else to numpy
_KERNEL_DTYPES = (np.dtype(np.float32), np.dtype(np.float64))

__all__ = ["Gate", "adapt_ranges", "frames_for", "masked_ranges"]


def _ns(seconds: float) -> int:
    return round(seconds * 1e9)


def frames_for(seconds_ns: int, period_ns: int, floor: int) -> int:
    """Frames of `period_ns` that span `seconds_ns` within 1 % (integer arithmetic, so a 10 Hz
    period gives exactly the paper's counts), at least `floor`."""
    if period_ns <= 0:
        raise ValueError("period must be positive")
    return max(floor, -(-(seconds_ns * 99) // (period_ns * 100)))


class Gate:
    """Hysteresis state machine; `step(r)` returns the state for that frame.

    `reject_after` / `restore_after` are the counts in force (frames); with counts in seconds
    they follow :meth:`set_period_ns`.
    """

    __slots__ = ("_frames", "_high", "_low", "_period_ns", "_reject_ns", "_restore_ns",
                 "min_frames", "pass_above", "reject_after", "reject_below", "restore_after",
                 "state")

    def __init__(self, params: GateParams | None = None) -> None:
        p = params if params is not None else GateParams()
        self.pass_above = float(p.pass_above)
        self.reject_below = float(p.reject_below)
        self._frames = (int(p.reject_after), int(p.restore_after))
        self._reject_ns = _ns(p.reject_after_s)
        self._restore_ns = _ns(p.restore_after_s)
        self.min_frames = int(p.min_frames)
        self._period_ns: int | None = None
        self.reject_after, self.restore_after = self._frames
        self.state = GateState.PASS
        self._low = 0   # consecutive frames with R < reject_below (outside REJECT)
        self._high = 0  # consecutive frames with R > pass_above (inside REJECT)

    @property
    def timed(self) -> bool:
        """True when a count is given in seconds (then it needs the scan period)."""
        return self._reject_ns > 0 or self._restore_ns > 0

    def set_period_ns(self, period_ns: int | None) -> None:
        """The nominal scan period from now on (None = unknown: the frame counts apply).
        A no-op unless a count is given in seconds."""
        if period_ns == self._period_ns or not self.timed:
            return
        self._period_ns = period_ns
        reject, restore = self._frames
        if period_ns is not None and period_ns > 0:
            if self._reject_ns > 0:
                reject = frames_for(self._reject_ns, period_ns, self.min_frames)
            if self._restore_ns > 0:
                restore = frames_for(self._restore_ns, period_ns, self.min_frames)
        self.reject_after, self.restore_after = reject, restore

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
        kern = compiled()
        if (kern is not None and params.noise_sigma > 0.0 and ranges.ndim == 1
                and ranges.dtype in _KERNEL_DTYPES and valid.dtype == np.bool_
                and valid.shape == ranges.shape):
            n_valid = int(np.count_nonzero(valid))
            if n_valid:
                # the same draws and the same float32 rounding, in one pass
                noise = rng.normal(0.0, params.noise_sigma, size=n_valid)
                return kern.degrade(ranges, valid, noise)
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


def masked_ranges(ranges: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
    """`ranges` with the masked beams set to +inf; every other value bit-identical (the input
    itself when nothing is masked)."""
    if mask is None or not mask.any():
        return ranges
    out = np.array(ranges, copy=True)
    out[mask] = np.inf
    return out
