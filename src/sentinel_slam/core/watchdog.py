"""Scan-timeout watchdog (USB dropout detection).

Timing rule (all stamps integer nanoseconds, in the clock that drives the engine: bag time
offline, wall clock live):

- Armed by the first scan. With L the stamp of the last scan, T = timeout_s and P the nominal
  period, ticks are due at L + T, L + T + P, L + T + 2P, ... until a scan arrives.
- A tick at t is emitted by ``advance(now)`` when ``t <= now`` (a gap of *at least* timeout_s
  is a timeout), and by a scan with stamp S when ``t < S`` (a scan arriving exactly at L + T
  prevents that tick).
- P is ``watchdog.period_s`` if > 0, else the last scan's ``scan_time`` if finite and > 0, else
  the median of the positive spacings of the last 16 scan stamps, else (a single scan seen)
  timeout_s. P is floored at 1 ms so a bogus ``scan_time`` cannot flood the output.
- A scan whose stamp is before the last one (bag loop, clock reset) is a new arm point: the
  spacing history restarts and no tick is emitted for the jump.
- The nominal period (:meth:`Watchdog.nominal_period_ns`) also sets the gate's counts when
  they are given in seconds (slow scanners, see :mod:`.gate`).
- With ``watchdog.timeout_periods`` k > 0 (slow scanners; 0 in the paper profile) T becomes
  max(timeout_s, k P) once a period is known (a fixed period, a scan_time, or two stamps), so a
  recording with one scan every 3 s is not a dropout between every pair of scans. A clock that
  jumps back does not change the sensor's rate: the last period measured before the jump
  stands in until the restarted history has two stamps.
- Ticks stop ``watchdog.max_gap_s`` after the last scan (default one hour): a scan stamped a
  day or a year ahead of the previous one is a clock jump, not a dropout, and must not turn into
  millions of verdicts. `truncated_gaps` counts the gaps cut short.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from ..params import WatchdogParams
from ..types import Scan

__all__ = ["Watchdog"]

_MIN_PERIOD_NS = 1_000_000
_HISTORY = 16


def _ns(seconds: float) -> int:
    return round(seconds * 1e9)


class Watchdog:
    """Decides when a missing scan stream produces timeout verdicts."""

    def __init__(self, params: WatchdogParams | None = None) -> None:
        p = params if params is not None else WatchdogParams()
        self.enabled = bool(p.enabled)
        self.timeout_ns = _ns(p.timeout_s)
        self.fixed_period_ns = _ns(p.period_s) if p.period_s > 0 else 0
        self.timeout_periods = float(p.timeout_periods)
        self.max_gap_ns = _ns(p.max_gap_s)
        self.truncated_gaps = 0
        self._known_period_ns = 0  # last measured period, kept across a backward jump
        self._last_scan_ns: int | None = None
        self._next_tick_ns: int | None = None
        self._scan_time_ns = 0
        self._nominal_ns = 0  # cache of nominal_period_ns(): 0 = stale, -1 = unknown
        self._stamps: deque[int] = deque(maxlen=_HISTORY)
        self._scan_time_raw: object = None  # the last scan_time, as received

    @property
    def armed(self) -> bool:
        return self._last_scan_ns is not None

    @property
    def next_tick_ns(self) -> int | None:
        """Stamp of the next tick if no scan arrives first (None if unarmed or disabled)."""
        return self._next_tick_ns if self.enabled else None

    def period_ns(self) -> int:
        """The nominal scan period used between ticks (see module docstring)."""
        if self.fixed_period_ns > 0:
            period = self.fixed_period_ns
        elif self._scan_time_ns > 0:
            period = self._scan_time_ns
        else:
            period = self._median_spacing_ns() or self.timeout_ns
        return max(period, _MIN_PERIOD_NS)

    def _median_spacing_ns(self) -> int:
        """Median positive spacing of the recent stamps, 0 if there is none."""
        if len(self._stamps) < 2:
            return 0
        spacings = np.diff(np.fromiter(self._stamps, dtype=np.int64, count=len(self._stamps)))
        spacings = spacings[spacings > 0]
        return int(np.median(spacings)) if spacings.size else 0

    def nominal_period_ns(self) -> int | None:
        """The sensor's period as far as the stream has shown it, else None: a fixed period, a
        scan_time, or two distinct stamps (after a clock jump back, the last period measured
        before it until the restarted history has two). Cached until the next scan."""
        if self._nominal_ns == 0:
            if self.fixed_period_ns > 0 or self._scan_time_ns > 0:
                self._nominal_ns = self.period_ns()
            else:
                measured = self._median_spacing_ns() or self._known_period_ns
                self._nominal_ns = max(measured, _MIN_PERIOD_NS) if measured > 0 else -1
        return self._nominal_ns if self._nominal_ns > 0 else None

    def effective_timeout_ns(self) -> int:
        """T, or max(T, timeout_periods x P) when that is set and a period is known."""
        if self.timeout_periods <= 0.0:
            return self.timeout_ns
        period = self.nominal_period_ns()
        if period is None:
            return self.timeout_ns
        return max(self.timeout_ns, round(self.timeout_periods * period))

    def due(self, until_ns: int, *, inclusive: bool) -> list[int]:
        """Stamps of the ticks due up to `until_ns`, consuming them."""
        if not self.enabled or self._next_tick_ns is None:
            return []
        ticks: list[int] = []
        t = self._next_tick_ns
        if t < until_ns or (inclusive and t == until_ns):
            period = self.period_ns()
            last = self._last_scan_ns if self._last_scan_ns is not None else t
            stop = last + self.max_gap_ns
            while (t < until_ns or (inclusive and t == until_ns)) and t <= stop:
                ticks.append(t)
                t += period
            if t > stop:
                self.truncated_gaps += 1
                self._next_tick_ns = None  # silent until the next scan re-arms
                return ticks
            self._next_tick_ns = t
        return ticks

    def on_scan(self, scan: Scan) -> None:
        """Re-arm at `scan`'s stamp (call after emitting the ticks due before it)."""
        stamp = int(scan.stamp_ns)
        if self._last_scan_ns is not None and stamp < self._last_scan_ns:
            measured = self.nominal_period_ns()
            if measured is not None:
                self._known_period_ns = measured
            self._stamps.clear()  # backwards or repeated stamp: restart the spacing history
        self._stamps.append(stamp)
        self._last_scan_ns = stamp
        st = scan.scan_time
        # a sensor's scan_time rarely changes: convert it only when it does
        if type(st) is not float or st != self._scan_time_raw:
            self._scan_time_raw = st if type(st) is float else None
            try:
                st = float(st)  # type: ignore[arg-type]
            except (TypeError, ValueError):
                st = 0.0
            self._scan_time_ns = _ns(st) if math.isfinite(st) and st > 0 else 0
        self._nominal_ns = 0
        if self.timeout_periods <= 0.0:
            self._next_tick_ns = stamp + self.timeout_ns
        else:
            self._next_tick_ns = stamp + self.effective_timeout_ns()
