"""Progress of a long command on stderr, for a person at a terminal and for a log alike.

On a terminal: a tqdm bar (after a short delay, so quick runs print nothing). Otherwise (a
log file, CI, cron, a pipe): one plain line every `LOG_EVERY_S` seconds with the count, the
share, the rate and the ETA, and one at the end, so a redirected run is never silent for
minutes::

    sentinel experiment: runs 12/50 (24%), 0.4 run/s, ETA 1:35

``progress(total, desc, unit, enabled)``: `enabled` None = the default (bar on a terminal after
2 s, lines in a log), False = nothing, True = at once (bar or lines).
"""

from __future__ import annotations

import sys
import time
from typing import Any, TextIO

__all__ = ["LOG_EVERY_S", "LogProgress", "NoProgress", "format_eta", "progress"]

# A log line this often: frequent enough to see a run is alive, rare enough to stay readable.
LOG_EVERY_S = 5.0
# A terminal bar appears only for a run longer than this (quick commands print nothing).
BAR_DELAY_S = 2.0


class NoProgress:
    """Nothing shown (tqdm builds a multiprocessing lock even when disabled)."""

    def update(self, n: int = 1) -> None:
        pass

    def close(self) -> None:
        pass

    def __enter__(self) -> NoProgress:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def format_eta(seconds: float) -> str:
    """'1:35' or '2:03:10'; '?' when unknown."""
    if not (seconds >= 0.0) or seconds == float("inf"):
        return "?"
    s = round(seconds)
    h, rem = divmod(s, 3600)
    m, sec = divmod(rem, 60)
    return f"{h}:{m:02d}:{sec:02d}" if h else f"{m}:{sec:02d}"


class LogProgress:
    """Plain lines for a log: at most one per `every_s`, and one at the end."""

    def __init__(self, total: int, desc: str, unit: str, *, prefix: str = "sentinel",
                 every_s: float = LOG_EVERY_S, stream: TextIO | None = None,
                 clock: Any = time.monotonic, first_after_s: float = 0.0) -> None:
        self.total = int(total)
        self.desc, self.unit, self.prefix = desc, unit, prefix
        self.every_s = every_s
        self.stream = stream if stream is not None else sys.stderr
        self.clock = clock
        self.t0 = clock()
        # the first line waits as long as a terminal bar would (quick runs print nothing)
        self.last = self.t0 - every_s + first_after_s
        self.n = 0
        self.printed = 0
        self.closed = False

    def line(self) -> str:
        elapsed = max(self.clock() - self.t0, 1e-9)
        rate = self.n / elapsed
        share = f" ({100.0 * self.n / self.total:.0f}%)" if self.total else ""
        eta = format_eta((self.total - self.n) / rate) if rate > 0 and self.total else "?"
        return (f"{self.prefix}: {self.desc} {self.n:,}/{self.total:,}{share}, "
                f"{rate:,.1f} {self.unit}/s, ETA {eta}")

    def update(self, n: int = 1) -> None:
        self.n += n
        now = self.clock()
        if now - self.last >= self.every_s:
            self.last = now
            self._write(self.line())

    def _write(self, text: str) -> None:
        print(text, file=self.stream, flush=True)
        self.printed += 1

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        if self.printed:  # the end, when the run was long enough to report at all
            elapsed = self.clock() - self.t0
            self._write(f"{self.prefix}: {self.desc} {self.n:,}/{self.total:,} done in "
                        f"{format_eta(elapsed)}")

    def __enter__(self) -> LogProgress:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def progress(total: int, desc: str, unit: str = "it", enabled: bool | None = None, *,
             prefix: str = "sentinel", unit_scale: bool = False) -> Any:
    """A progress reporter with ``update(n)`` and ``close()`` (also a context manager)."""
    if enabled is False:
        return NoProgress()
    tty = bool(getattr(sys.stderr, "isatty", lambda: False)())
    delay = BAR_DELAY_S if enabled is None else 0.0
    if not tty:
        return LogProgress(total, desc, unit, prefix=prefix, first_after_s=delay)
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit=unit, unit_scale=unit_scale, file=sys.stderr,
                delay=delay, leave=False, dynamic_ncols=True)
