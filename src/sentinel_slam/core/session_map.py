"""The robot's own reflection-aware map, kept over a whole session in bounded memory.

Without a reference map the map detector has nothing to test a scan against, and a robot's
second pass through a room is as exposed as its first. The session's own scans are that map:
fed each scan's valid beams in the odometry frame (deskewed, as the map-less detectors see
them), a :class:`SessionMap` keeps the evidence ``sentinel map`` classifies (per cell and
viewing direction, returns and pass-throughs: :class:`~.reflection_grid.ReflectionGrid`) and
re-classifies it (:func:`~.reflections.classify`) at most every `refresh_s`. A snapshot gives

- an occupancy grid in the odometry frame (walls and specular surfaces such as a glass pane or a
  mirror's face occupied; unknown where not seen well enough) for the map detector, and
- the reflections grid: 100 where a specular surface was found, 0 seen and not specular, -1 not
  seen (what ``/sentinel/reflections`` carries).

A snapshot holds only scans fed before it was made, and the caller scores a scan before feeding
it, so no scan is ever tested against evidence that includes itself.

What bounds it (each a parameter, see ``session_map`` in the parameter reference):

- **Keyframes by travel.** A cell's per-direction evidence changes when the laser moves, not when
  it turns in place (a 360-degree scan from the same point sees every cell from the same
  direction). A scan is added when the laser has moved `keyframe_m` since the last one added; a
  robot standing still adds nothing and costs nothing. Every `beam_stride`-th valid beam is used.
- **Reach by drift.** The odometry frame drifts with the distance travelled; evidence recorded
  `max_travel_m` of travel ago may sit `drift x max_travel_m` from where the robot now sees
  the same wall. A tile older than that (by the odometer at its creation) is forgotten and
  starts again.
- **Memory.** Tiles farther than `radius_m` from the laser are dropped, and beyond `max_mb`
  the farthest go first.
- **Seen well enough.** A cell counts as known once `min_seen` beams saw it (returned from it
  or crossed it); a wall needs returns from `min_hit_scans` scans; the share of returns is the
  ``sentinel map`` occupancy rule.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from .beam_rays import Rays
from .grid_map import GridMap
from .tile_lines import refit_lines, tiles_to_refit

__all__ = ["REFLECTION_FREE", "REFLECTION_SPECULAR", "REFLECTION_UNKNOWN", "SessionMap",
           "SessionSnapshot", "is_session_map", "reflections_data"]

REFLECTION_SPECULAR = 100
REFLECTION_FREE = 0
REFLECTION_UNKNOWN = -1
_SPECULAR_CLASSES = ("glass", "mirror", "other_specular")


def is_session_map(ref_map) -> bool:
    """Whether a map detector's reference map is the session's own (the map-less detectors
    keep running beside it: it knows only what the robot has seen)."""
    return bool(getattr(ref_map, "from_session", False))


def reflections_data(classes: np.ndarray, occupancy: np.ndarray) -> np.ndarray:
    """int8 per cell: 100 where a specular surface is, 0 where seen and not specular, -1 not
    seen (occupancy unknown)."""
    from .reflections import CLASS_CODES

    out = np.where(occupancy >= 0, REFLECTION_FREE, REFLECTION_UNKNOWN).astype(np.int8)
    out[np.isin(classes, [CLASS_CODES[k] for k in _SPECULAR_CLASSES])] = REFLECTION_SPECULAR
    return out


@dataclass(frozen=True, eq=False)
class SessionSnapshot:
    """One classification of the session's evidence: `occupancy` and `reflections` share one
    geometry (frame, resolution, origin); `keyframes` scans made them; `surfaces` specular
    surfaces were found, covering `specular_cells` cells."""

    occupancy: GridMap
    reflections: GridMap
    stamp_ns: int
    keyframes: int
    surfaces: int
    specular_cells: int


class SessionMap:
    """A session's reflection-aware evidence and its latest classification (module docstring).

    `p` is the ``session_map`` parameter block, `refl` the ``detection.reflections`` block
    (what makes a cell specular: the same rule as ``sentinel map``)."""

    def __init__(self, p, refl, frame: str = "odom") -> None:
        self.p = p
        self.refl = refl
        self.frame = frame
        self.reset()

    def reset(self) -> None:
        """Forget everything (a clock jump, a new session)."""
        # imported here: the map-less detectors import this module (is_session_map), and the
        # mapping core is loaded only by a stream that keeps a session map
        from .reflection_grid import ReflectionGrid

        self.grid = ReflectionGrid.from_params(self.p.cell_m, 0.0, 0.0, self.refl)
        self._born: dict[tuple[int, int], float] = {}    # tile -> odometer at creation (m)
        self.odometer_m = 0.0
        self._last_xy: tuple[float, float] | None = None
        self._key_xy: tuple[float, float] | None = None
        self._changed = False
        self._pending: list[Rays] = []
        # tiles whose returns changed (or that were dropped) since their lines were fitted
        self._lines_stale: set[tuple[int, int]] = set()
        self._last_refresh_ns: int | None = None
        self.keyframes = 0
        self.dropped_tiles = 0
        self.snapshot: SessionSnapshot | None = None

    # ------------------------------------------------------------------ feeding

    def observe(self, rays: Rays, x: float, y: float) -> bool:
        """A scored scan's valid beams (the session's frame) with the laser at (x, y) m;
        True when it was added as a keyframe."""
        if not self.travel_to(x, y):
            return False
        self.add_keyframe(rays, x, y)
        return True

    def travel_to(self, x: float, y: float) -> bool:
        """The laser of a scored scan at (x, y) m: whether the scan is a keyframe (then pass
        its beams to :meth:`add_keyframe`; a caller can skip computing them otherwise)."""
        if not (math.isfinite(x) and math.isfinite(y)):
            return False
        if self._last_xy is not None:
            self.odometer_m += math.hypot(x - self._last_xy[0], y - self._last_xy[1])
        self._last_xy = (x, y)
        if self._key_xy is not None and \
                math.hypot(x - self._key_xy[0], y - self._key_xy[1]) < self.p.keyframe_m:
            return False
        self._key_xy = (x, y)
        return True

    def add_keyframe(self, rays: Rays, x: float, y: float) -> None:
        """Add a keyframe's beams (after :meth:`travel_to` said it is one)."""
        s = max(1, int(self.p.beam_stride))
        sub = Rays(**{f.name: getattr(rays, f.name)[::s] for f in fields(Rays)})
        before = set(self.grid.tiles)
        # the returns now; the crossings at the next refresh, judged against the surface lines
        # fitted to every return so far (this keyframe's included), as ``sentinel map`` judges
        # a recording's crossings against the lines of all its returns
        self.grid.add_returns(sub)
        self._pending.append(sub)
        if sub.r.size:
            hx, hy = self.grid.cell_of(sub.ex, sub.ey)
            T = self.grid.T
            self._lines_stale.update(zip((hx // T).tolist(), (hy // T).tolist(), strict=True))
        for k in self.grid.tiles.keys() - before:
            self._born[k] = self.odometer_m
        self.keyframes += 1
        self._changed = True
        self._bound(x, y)

    def _bound(self, x: float, y: float) -> None:
        g = self.grid
        held = set(g.tiles)
        old = [k for k, b in self._born.items() if self.odometer_m - b > self.p.max_travel_m]
        for k in old:
            g.tiles.pop(k, None)
        n = len(old) + g.drop_tiles_outside(x, y, self.p.radius_m)
        cap = int(self.p.max_mb * 1e6)
        if g.tiles and g.nbytes > cap:
            side = g.T * g.cell_m
            per_tile = next(iter(g.tiles.values())).nbytes
            keep = max(1, cap // per_tile)
            far = sorted(g.tiles, key=lambda k: -math.hypot(g.x0 + (k[0] + 0.5) * side - x,
                                                            g.y0 + (k[1] + 0.5) * side - y))
            for k in far[:max(0, len(far) - keep)]:
                del g.tiles[k]
                n += 1
        for k in [k for k in self._born if k not in g.tiles]:
            del self._born[k]
        self.dropped_tiles += n
        # a dropped tile's neighbours lose the returns their border cells' lines were fitted to
        self._lines_stale.update(held - g.tiles.keys())

    # ------------------------------------------------------------------ reading

    def refresh(self, stamp_ns: int, force: bool = False) -> SessionSnapshot | None:
        """Re-classify when `refresh_s` has passed since the last time and keyframes were
        added since (or `force`); the new snapshot, or None when nothing was done."""
        if not self._changed or not self.grid.tiles:
            return None
        last = self._last_refresh_ns
        if not force and last is not None and 0 <= stamp_ns - last < self.p.refresh_s * 1e9:
            return None
        self._last_refresh_ns = int(stamp_ns)
        self._changed = False
        p = self.p
        g = self.grid
        # the lines of the tiles whose returns changed: what fitting every tile would give
        # (update_lines' rule, tile_lines)
        refit_lines(g, tiles_to_refit(self._lines_stale, g.tiles), self.refl.line_radius_cells,
                    self.refl.min_normal_hits, self.refl.narrow_resultant,
                    self.refl.normal_agree_rad)
        self._lines_stale = set()
        for rays in self._pending:
            g.add_passes(rays)
        self._pending = []
        from .reflections import classify

        rm = classify(self.grid, self.refl, occupied_ratio=p.occupied_ratio,
                      min_seen=p.min_seen, min_hit_scans=p.min_hit_scans)
        ix0, iy0, _, _ = rm.window
        origin = (self.grid.x0 + ix0 * rm.cell_m, self.grid.y0 + iy0 * rm.cell_m, 0.0)
        occ = GridMap(rm.occupancy, rm.cell_m, origin, self.frame, int(stamp_ns))
        refl = GridMap(reflections_data(rm.classes, rm.occupancy), rm.cell_m, origin,
                       self.frame, int(stamp_ns))
        spec = int(np.count_nonzero(refl.data == REFLECTION_SPECULAR))
        self.snapshot = SessionSnapshot(occ, refl, int(stamp_ns), self.keyframes,
                                        len(rm.surfaces), spec)
        return self.snapshot

    @property
    def nbytes(self) -> int:
        """Memory held by the evidence tiles."""
        return self.grid.nbytes
