"""One scan's geometry for the single-scan glass and mirror cues: surfaces, lines, walks.

Evidence over motion needs motion; a robot on its first visit, or standing still, has one scan.
What one scan shows of a specular surface is where the beams stop being where a surface would
put them. Three pieces serve both cues, all in the laser frame of the scan (a sweep of 0.1 s at
0.2 m/s moves the laser 2 cm over the whole turn and ~1 mm over the few degrees one cue looks
at, well under the range noise, so no deskew; a 1-5 Hz scanner turning fast bends a wall within
one sweep, and the straightness and fold tests then fail: mostly misses, not false flags):

- *surfaces*: consecutive returns on one surface (the adaptive breakpoint rule of Borges and
  Aldon, 2004, as :mod:`...surfaces` uses it), bridging up to `max_gap_beams` beams without a
  return (glass and mirrors drop some near normal incidence);
- *patches*: a surface that is a short straight piece seen square-on, whose returns lie on the
  line perpendicular to its middle bearing (what glass and mirrors return: only near normal
  incidence, so their returns are centred on the foot of the perpendicular from the laser);
  its half-span is the incidence at which the surface stopped returning;
- *walks*: from a candidate line's anchor beam outward, beam by beam, each return classed as
  beyond the line (farther than the line along its bearing), on it, or in front of it. A walk
  ends at the first return in front (something nearer hides the rest), where
  consecutive returns lie on the line (the frame or the wall the pane or mirror is set in), at
  a beam that no longer meets the line ahead, or `max_extent_m` along the line from the anchor.

Beams without a valid return are NaN in every array here, and the functions do not silence
numpy's invalid / divide warnings themselves: the detectors do, once per scan.

Ranges are compared along the beam: the tolerance is the detection block's residual rule
(n_sigma x the range noise, at least `min_error_m`) widened as 1 / cos(incidence on the line),
capped at 3x (70 deg), as the flicker test does.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..kernels import compiled

_KERNEL_RANGES = (np.dtype(np.float32), np.dtype(np.float64))

__all__ = [
    "BEYOND",
    "FRONT",
    "NONE",
    "ON",
    "Lines",
    "ScanGeometry",
    "SingleScanCue",
    "Walks",
    "context_geometry",
    "end_lines",
    "first_step_class",
    "jumps",
    "line_tolerance",
    "patch_lines",
    "range_sigma",
    "scan_geometry",
    "walk",
]

NONE, BEYOND, ON, FRONT = 0, 1, 2, 3
_COS_CAP = 1.0 / 3.0
_COS_MEETS = 0.05          # a beam this far off the line's normal (87 deg) no longer meets it


@dataclass(frozen=True, eq=False)
class ScanGeometry:
    """The scan's returns and surfaces. `r` has NaN where a beam has no valid return; `vi`
    are the valid beams' indices, `first` / `last` index into `vi`: each surface's first and
    last return; `surface` (N,) the surface of each beam (-1: no valid return); `x`, `y` the
    returns in the laser frame (NaN without one)."""

    r: np.ndarray
    valid: np.ndarray
    th: np.ndarray
    sigma: np.ndarray
    inc: float
    angle_min: float
    full: bool
    vi: np.ndarray
    first: np.ndarray
    last: np.ndarray
    surface: np.ndarray
    x: np.ndarray
    y: np.ndarray

    @property
    def n(self) -> int:
        return int(self.r.shape[0])

    def tangent(self, chord_m: float, at: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
        """Unit direction of the surface at the returns of beams `at` (every beam when None):
        the chord between the returns of the beams about `chord_m` / 2 either side (at least
        one beam; NaN where either has none). A chord of a few cm keeps the range noise's
        effect on it to a few degrees."""
        n = self.n
        x, y = self.x, self.y
        i = np.arange(n) if at is None else at
        ri = self.r[i]
        k = np.rint(0.5 * chord_m / (np.where(np.isfinite(ri), ri, 1.0) * abs(self.inc)))
        k = np.clip(np.nan_to_num(k, nan=1.0), 1, max(n // 8, 1)).astype(np.int64)
        hi, lo = i + k, i - k
        if self.full:
            hi, lo = np.mod(hi, n), np.mod(lo, n)
            ok = np.ones(i.shape, dtype=bool)
        else:
            ok = (lo >= 0) & (hi < n)
            hi, lo = np.where(ok, hi, 0), np.where(ok, lo, 0)
        dx, dy = np.where(ok, x[hi] - x[lo], np.nan), np.where(ok, y[hi] - y[lo], np.nan)
        h = np.hypot(dx, dy)
        return dx / h, dy / h


def range_sigma(r: np.ndarray, sigma_m: float, sigma_rel: float) -> np.ndarray:
    return np.maximum(sigma_m, sigma_rel * np.where(np.isfinite(r), r, 0.0))


@functools.lru_cache(maxsize=8)
def _bearings(n: int, angle_min: float, inc: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Bearings of a scan layout and their cosines and sines (read-only, shared)."""
    th = angle_min + np.arange(n) * inc
    out = (th, np.cos(th), np.sin(th))
    for v in out:
        v.setflags(write=False)
    return out


@functools.lru_cache(maxsize=16)
def _gap_per_m(max_gap_beams: int, inc: float, break_angle_rad: float) -> np.ndarray:
    """The gap a surface at the break angle leaves across 0 .. max_gap_beams + 1 beams, per m
    of range (read-only, shared)."""
    spans = np.arange(max_gap_beams + 2) * abs(inc)
    room = np.sin(break_angle_rad - spans)
    per_m = np.where(room > 0, np.sin(spans) / room, np.inf)
    per_m.setflags(write=False)
    return per_m


class _Returns(NamedTuple):
    """A scan's returns, whatever the surfaces' gap rule: what both cues share per scan."""

    r: np.ndarray
    th: np.ndarray
    sig: np.ndarray
    full: bool
    vi: np.ndarray
    x: np.ndarray
    y: np.ndarray
    step: np.ndarray   # (m - 1,) distance between consecutive returns (m >= 1)


def _returns(ranges: np.ndarray, valid: np.ndarray, angle_min: float, inc: float,
             sigma_m: float, sigma_rel: float) -> _Returns:
    n = ranges.shape[0]
    th, cth, sth = _bearings(n, float(angle_min), float(inc))
    full = n > 2 and n * abs(inc) >= 2.0 * math.pi - 1.5 * abs(inc)
    kern = compiled()
    if (kern is not None and ranges.ndim == 1 and ranges.dtype in _KERNEL_RANGES
            and valid.dtype == np.bool_ and valid.shape == (n,)):
        r, sig, x, y = (np.empty(n) for _ in range(4))
        vi = np.empty(n, dtype=np.int64)
        step = np.empty(max(n - 1, 0))
        m = kern.scan_returns(ranges, valid, cth, sth, float(sigma_m), float(sigma_rel), r,
                              sig, x, y, vi, step)
        return _Returns(r, th, sig, full, vi[:m], x, y, step[:max(m - 1, 0)])
    r = np.where(valid, ranges.astype(np.float64), np.nan)
    sig = range_sigma(r, sigma_m, sigma_rel)
    vi = np.flatnonzero(valid)
    x, y = r * cth, r * sth
    xv, yv = x[vi], y[vi]
    step = np.hypot(np.diff(xv), np.diff(yv))
    return _Returns(r, th, sig, full, vi, x, y, step)


def scan_geometry(ranges: np.ndarray, valid: np.ndarray, angle_min: float, inc: float,
                  sigma_m: float, sigma_rel: float, n_sigma: float, break_angle_rad: float,
                  max_gap_beams: int, returns: _Returns | None = None) -> ScanGeometry:
    """Returns and surfaces of one scan (see the module docstring). A full circle is cut at
    its first beam: a surface across the seam counts as two. `returns`: the scan's returns
    already taken (:func:`context_geometry` shares them between the cues)."""
    n = ranges.shape[0]
    ret = returns if returns is not None else _returns(ranges, valid, angle_min, inc, sigma_m,
                                                       sigma_rel)
    r, th, sig, full, vi, x, y, step = ret
    if vi.size == 0:
        e = np.zeros(0, dtype=np.int64)
        return ScanGeometry(r, valid, th, sig, inc, angle_min, full, vi, e, e,
                            np.full(n, -1, dtype=np.int64), x, y)
    per_m = _gap_per_m(int(max_gap_beams), float(inc), float(break_angle_rad))
    kern = compiled()
    if kern is not None:
        first, last, surface = kern.scan_surfaces(vi, r, sig, step, per_m, int(max_gap_beams),
                                                  float(n_sigma), n)
        return ScanGeometry(r, valid, th, sig, inc, angle_min, full, vi, first, last, surface,
                            x, y)
    rv = r[vi]
    gap_beams = np.diff(vi)
    near = gap_beams <= 1 + max_gap_beams
    allowed = rv[:-1] * per_m[np.where(near, gap_beams, 0)] + n_sigma * sig[vi[:-1]]
    link = near & (step <= allowed)
    new = np.ones(vi.size, dtype=bool)
    new[1:] = ~link
    first = np.flatnonzero(new)
    last = np.append(first[1:] - 1, vi.size - 1)
    surface = np.full(n, -1, dtype=np.int64)
    surface[vi] = np.cumsum(new) - 1
    return ScanGeometry(r, valid, th, sig, inc, angle_min, full, vi, first, last, surface,
                        x, y)


@dataclass(frozen=True, eq=False)
class Lines:
    """Candidate lines: normal angle `alpha` (pointing from the laser to the line), distance
    `d` (m), anchor beam `anchor`, walk direction `step` (+1 / -1 in beam index)."""

    alpha: np.ndarray
    d: np.ndarray
    anchor: np.ndarray
    step: np.ndarray

    @property
    def size(self) -> int:
        return int(self.alpha.shape[0])

    def take(self, sel: np.ndarray) -> Lines:
        return Lines(self.alpha[sel], self.d[sel], self.anchor[sel], self.step[sel])

    @staticmethod
    def concat(parts: list[Lines]) -> Lines:
        return Lines(*(np.concatenate([getattr(p, k) for p in parts])
                       for k in ("alpha", "d", "anchor", "step")))


class SingleScanCue:
    """What the two single-scan cues share: their parameter block (named by the detector), no
    state between scans, and their scan's geometry (:func:`context_geometry`)."""

    name: str

    def __init__(self, params) -> None:
        d = params.detection
        self.p = getattr(d, self.name)
        self.d = d
        self.masks = bool(self.p.mask)

    def reset(self) -> None:
        pass

    def geometry(self, ctx) -> ScanGeometry:
        return context_geometry(ctx, self.d, self.p.max_gap_beams)

    @staticmethod
    def warm_up() -> None:
        """The compiled returns, surfaces and walks, loaded ahead of the first scan (float32
        ranges as messages carry them, writable or read-only)."""
        for readonly in (False, True):
            ranges = np.full(16, 2.0, dtype=np.float32)
            ranges.flags.writeable = not readonly
            scan_geometry(ranges, np.ones(16, dtype=bool), -0.4, 0.05, 0.01, 0.01, 3.0, 0.17, 2)
        kern = compiled()
        if kern is not None:   # the walks, loaded only once a scan has a candidate line
            f, i = np.zeros((1, 1)), np.zeros((1, 1), dtype=np.int64)
            b, v = np.zeros((1, 1), dtype=bool), np.zeros(1)
            kern.scan_walk(i, b, f, f, f, v, v, np.zeros(1, dtype=np.int64), v, 3.0, 0.03,
                           0.01, 0.01, 3.0, 0.3, _COS_CAP, _COS_MEETS,
                           np.zeros((1, 1), dtype=np.int8), f.copy(), f.copy(), b.copy(),
                           np.zeros(1, dtype=bool), np.zeros(1, dtype=np.int64))


def context_geometry(ctx, detection, max_gap_beams: int) -> ScanGeometry:
    """:func:`scan_geometry` of a detector's scan context, with the range noise and the
    breakpoint angle the detection block shares (both single-scan cues read the same). The
    returns are taken once per context: the last context's are kept (with the context, so
    that its identity cannot be reused) for the other cue."""
    sc, d = ctx.scan, detection
    key = (d.range_sigma_m, d.range_sigma_rel)
    last_ctx, last_key, ret = _LAST_RETURNS[0]
    if last_ctx is not ctx or last_key != key:
        ret = _returns(sc.ranges, ctx.valid, float(sc.angle_min), float(sc.angle_increment),
                       *key)
        _LAST_RETURNS[0] = (ctx, key, ret)  # one assignment: a thread reads all or nothing
    return scan_geometry(sc.ranges, ctx.valid, float(sc.angle_min), float(sc.angle_increment),
                         d.range_sigma_m, d.range_sigma_rel, d.n_sigma,
                         d.object_break_angle_rad, max_gap_beams, returns=ret)


# (context, (sigma_m, sigma_rel), its returns) of the last context_geometry call
_LAST_RETURNS: list[tuple] = [(None, None, None)]


def jumps(g: ScanGeometry, max_gap_beams: int, min_depth_m: float
          ) -> tuple[np.ndarray, np.ndarray]:
    """(n_surfaces,) each for the first and the last return of each surface: whether the
    nearest return outward, within max_gap_beams + 1 beams, lies more than `min_depth_m`
    farther along its own beam (a clear jump to something behind: the cheap test before any
    line is fitted). A full circle's first and last surfaces are each other's neighbours."""
    m = g.vi.size
    if m == 0:
        e = np.zeros(0, dtype=bool)
        return e, e
    kern = compiled()
    if kern is not None and g.vi.dtype == np.int64 and g.first.dtype == np.int64:
        return kern.scan_jumps(g.vi, g.r, g.first, g.last, g.n, g.full, int(max_gap_beams),
                               float(min_depth_m))
    rv = g.r[g.vi]
    nxt = g.last + 1
    prv = g.first - 1
    if g.full:
        nxt, prv = np.mod(nxt, m), np.mod(prv, m)
        gap_r = np.mod(g.vi[nxt] - g.vi[g.last], g.n)
        gap_l = np.mod(g.vi[g.first] - g.vi[prv], g.n)
        has_r = has_l = np.ones(g.first.size, dtype=bool)
    else:
        has_r, has_l = nxt < m, prv >= 0
        nxt, prv = np.minimum(nxt, m - 1), np.maximum(prv, 0)
        gap_r = g.vi[nxt] - g.vi[g.last]
        gap_l = g.vi[g.first] - g.vi[prv]
    right = has_r & (gap_r >= 1) & (gap_r <= max_gap_beams + 1) \
        & (rv[nxt] - rv[g.last] > min_depth_m)
    left = has_l & (gap_l >= 1) & (gap_l <= max_gap_beams + 1) \
        & (rv[prv] - rv[g.first] > min_depth_m)
    return left, right


def patch_lines(g: ScanGeometry, min_beams: int, straight_n_sigma: float,
                half_span_lo_rad: float, half_span_hi_rad: float,
                only: np.ndarray | None = None) -> tuple[Lines, np.ndarray]:
    """Patches (see the module docstring): surfaces of at least `min_beams` returns whose
    half-span lies in [lo, hi] and whose returns lie within straight_n_sigma x their range
    noise (RMS) of the line perpendicular to their middle bearing at their mean distance, and
    whose fitted tilt off that line is within the cone up to three standard errors.
    Returns their lines twice (walking left from the first return, right from the last) and
    the patch index of each. `only` (n_surfaces,) limits the surfaces looked at."""
    if only is not None and not only.any():
        # no surface to look at (most scans: no clear jump on both sides of any)
        e = np.zeros(0, np.int64)
        return Lines(np.zeros(0), np.zeros(0), e, e.copy()), e.copy()
    cnt = g.last - g.first + 1
    a, b = g.vi[g.first], g.vi[g.last]
    half = 0.5 * (b - a) * abs(g.inc)
    ok = (cnt >= min_beams) & (half >= half_span_lo_rad) & (half <= half_span_hi_rad)
    if only is not None:
        ok &= only
    sel = np.flatnonzero(ok)
    if sel.size:
        alpha = 0.5 * (g.th[a[sel]] + g.th[b[sel]])
        pos = np.repeat(sel, cnt[sel])
        k = np.arange(pos.size) - np.repeat(np.cumsum(cnt[sel]) - cnt[sel], cnt[sel])
        beams = g.vi[g.first[pos] + k]
        owner = np.repeat(np.arange(sel.size), cnt[sel])
        proj = g.r[beams] * np.cos(g.th[beams] - alpha[owner])
        c = cnt[sel].astype(np.float64)
        d = np.bincount(owner, proj, sel.size) / c
        res = proj - d[owner]
        rms = np.sqrt(np.bincount(owner, res * res, sel.size) / c)
        sig = np.bincount(owner, g.sigma[beams], sel.size) / c
        # square-on: the least-squares slope of the returns off the line against their place
        # along it is the surface's tilt; a tilt beyond the cone by more than three of its
        # standard errors is a surface seen obliquely (a grazing wall broken into pieces)
        tau = g.r[beams] * np.sin(g.th[beams] - alpha[owner])
        mt = np.bincount(owner, tau, sel.size) / c
        dt = tau - mt[owner]
        vt = np.bincount(owner, dt * dt, sel.size)
        slope = np.bincount(owner, dt * res, sel.size) / vt
        se = sig / np.sqrt(vt)
        tilt_ok = ~(np.abs(slope) > np.tan(np.minimum(half_span_hi_rad + 3.0 * np.arctan(se),
                                                      1.5)))
        keep = (rms <= straight_n_sigma * sig) & tilt_ok
        sel, alpha, d = sel[keep], alpha[keep], d[keep]
    lines = Lines(np.concatenate([alpha, alpha]) if sel.size else np.zeros(0),
                  np.concatenate([d, d]) if sel.size else np.zeros(0),
                  np.concatenate([a[sel], b[sel]]).astype(np.int64),
                  np.concatenate([-np.ones(sel.size, np.int64), np.ones(sel.size, np.int64)]))
    return lines, np.concatenate([sel, sel])


def end_lines(g: ScanGeometry, fit_m: float, straight_n_sigma: float,
              left: np.ndarray, right: np.ndarray) -> Lines:
    """Lines of the surfaces' ends: a total-least-squares fit to the consecutive returns
    within `fit_m` of each end (straight distance: a path along noisy returns zigzags and is
    several times longer), kept when those span at least 0.9 `fit_m` and lie
    within straight_n_sigma x their range noise (RMS) of the line; the walk leaves the
    surface at that end. Only the ends marked in `left` / `right` (n_surfaces,) are fitted."""
    if g.vi.size == 0 or not (left.any() or right.any()):
        return Lines(np.zeros(0), np.zeros(0), np.zeros(0, np.int64), np.zeros(0, np.int64))
    x, y = g.x[g.vi], g.y[g.vi]
    sr, sl = np.flatnonzero(right), np.flatnonzero(left)
    anchor_pos = np.concatenate([g.last[sr], g.first[sl]])
    step = np.concatenate([np.ones(sr.size, np.int64), -np.ones(sl.size, np.int64)])
    # the returns within fit_m (straight distance) of the end, walking into the surface: no
    # more than 2 fit_m / (r |inc|) of them (beams spread at least r |inc| apart)
    room = np.concatenate([g.last[sr] - g.first[sr], g.last[sl] - g.first[sl]]) + 1
    r_end = g.r[g.vi[anchor_pos]]
    cap = np.minimum(room, np.ceil(2.0 * fit_m / (r_end * abs(g.inc)))).astype(np.int64)
    starts = np.cumsum(cap) - cap
    off = np.arange(int(cap.sum())) - np.repeat(starts, cap)
    pos = np.repeat(anchor_pos, cap) - np.repeat(step, cap) * off
    far = np.hypot(x[pos] - np.repeat(x[anchor_pos], cap), y[pos] - np.repeat(y[anchor_pos], cap))
    beyond_fit = np.where(far > fit_m, off, np.iinfo(np.int64).max)
    k = np.minimum(np.minimum.reduceat(beyond_fit, starts), cap)
    inwin = off < np.repeat(k, cap)
    wx, wy = np.where(inwin, x[pos], 0.0), np.where(inwin, y[pos], 0.0)
    kf = k.astype(np.float64)
    # two-pass moments of each window
    mx = np.add.reduceat(wx, starts) / kf
    my = np.add.reduceat(wy, starts) / kf
    dx = np.where(inwin, wx - np.repeat(mx, cap), 0.0)
    dy = np.where(inwin, wy - np.repeat(my, cap), 0.0)
    sxx = np.add.reduceat(dx * dx, starts) / kf
    syy = np.add.reduceat(dy * dy, starts) / kf
    sxy = np.add.reduceat(dx * dy, starts) / kf
    far_pos = anchor_pos - step * (k - 1)
    lo_pos, hi_pos = np.minimum(anchor_pos, far_pos), np.maximum(anchor_pos, far_pos)
    span = np.hypot(x[hi_pos] - x[lo_pos], y[hi_pos] - y[lo_pos])
    tr = 0.5 * (sxx + syy)
    minor = np.maximum(tr - np.sqrt((0.5 * (sxx - syy)) ** 2 + sxy * sxy), 0.0)
    direction = 0.5 * np.arctan2(2.0 * sxy, sxx - syy)
    alpha = direction + 0.5 * math.pi
    d = mx * np.cos(alpha) + my * np.sin(alpha)
    alpha = np.where(d < 0, alpha + math.pi, alpha)
    d = np.abs(d)
    sig = np.maximum(g.sigma[g.vi[lo_pos]], g.sigma[g.vi[hi_pos]])
    keep = (k >= 3) & (span >= 0.9 * fit_m) & (np.sqrt(minor) <= straight_n_sigma * sig)
    keep &= d > 0
    return Lines(alpha[keep], d[keep], g.vi[anchor_pos[keep]].astype(np.int64), step[keep])


@dataclass(frozen=True, eq=False)
class Walks:
    """Walks of candidate lines, (n_lines, n_steps) each: the beam at each step (-1 = past
    the scan's edge), its class (NONE / BEYOND / ON / FRONT), its range tolerance `tol`
    (m), and whether the step is inside the walk (`inside`); `framed` = the walk ended on a
    frame (consecutive returns on the line spanning `frame_m` along it); `frame_at` the
    frame's first step (n_steps when not framed); `dr` the return's range minus the line's
    along the beam (m; NaN without a return)."""

    beam: np.ndarray
    cls: np.ndarray
    tol: np.ndarray
    inside: np.ndarray
    framed: np.ndarray
    frame_at: np.ndarray
    dr: np.ndarray


def line_tolerance(g: ScanGeometry, t_line: np.ndarray, cos_inc: np.ndarray, n_sigma: float,
                   min_error_m: float, sigma_m: float, sigma_rel: float) -> np.ndarray:
    """Range tolerance (m) along a beam meeting a line at range `t_line`, incidence cos."""
    base = np.maximum(n_sigma * np.maximum(sigma_m, sigma_rel * t_line), min_error_m)
    return base / np.maximum(cos_inc, _COS_CAP)


def walk(g: ScanGeometry, lines: Lines, max_extent_m: float, frame_m: float,
         n_sigma: float, min_error_m: float, sigma_m: float, sigma_rel: float,
         first_steps: int = 48) -> Walks:
    """Walk each line from its anchor (see the module docstring). The anchor beam itself is
    not a step; steps go up to where the crossing point is `max_extent_m` along the line
    from the anchor's, at most half the scan. Most walks end within a few beams, so all are
    walked `first_steps` first and only those still going are walked on (the same walks)."""
    args = (max_extent_m, frame_m, n_sigma, min_error_m, sigma_m, sigma_rel)
    w, want = _walk(g, lines, *args, first_steps)
    more = w.inside[:, -1] & (want > w.cls.shape[1]) if lines.size else np.zeros(0, bool)
    if not more.any():
        return w
    w2, _ = _walk(g, lines.take(more), *args, g.n)
    width = w2.cls.shape[1]
    fill = {"beam": -1, "cls": NONE, "tol": np.nan, "inside": False, "dr": np.nan}
    out = {}
    for f, v in fill.items():
        a = getattr(w, f)
        full = np.full((a.shape[0], width), v, dtype=a.dtype)
        full[:, : a.shape[1]] = a
        full[more] = getattr(w2, f)
        out[f] = full
    framed = w.framed.copy()
    framed[more] = w2.framed
    frame_at = np.where(w.framed, w.frame_at, width)
    frame_at[more] = w2.frame_at
    return Walks(out["beam"], out["cls"], out["tol"], out["inside"], framed, frame_at,
                 out["dr"])


def _walk(g: ScanGeometry, lines: Lines, max_extent_m: float, frame_m: float,
          n_sigma: float, min_error_m: float, sigma_m: float, sigma_rel: float,
          k_cap: int) -> tuple[Walks, np.ndarray]:
    """The walks up to `k_cap` steps, and how many steps each would take at most."""
    m = lines.size
    n = g.n
    ainc = abs(g.inc)
    ca = np.cos(g.th[lines.anchor] - lines.alpha)
    tau_a = lines.d * np.tan(g.th[lines.anchor] - lines.alpha)
    # bearing (relative to the normal) of the farthest crossing the walk may reach
    lim = np.where(lines.step * np.sign(g.inc) > 0,
                   np.arctan2(tau_a + max_extent_m, lines.d),
                   np.arctan2(tau_a - max_extent_m, lines.d))
    rel_a = np.arctan2(np.sin(g.th[lines.anchor] - lines.alpha), ca)
    want = np.ceil(np.abs(lim - rel_a) / max(ainc, 1e-12)).astype(np.int64) if m else \
        np.zeros(0, np.int64)
    want = np.minimum(want, n // 2)
    k_max = int(min(max(int(want.max()) if m else 0, 1), n // 2, k_cap))
    k = np.arange(1, k_max + 1)
    raw = lines.anchor[:, None] + lines.step[:, None] * k[None, :]
    if g.full:
        beam = np.mod(raw, n)
        in_scan = np.ones(raw.shape, dtype=bool)
    else:
        in_scan = (raw >= 0) & (raw < n)
        beam = np.where(in_scan, raw, 0)
    rel = g.th[beam] - lines.alpha[:, None]
    cos_b = np.cos(rel)
    kern = compiled()
    if kern is not None and m:
        # numpy's trigonometry, the rest in one pass per walk (the same operations)
        shape = (m, k_max)
        cls = np.empty(shape, dtype=np.int8)
        tol, dr = np.empty(shape), np.empty(shape)
        inside = np.empty(shape, dtype=bool)
        framed = np.empty(m, dtype=bool)
        frame_at = np.empty(m, dtype=np.int64)
        kern.scan_walk(beam, in_scan, cos_b, np.tan(rel), np.sin(rel),
                       np.ascontiguousarray(lines.d, dtype=np.float64), tau_a, want, g.r,
                       float(n_sigma), float(min_error_m), float(sigma_m), float(sigma_rel),
                       float(max_extent_m), float(frame_m), _COS_CAP, _COS_MEETS, cls, tol,
                       dr, inside, framed, frame_at)
        return Walks(np.where(in_scan, beam, -1), cls, tol, inside, framed, frame_at,
                     dr), want
    t_line = lines.d[:, None] / cos_b
    tau = lines.d[:, None] * np.tan(rel)
    meets = in_scan & (cos_b > _COS_MEETS) & (k[None, :] <= want[:, None]) \
        & (np.abs(tau - tau_a[:, None]) <= max_extent_m + 1e-9)
    tol = line_tolerance(g, np.where(meets, t_line, 0.0), cos_b, n_sigma, min_error_m,
                         sigma_m, sigma_rel)
    r = g.r[beam]
    dr = r - t_line
    cls = np.where(~np.isfinite(r), NONE,
                   np.where(dr > tol, BEYOND, np.where(dr < -tol, FRONT, ON)))
    cls = np.where(meets, cls, NONE).astype(np.int8)
    steps = np.arange(k_max)[None, :]
    # a frame: consecutive returns on the line reaching frame_m along it (a wall that
    # continues the line), each within the plain tolerance of the line across it (not
    # widened along a grazing beam), not a surface crossing it (its returns bunch at one
    # point)
    on = (cls == ON) & (np.abs(dr) * cos_b <= tol * np.maximum(cos_b, _COS_CAP))
    tau_p = np.where(on, r * np.sin(rel), 0.0)
    starts = on.copy()
    starts[:, 1:] &= ~on[:, :-1]
    run0 = np.maximum.accumulate(np.where(starts, steps, -1), axis=1)
    span = np.abs(tau_p - np.take_along_axis(tau_p, np.maximum(run0, 0), axis=1))
    hit = on & (span >= frame_m)
    frame_first = np.where(hit.any(axis=1), np.argmax(hit, axis=1), k_max)
    frame_at = np.where(frame_first < k_max,
                        run0[np.arange(m), np.minimum(frame_first, k_max - 1)], k_max)
    stop = (cls == FRONT) | ~meets
    stop_at = np.where(stop.any(axis=1), np.argmax(stop, axis=1), k_max)
    framed = frame_at < stop_at
    end = np.minimum(frame_at, stop_at)
    inside = steps < end[:, None]
    return Walks(np.where(in_scan, beam, -1), cls, tol, inside, framed, frame_at,
                 np.where(meets, dr, np.nan)), want


def first_step_class(g: ScanGeometry, lines: Lines, n_sigma: float, min_error_m: float,
                     sigma_m: float, sigma_rel: float, max_gap_beams: int,
                     min_depth_m: float) -> np.ndarray:
    """(n_lines,) class of the first return within max_gap_beams + 1 beams past each anchor
    (NONE when there is none or the beam does not meet the line), BEYOND only when it lies
    at least `min_depth_m` beyond the line: the cheap test that a line has something clearly
    behind it, before any walk (a surface seen at grazing incidence breaks into pieces whose
    noisy neighbours lie a few cm behind each other)."""
    n = g.n
    steps = np.arange(1, max_gap_beams + 2)
    raw = lines.anchor[:, None] + lines.step[:, None] * steps[None, :]
    if g.full:
        beam = np.mod(raw, n)
        ok = np.ones(raw.shape, dtype=bool)
    else:
        ok = (raw >= 0) & (raw < n)
        beam = np.where(ok, raw, 0)
    ok &= np.isfinite(g.r[beam])
    has = ok.any(axis=1)
    b = beam[np.arange(beam.shape[0]), np.argmax(ok, axis=1)]
    cos_b = np.cos(g.th[b] - lines.alpha)
    meets = has & (cos_b > _COS_MEETS)
    t_line = np.where(meets, lines.d / np.where(meets, cos_b, 1.0), 0.0)
    tol = line_tolerance(g, t_line, cos_b, n_sigma, min_error_m, sigma_m, sigma_rel)
    dr = np.where(meets, g.r[b] - t_line, 0.0)
    cls = np.where(dr > np.maximum(tol, min_depth_m), BEYOND,
                   np.where(dr < -tol, FRONT, ON))
    return np.where(meets, cls, NONE)
