"""Map-less multi-view range consistency: the flicker of metallic foil.

Crumpled metallic foil returns a range-only LiDAR's beam noisily, partly mirror-like and with
multipath ranges in front of it: ranges from the same world point change from scan to scan far
more than on a matte surface, and by less than a depth camera's 0.3 m agreement threshold. The
returns of the last `window_views` scans (counted in views, not seconds, so that a slow scanner
has as many as a fast one; none older than `window_s`), re-projected into the current scan's
beams, say what range each beam should have: their median along the beam's bearing (pooled
over `neighbour_beams` either side; the nearest return per earlier scan and beam, as a z-buffer
keeps the visible surface).

An earlier scan whose pose was wrong (wheel slip, an odometry jump, a slow sweep deskewed with
one twist) disagrees with the current returns over a whole stretch of the scan: in each of
`align_sectors` stretches its views are dropped where they agree with fewer than `align_share`
of the current returns (:meth:`Flicker._misregistered`).

A beam is flagged when at least `min_views` earlier returns fall on its bearing, most of them
(`agree_share`) agree with their median (a consensus: not an occlusion edge or a moving
object), and the beam lies off that median by more than the tolerance. A beam in front of the
median that lies on one surface with its short neighbours is something that stepped in (a
person, a door swinging shut; :mod:`..surfaces`): a true return, not flagged. The tolerance is
the engine's range-residual rule (n_sigma x the range noise, at least one map cell) along the
surface normal, so it widens along the beam as 1 / cos(incidence) (capped at 3x, 70 deg), the
incidence taken from how fast the consensus range changes from beam to beam, plus that change
itself: the beam spacing's footprint (:meth:`Flicker.tolerances`).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from ...paramfields import param
from .. import kernels
from ..beam_rays import Sweep, beam_rays, sweep
from ..session_map import is_session_map
from ..surfaces import full_circle, unmapped_objects
from .base import DetectorResult, ScanContext

if TYPE_CHECKING:
    from ...params import Params

__all__ = ["Flicker", "FlickerParams", "agreement", "compiled_kernel", "consensus",
           "nan_median_rows", "reproject"]


@dataclass(frozen=True)
class FlickerParams:
    """Map-less multi-view range consistency (metallic foil): the beam's range against the
    ranges recent scans measured along the same bearing (off until enabled; off in the paper)."""

    enabled: bool = param(False, source="the deployment profile switches the three "
                          "map-less detectors on: through sentinel score their false alarms stay "
                          "under 1 % of valid beams on clean simulated and real buildings",
                          doc="run the flicker detector")
    when_map: bool = param(False, source="with a reference map the map-aware detectors decide",
                           doc="also run when a reference map is set")
    mask: bool = param(True, source="a range off the surface every other view agrees on",
                        doc="its flags join the per-beam mask")
    window_views: int = param(10, "scans", "[E] a consensus of 10 views outvotes a few "
                              "flickers; counted in scans, not seconds, so that a slow scanner "
                              "(1-5 Hz) has as many views as a fast one", lo=1,
                              doc="earlier scans compared with this one (the newest)")
    window_s: float = param(3.0, "s", "[E] the oldest view worth keeping: a person walks 3 m "
                            "and a door swings shut in that time, and odometry drifts on with it",
                            lo=0.0, lo_open=True, doc="earlier scans older than this are not "
                                                      "compared")
    window_m: float = param(0.5, "m", "[E] the baseline of the views: from 0.5 m away an edge 3 m "
                            "off is seen 10 deg around (parallax), which a beam's wedge cannot "
                            "hide; 10 views at 10 Hz span 0.3 m at a walking robot's speed",
                            lo=0.0, lo_open=True, doc="earlier scans taken further than this "
                                                      "from the current one are not compared")
    min_views: int = param(4, "scans", "[E] a median needs a few views to outvote one flicker",
                           lo=1, doc="earlier returns along the bearing needed to judge a beam")
    agree_share: float = param(0.6, "-", "[E] most views agree: not an occlusion edge",
                               lo=0.0, hi=1.0, doc="share of views within tolerance of their "
                                                   "median needed for a consensus")
    neighbour_beams: int = param(1, "beams", "[E] one beam either side: sweep and pose jitter",
                                 lo=0, doc="views are pooled over this many beams either side")
    align_sectors: int = param(8, "sectors", "[E] 45 deg of a full turn: a deskew's error grows "
                               "along the sweep, an odometry yaw error moves every bearing alike",
                               lo=0, doc="stretches of the scan in which each earlier scan's "
                                         "registration is checked (0: not checked)")
    align_share: float = param(0.8, "-", "[E] a registered view agrees with nearly all of the "
                               "current returns (3 sigma); this leaves a fifth of a sector (9 deg "
                               "of a full turn) to flicker, people and edges", lo=0.0, hi=1.0,
                               doc="an earlier scan's views are dropped from a sector where they "
                                   "agree with fewer than this share of the current returns")


_COS_CAP = 1.0 / 3.0
MAX_PASSES = 8      # re-projection passes (a point still moving after this many is at the seam)


def compiled_kernel():
    """The compiled path (:mod:`..kernels_flicker`) when the package's kernel switch allows
    numba, else None."""
    if kernels.compiled() is None:
        return None
    from .. import kernels_flicker

    return kernels_flicker


class _Window:
    """The returns of the last scans (odom frame) with their beam indices, oldest first, in
    preallocated rows (one per scan, reused) so that a scan neither copies nor concatenates
    the window."""

    def __init__(self) -> None:
        self.x = np.zeros((0, 0))
        self.y = np.zeros((0, 0))
        self.index = np.zeros((0, 0), np.int64)
        self.count = np.zeros(0, np.int64)
        self.stamps: deque[int] = deque()
        self.origins: deque[tuple[float, float]] = deque()
        self._slots: deque[int] = deque()

    def clear(self) -> None:
        self.stamps.clear()
        self.origins.clear()
        self._slots.clear()

    def forget_before(self, stamp_ns: int, keep: int, x: float = 0.0, y: float = 0.0,
                      within_m: float = math.inf) -> None:
        """Drop the scans stamped before `stamp_ns`, all but the newest `keep`, and those
        taken further than `within_m` from (x, y) (the oldest first: the window is a path)."""
        while self.stamps and (self.stamps[0] < stamp_ns or len(self.stamps) > keep
                               or math.hypot(self.origins[0][0] - x,
                                             self.origins[0][1] - y) > within_m):
            self.stamps.popleft()
            self.origins.popleft()
            self._slots.popleft()

    def append(self, stamp_ns: int, x: np.ndarray, y: np.ndarray, index: np.ndarray,
               origin: tuple[float, float] = (0.0, 0.0)) -> None:
        rows, width = self.x.shape
        m = x.shape[0]
        if len(self._slots) == rows or m > width:
            self._grow(max(rows, 2 * len(self._slots) + 2), max(width, m))
        used = set(self._slots)
        slot = next(s for s in range(self.x.shape[0]) if s not in used)
        self.x[slot, :m] = x
        self.y[slot, :m] = y
        self.index[slot, :m] = index
        self.count[slot] = m
        self.stamps.append(int(stamp_ns))
        self.origins.append(origin)
        self._slots.append(slot)

    def _grow(self, rows: int, width: int) -> None:
        old = (self.x, self.y, self.index, self.count)
        self.x = np.zeros((rows, width))
        self.y = np.zeros((rows, width))
        self.index = np.zeros((rows, width), np.int64)
        self.count = np.zeros(rows, np.int64)
        r, w = old[0].shape
        self.x[:r, :w], self.y[:r, :w], self.index[:r, :w] = old[:3]
        self.count[:r] = old[3]

    def order(self) -> np.ndarray:
        """Rows of the retained scans, oldest first."""
        return np.fromiter(self._slots, np.int64, len(self._slots))

    def concatenated(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """All retained returns (x, y) oldest scan first, and each one's scan number."""
        rows = list(self._slots)
        px = np.concatenate([self.x[s, :self.count[s]] for s in rows])
        py = np.concatenate([self.y[s, :self.count[s]] for s in rows])
        j = np.repeat(np.arange(len(rows)), [self.count[s] for s in rows])
        return px, py, j


_HALF: dict[tuple[int, float, float], tuple[np.ndarray, np.ndarray]] = {}


def _half_steps(n: int, a0: float, inc: float) -> tuple[np.ndarray, np.ndarray]:
    """cos and sin of the laser-frame bearings a0 + (h / 2 - 1 / 2) inc, h = 0..2n (the
    beams' edges and centres), once per scan geometry."""
    key = (n, a0, inc)
    got = _HALF.get(key)
    if got is None:
        if len(_HALF) > 16:
            _HALF.clear()
        a = a0 + (np.arange(2 * n + 1) * 0.5 - 0.5) * inc
        got = _HALF[key] = (np.cos(a), np.sin(a))
    return got


def reproject(px: np.ndarray, py: np.ndarray, ox: np.ndarray, oy: np.ndarray,
              yaw: np.ndarray, angle_min: float, inc: float, full: bool
              ) -> tuple[np.ndarray, np.ndarray]:
    """Beam index and range at which the current scan (beam origins `ox, oy`, yaws `yaw`)
    sees odom points `px, py`; index -1 outside the scan's field of view.

    The beam is the one whose own firing pose has the point in its wedge: the first beam's
    pose picks a beam, that beam's pose refines it, and so on until the beam no longer
    changes (at most MAX_PASSES passes). Two passes leave a point up to turn-per-sweep /
    angular resolution x its beam index off (half a beam at 2 Hz, 1 deg, turning 0.5
    rad/s), a third and fourth settle it."""
    n = ox.shape[0]
    i = np.zeros(px.shape, dtype=np.int64)
    alive = np.ones(px.shape, dtype=bool)
    todo = np.arange(px.shape[0])          # the points whose beam may still change
    for _ in range(MAX_PASSES):
        k = i[todo]
        a = np.arctan2(py[todo] - oy[k], px[todo] - ox[k]) - yaw[k] - angle_min
        if full:
            a = np.mod(a, 2.0 * math.pi)
        else:
            a = np.mod(a + math.pi, 2.0 * math.pi) - math.pi
        j = np.rint(a / inc).astype(np.int64)
        if full:
            j = np.mod(j, n)
        ok = (j >= 0) & (j < n)
        alive[todo[~ok]] = False
        i[todo] = np.where(ok, j, 0)
        todo = todo[ok & (j != k)]
        if todo.size == 0:
            break
    dx, dy = px - ox[i], py - oy[i]
    rng = np.sqrt(dx * dx + dy * dy)     # not np.hypot: the compiled path's cheap expression
    return np.where(alive, i, -1), rng


def nan_median_rows(views: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Median of the finite values of each row (NaN where none) and their count; one sort
    (NaN sorts last), as np.nanmedian but without its per-row masked-array cost."""
    srt = np.sort(views, axis=1)
    cnt = np.count_nonzero(np.isfinite(srt), axis=1)
    lo = np.maximum((cnt - 1) // 2, 0)[:, None]
    hi = np.maximum(cnt // 2, 0)[:, None]
    med = 0.5 * (np.take_along_axis(srt, lo, axis=1)[:, 0]
                 + np.take_along_axis(srt, hi, axis=1)[:, 0])
    return np.where(cnt > 0, med, np.nan), cnt


def agreement(views: np.ndarray, med: np.ndarray, cnt: np.ndarray, tol_m: np.ndarray,
              agree_share: float, min_views: int) -> np.ndarray:
    """A consensus: at least `min_views` views and `agree_share` of them within `tol_m` of
    their median."""
    with np.errstate(invalid="ignore"):
        agree = np.count_nonzero(np.abs(views - med[:, None]) <= tol_m[:, None], axis=1)
    return (cnt >= min_views) & (agree >= agree_share * np.maximum(cnt, 1))


def consensus(views: np.ndarray, tol_m: np.ndarray, agree_share: float, min_views: int
              ) -> tuple[np.ndarray, np.ndarray]:
    """Median of each beam's earlier views (NaN = none) and whether it is a consensus
    (:func:`agreement`)."""
    med, cnt = nan_median_rows(views)
    return med, agreement(views, med, cnt, tol_m, agree_share, min_views)


class Flicker:
    """The multi-view range-consistency detector (see the module docstring).

    Per scan: `flicker` = 1 - flagged share of valid beams (NaN without an odom pose),
    `n_flicker` flagged beams, `flicker_judged` beams that had a consensus to be judged by."""

    name = "flicker"
    parameters = FlickerParams  # detection.flicker
    finding = "flickering ranges (foil, shiny surfaces)"  # what its flags mean, in summaries
    finding_short = "flicker"
    needs = ("odom_pose",)
    columns = ("n_flicker", "flicker_judged")
    column_docs: ClassVar[dict[str, str]] = {
        "flicker": "1 - share of valid beams off the range the recent views agree on",
        "n_flicker": "beams flagged (foil and other flickering surfaces)",
        "flicker_judged": "beams that had a consensus of earlier views to be judged by",
    }

    def __init__(self, params: Params) -> None:
        self.p = params.detection.flicker
        d = params.detection
        self.sigma_m, self.sigma_rel = d.range_sigma_m, d.range_sigma_rel
        self.n_sigma, self.min_error_m = d.n_sigma, d.min_error_m
        self.masks = bool(self.p.mask)
        self._detection = d
        self._dirs: tuple[tuple[int, float, float], np.ndarray, np.ndarray] | None = None
        self._past = _Window()
        self._buffer = np.empty(0)

    def reset(self) -> None:
        self._past.clear()

    @staticmethod
    def warm_up() -> None:
        """The compiled path, loaded ahead of the first scan (the module's :func:`warm`)."""
        warm()

    def tolerance(self, r: np.ndarray) -> np.ndarray:
        """Range-residual tolerance along the surface normal (m) at ranges `r`."""
        return np.maximum(self.n_sigma * np.maximum(self.sigma_m, self.sigma_rel * r),
                          self.min_error_m)

    def tolerances(self, med: np.ndarray, inc: float, full: bool, w: int
                   ) -> tuple[np.ndarray, np.ndarray]:
        """Per beam, how far its own range (flag) and a pooled view (agreement) may lie from
        the consensus range `med` (NaN = none).

        Both start from the range-residual tolerance along the beam (:meth:`tolerance`
        widened as 1 / cos(incidence), capped). On top, the beam spacing: an earlier return
        lands anywhere in a beam's wedge, and the beam's own footprint straddles the next
        beam's at an edge (a mixed pixel lies between the two surfaces), so its range may lie
        one consensus step (the larger range change to a neighbouring beam: r x angular
        resolution x tan(incidence) on a surface, the jump at an occlusion edge) off the
        median; a pooled view from w beams away up to w + 1/2 steps."""
        tol = self.tolerance(np.where(np.isfinite(med), med, 0.0))
        tol_along = tol / np.maximum(_cos_incidence(med, inc, full), _COS_CAP)
        step = _consensus_step(med, full)
        return tol_along + step, tol_along + (w + 0.5) * step

    def _misregistered(self, views: np.ndarray, valid: np.ndarray, ranges: np.ndarray,
                       inc: float, full: bool, w: int) -> np.ndarray:
        """Which earlier views (k, n; NaN = none) lie where their scan's pose is wrong.

        A pose error moves every return of a stretch of the sweep: odometry that slipped on
        a turn or jumped, or a deskew that took the first beam's twist for a whole slow sweep
        while the turn sped up. In each of `align_sectors` stretches of beams, an earlier
        scan whose views agree (within the flag tolerance, from the current ranges) with
        fewer than `align_share` of the current scan's returns they share is dropped there:
        a consensus of misregistered views is no consensus. A flickering surface disagrees on
        its own beams only, not on a sector's worth."""
        n = ranges.shape[0]
        cur = np.where(valid, ranges.astype(np.float64), np.nan)
        tol_f, _ = self.tolerances(cur, inc, full, w)
        with np.errstate(invalid="ignore"):
            common = np.isfinite(views) & valid[None, :]
            agree = common & (np.abs(views - cur[None, :]) <= tol_f[None, :])
        g = min(int(self.p.align_sectors), n)       # sectors of one beam at least
        starts = (np.arange(g) * n) // g
        c_sec = np.add.reduceat(common, starts, axis=1)
        a_sec = np.add.reduceat(agree, starts, axis=1)
        drop = a_sec < self.p.align_share * c_sec
        sector = np.searchsorted(starts, np.arange(n), side="right") - 1
        return drop[:, sector]

    def score(self, ctx: ScanContext) -> DetectorResult:
        if ctx.ref_map is not None and not self.p.when_map \
                and not is_session_map(ctx.ref_map):
            return DetectorResult(reason="map given")
        rays = beam_rays(ctx)
        if rays is None:
            return DetectorResult(reason="no odom pose")
        sw = sweep(ctx)
        sc = ctx.scan
        n = sc.ranges.shape[0]
        st = ctx.stamp_ns
        past = self._past
        if past.stamps and st < past.stamps[-1]:
            past.clear()
        # the consensus rests on the last window_views scans whatever the scan rate, none
        # older than window_s (the scene and the odometry drift on with time), or from further
        # than window_m (parallax: a view from there saw around the edges differently)
        lm = ctx.laser_in_odom
        past.forget_before(st - int(self.p.window_s * 1e9), max(int(self.p.window_views) - 1, 0),
                           float(lm.x), float(lm.y), float(self.p.window_m))
        flags = np.zeros(n, dtype=bool)
        judged = 0
        if past.stamps:
            span = abs(sc.angle_increment) * n
            full = span >= 2.0 * math.pi - 1.5 * abs(sc.angle_increment)
            w = int(self.p.neighbour_beams)
            kern = compiled_kernel()
            if kern is not None and 2 * w + 1 <= n:
                flags, judged = self._compiled(kern, ctx, sw, full, w)
            else:
                flags, judged = self._numpy(ctx, sw.ox, sw.oy, sw.yaw, full, w)
        past.append(st, rays.ex, rays.ey, rays.index, (float(lm.x), float(lm.y)))
        nf = int(np.count_nonzero(flags))
        nv = max(int(rays.index.size), 1)
        return DetectorResult(score=1.0 - nf / nv, flags=flags,
                              values={"n_flicker": float(nf), "flicker_judged": float(judged)})

    def _compiled(self, kern, ctx: ScanContext, sw: Sweep, full: bool, w: int
                  ) -> tuple[np.ndarray, int]:
        """Flags and judged beams on the compiled path (:mod:`..kernels_flicker`)."""
        sc = ctx.scan
        n = sc.ranges.shape[0]
        a0, inc = float(sc.angle_min), float(sc.angle_increment)
        half_c, half_s = _half_steps(n, a0, inc)
        p = self.p
        flags = np.zeros(n, dtype=np.bool_)
        short = np.zeros(n, dtype=np.bool_)
        past = self._past
        _, cb, sb = self._directions(sc)
        d = self._detection
        room = math.sin(d.object_break_angle_rad - abs(inc))    # surfaces.surface_gaps'
        gap_ratio = math.sin(abs(inc)) / room if room > 0.0 else math.inf
        judged = kern.flicker_scan(
            past.x, past.y, past.index, past.count, past.order(), sw.ox, sw.oy, sw.yaw,
            sw.cos_turn, sw.sin_turn, half_c, half_s, a0, inc, full, sc.ranges, ctx.valid, w,
            float(self.n_sigma), float(self.sigma_m), float(self.sigma_rel),
            float(self.min_error_m), _COS_CAP, float(p.agree_share), int(p.min_views),
            MAX_PASSES, int(p.align_sectors), float(p.align_share), cb, sb, gap_ratio,
            room <= 0.0, int(d.object_min_beams), full_circle(n, inc),
            self._work(n * (len(past.stamps) + 1)), flags, short)
        return flags, int(judged)

    def _numpy(self, ctx: ScanContext, ox: np.ndarray, oy: np.ndarray, yaw: np.ndarray,
               full: bool, w: int) -> tuple[np.ndarray, int]:
        """Flags and judged beams on the numpy path."""
        sc = ctx.scan
        n = sc.ranges.shape[0]
        k = len(self._past.stamps)
        views = np.full(k * n, np.inf)
        px, py, j = self._past.concatenated()
        i, rng = reproject(px, py, ox, oy, yaw, sc.angle_min, sc.angle_increment, full)
        ok = i >= 0
        # the nearest return per earlier scan and beam: the surface that scan saw there
        np.minimum.at(views, j[ok] * n + i[ok], rng[ok])
        views = views.reshape(k, n)
        views[np.isinf(views)] = np.nan
        if self.p.align_sectors > 0:
            views[self._misregistered(views, ctx.valid, sc.ranges, sc.angle_increment, full,
                                      w)] = np.nan
        cols = [views]
        for s in range(1, w + 1):
            for sh in (s, -s):
                v = np.full_like(views, np.nan)
                if full:  # beam i takes the views of beam i + sh, around the turn
                    v = np.concatenate([views[:, sh:], views[:, :sh]], axis=1)
                elif sh > 0:
                    v[:, :-sh] = views[:, sh:]
                else:
                    v[:, -sh:] = views[:, :sh]
                cols.append(v)
        pool = np.concatenate(cols, axis=0).T           # (n, k * (2w + 1))
        r_all = sc.ranges.astype(np.float64)
        med, cnt = nan_median_rows(pool)
        tol_flag, tol_agree = self.tolerances(med, sc.angle_increment, full, w)
        ok = agreement(pool, med, cnt, tol_agree, self.p.agree_share, self.p.min_views)
        sel = ctx.valid & ok
        judged = int(np.count_nonzero(sel))
        with np.errstate(invalid="ignore"):
            flags = sel & (np.abs(r_all - med) > tol_flag)
            short = flags & (r_all < med)
        if short.any():
            flags &= ~self._objects(short, r_all, sc)
        return flags, judged

    def _work(self, size: int) -> np.ndarray:
        """The compiled path's views buffer, at least `size` floats (kept across scans)."""
        if self._buffer.shape[0] < size:
            self._buffer = np.empty(size)
        return self._buffer

    def _directions(self, sc) -> tuple[tuple[int, float, float], np.ndarray, np.ndarray]:
        """cos and sin of the beams' laser-frame bearings, once per scan geometry."""
        key = (sc.ranges.shape[0], float(sc.angle_min), float(sc.angle_increment))
        if self._dirs is None or self._dirs[0] != key:
            th = sc.angle_min + np.arange(sc.ranges.shape[0]) * sc.angle_increment
            self._dirs = (key, np.cos(th), np.sin(th))
        return self._dirs

    def _objects(self, short: np.ndarray, r: np.ndarray, sc) -> np.ndarray:
        """The `short` beams on one surface with their short neighbours (scan frame)."""
        _, cb, sb = self._directions(sc)
        d = self._detection
        sig = np.maximum(d.range_sigma_m, d.range_sigma_rel * np.where(np.isfinite(r), r, 0.0))
        return unmapped_objects(short, r, cb, sb, 0.0, 0.0, sig, float(sc.angle_increment), d)


def _cos_incidence(r: np.ndarray, inc: float, full: bool) -> np.ndarray:
    """|cos| of the incidence angle from the range gradient across beams: a surface at
    incidence i changes range by r tan(i) per radian of bearing. NaN ranges give 1."""
    if full:
        nxt, prv = np.roll(r, -1), np.roll(r, 1)
    else:
        nxt = np.concatenate([r[1:], r[-1:]])
        prv = np.concatenate([r[:1], r[:-1]])
    with np.errstate(invalid="ignore", divide="ignore"):
        tan_i = np.abs(nxt - prv) / (2.0 * np.abs(inc) * r)
        c = 1.0 / np.sqrt(1.0 + tan_i * tan_i)
    return np.where(np.isfinite(c), c, 1.0)


def _consensus_step(r: np.ndarray, full: bool) -> np.ndarray:
    """The larger |range change| from each beam to its two neighbours (0 where neither has
    a range)."""
    if full:
        nxt, prv = np.roll(r, -1), np.roll(r, 1)
    else:
        nxt = np.concatenate([r[1:], r[-1:]])
        prv = np.concatenate([r[:1], r[:-1]])
    step = np.fmax(np.abs(nxt - r), np.abs(r - prv))
    return np.where(np.isfinite(step), step, 0.0)


def warm() -> None:
    """Load the compiled path (from the disk cache, compiling it on a machine's first run) on
    a tiny synthetic stream, with the argument types real scans give (float32 ranges,
    writable or read-only)."""
    if compiled_kernel() is None:
        return
    from ...params import Params
    from ...types import Scan
    from ..map_consistency import LaserMotion

    n = 16
    fl = Flicker(Params())
    for k in range(4):
        ranges = np.full(n, 1.0 + 0.01 * k, dtype=np.float32)
        ranges.flags.writeable = k % 2 == 0
        scan = Scan(ranges=ranges, angle_min=-math.pi, angle_increment=2 * math.pi / n,
                    range_min=0.05, range_max=10.0, stamp_ns=k * 100_000_000)
        fl.score(ScanContext(scan=scan, valid=np.ones(n, dtype=bool), limits=(0.05, 10.0),
                             laser_in_odom=LaserMotion(0.01 * k, 0.0, 0.0, 0.1, 0.0, 0.2)))
