"""The live node's map topic: OccupancyGrids in, a prepared reference map out, off the scan path.

map_server publishes the map once when it activates (and again on ``load_map``); slam_toolbox
republishes it as it updates it. Every arrival replaces the map the node uses, but turning a
grid into the map detector's walls and indexes costs 0.2-0.8 s for a 30 m x 30 m floor at 5 cm
and 2-3 s for 100 m x 100 m (``benchmarks/bench_live.py --map`` measures it), far longer than a
scan period. So the node loop only hands the decoded grid to a :class:`MapInbox`, a worker thread
prepares it, and the loop picks the prepared grid up at its next scan or tick, installing it in
one cheap step. Scans keep the previous map (or none) until then.

Only the newest grid matters: one that arrives while another is being prepared supersedes
every grid still waiting, and a grid equal to the one in use (a republish without a change) is
not prepared again.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

import numpy as np

from ..core.grid_map import GridMap
from ..errors import InputError
from ..ros.maps import is_map_topic, load_map_file

__all__ = ["MapInbox", "resolve_map", "same_grid"]

def resolve_map(spec: str | None) -> tuple[GridMap | None, str | None]:
    """A `--map` value -> (the map file's grid, None) or (None, the OccupancyGrid topic);
    (None, None) without one. A bad map file raises MapError (one line, exit 2)."""
    if not spec:
        return None, None
    if is_map_topic(spec):
        return None, spec
    if spec.strip() in ("", "/"):
        raise InputError(f"--map {spec!r}: neither a map file nor a topic name")
    return load_map_file(spec), None


def same_grid(a: GridMap | None, b: GridMap | None) -> bool:
    """Whether two grids describe the same map (cells, resolution, origin, frame)."""
    if a is None or b is None:
        return a is b
    return (a.frame == b.frame and a.resolution_m == b.resolution_m
            and tuple(a.origin) == tuple(b.origin) and a.data.shape == b.data.shape
            and np.array_equal(a.data, b.data))


class MapInbox:
    """Prepares offered grids on a worker thread (see the module docstring).

    Args:
        prepare: the expensive step, run on the worker (the grid caches what it computes).
        background: False prepares in :meth:`offer` itself (deterministic tests).
    """

    def __init__(self, prepare: Callable[[GridMap], object], background: bool = True) -> None:
        self.prepare = prepare
        self.background = background
        self._lock = threading.Lock()
        self._idle = threading.Condition(self._lock)
        self._pending: GridMap | None = None
        self._ready: GridMap | None = None
        self._last_offered: GridMap | None = None
        self._busy = False
        self.offered = self.unchanged = self.superseded = self.failed = 0
        self.last_error = ""

    def offer(self, grid: GridMap) -> bool:
        """Queue `grid` for preparation; False when it equals the last grid offered."""
        with self._lock:
            if same_grid(grid, self._last_offered):
                self.unchanged += 1
                return False
            self._last_offered = grid
            self.offered += 1
            if self._pending is not None:
                self.superseded += 1
            self._pending = grid
            start = not self._busy
            self._busy = True
        if not start:
            return True  # the running worker takes it next
        if self.background:
            threading.Thread(target=self._work, name="sentinel-map", daemon=True).start()
        else:
            self._work()
        return True

    def _work(self) -> None:
        while True:
            with self._lock:
                grid, self._pending = self._pending, None
                if grid is None:
                    self._busy = False
                    self._idle.notify_all()
                    return
            try:
                self.prepare(grid)
            except Exception as exc:  # a grid the detector cannot use: reported, not fatal
                with self._lock:
                    self.failed += 1
                    self.last_error = f"{type(exc).__name__}: {exc}"
                continue
            with self._lock:
                if self._ready is not None:
                    self.superseded += 1
                self._ready = grid

    def take(self) -> GridMap | None:
        """The newest prepared grid not taken yet, else None (cheap: call per scan)."""
        if self._ready is None:  # unlocked fast path: a stale read only delays by one call
            return None
        with self._lock:
            grid, self._ready = self._ready, None
        return grid

    def wait_idle(self, timeout_s: float) -> bool:
        """Block until nothing is waiting or being prepared (tests, benchmarks)."""
        with self._lock:
            return self._idle.wait_for(lambda: not self._busy, timeout_s)
