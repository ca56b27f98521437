"""Fusion of R_geo and R_cross, and the causal pairing / zero-order hold of R_cross.

``R = beta * R_geo + (1 - beta) * R_cross`` (beta = 0.69, the paper's eq. 5; its corridor table
and limitations paragraph imply 0.5). In LiDAR-only mode R = R_geo exactly.

Causal pairing rule (a live node cannot wait for future frames):

- R_cross is computed when a depth frame is fed, at most `cross_modal.rate_hz` times a second:
  a frame is used if at least 1/rate_hz (less 1 ms, to absorb integer-ns stamp rounding and
  driver jitter) has elapsed since the stamp of the last used frame; a frame stamped before the
  last used one (bag loop, clock reset) is used and restarts the schedule.
- It is paired with the nearest *already fed* scan (of the last 32) whose stamp is within
  `sync_tolerance_s` of the frame's; with none, the frame is not used (and does not consume the
  rate slot). A scan stamped before the previous one (clock jump) empties that buffer.
- The result is held with the depth frame's stamp. A scan uses the held value if
  ``|scan stamp - held stamp| <= stale_s``; else R_cross = 0 (reason "stale cross"); before any
  R_cross, 0 (reason "no depth yet").
"""

from __future__ import annotations

from collections import deque
from typing import NamedTuple

import numpy as np

from ..types import Scan

__all__ = ["CrossHold", "HeldCross", "RateLimiter", "ScanBuffer", "fuse"]

REASON_NO_DEPTH = "no depth yet"
REASON_STALE = "stale cross"

_RATE_SLACK_NS = 1_000_000
_BUFFER = 32


def fuse(r_geo: float, r_cross: float, beta: float) -> float:
    """R = beta R_geo + (1 - beta) R_cross (never above 1 by rounding)."""
    return min(beta * r_geo + (1.0 - beta) * r_cross, 1.0)


class HeldCross(NamedTuple):
    """An R_cross value with the stamp of the depth frame it came from."""

    r_cross: float
    n_compare: int
    n_agree: int
    stamp_ns: int
    reason: str = ""


class CrossHold:
    """Zero-order hold of the latest R_cross with staleness."""

    def __init__(self, stale_s: float) -> None:
        self.stale_ns = round(stale_s * 1e9)
        self.held: HeldCross | None = None

    def update(self, value: HeldCross) -> None:
        self.held = value

    def lookup(self, stamp_ns: int) -> tuple[float, int, int, str]:
        """(r_cross, n_compare, n_agree, reason) to use for a scan stamped `stamp_ns`."""
        h = self.held
        if h is None:
            return 0.0, 0, 0, REASON_NO_DEPTH
        if abs(stamp_ns - h.stamp_ns) > self.stale_ns:
            return 0.0, 0, 0, REASON_STALE
        return h.r_cross, h.n_compare, h.n_agree, h.reason


class RateLimiter:
    """Admits at most `rate_hz` events per second of stamp time (see module docstring)."""

    def __init__(self, rate_hz: float) -> None:
        self.period_ns = round(1e9 / rate_hz)
        self.min_gap_ns = self.period_ns - _RATE_SLACK_NS  # what `ready` needs since the last
        self.last_ns: int | None = None

    def ready(self, stamp_ns: int) -> bool:
        if self.last_ns is None:
            return True
        elapsed = stamp_ns - self.last_ns
        return elapsed < 0 or elapsed >= self.min_gap_ns

    def mark(self, stamp_ns: int) -> None:
        self.last_ns = stamp_ns


class ScanBuffer:
    """The last few scans with their valid masks, for pairing depth frames."""

    def __init__(self, tolerance_s: float, size: int = _BUFFER) -> None:
        self.tolerance_ns = round(tolerance_s * 1e9)
        self._items: deque[tuple[int, Scan, np.ndarray, str]] = deque(maxlen=size)

    def push(self, scan: Scan, valid: np.ndarray, problem: str) -> None:
        stamp = int(scan.stamp_ns)
        if self._items and stamp < self._items[-1][0]:
            self._items.clear()  # the clock jumped back: pre-jump scans pair with nothing
        self._items.append((stamp, scan, valid, problem))

    def clear(self) -> None:
        self._items.clear()

    def nearest(self, stamp_ns: int) -> tuple[Scan, np.ndarray, str] | None:
        """The buffered scan nearest to `stamp_ns` within tolerance (latest wins a tie)."""
        best = None
        best_dt = self.tolerance_ns + 1
        oldest = stamp_ns - self.tolerance_ns
        for s, scan, valid, problem in reversed(self._items):  # newest first, stamps ascending
            if s < oldest:
                break
            dt = abs(s - stamp_ns)
            if dt < best_dt:
                best, best_dt = (scan, valid, problem), dt
        return best
