"""Mirror ghosts by reflection symmetry within one scan.

A planar mirror returns the beam only near normal incidence; elsewhere it folds it, and the
LiDAR reports the folded path length: a point behind the mirror's plane, where the scene in
front of the mirror appears reflected. So in one scan, folded about the mirror's line, the
returns behind it land on surfaces the same scan sees directly (or behind them, hidden), and
never in space the scan sees to be empty.

Candidate lines (:mod:`.single_scan`) are of two kinds:

- a *framed gap*: a straight surface end (its last `min_line_m`) whose line is met again,
  after a stretch of returns beyond it, by returns on it spanning `frame_m` (the wall the
  mirror hangs on, or its frame, on both sides). The mirror spans the gap; a doorway in a
  straight wall is the same shape, and its returns fold onto the robot's side where nothing
  is;
- a *square-on patch*: the few returns of the mirror's face itself near normal incidence
  (half their span at most `cone_rad`, returns clearly beyond its line on both sides: the
  ghosts), the line perpendicular to their middle bearing; a
  free-standing mirror has no frame, so its walk is open, and the normal is refined by trying
  offsets within `cone_rad` (`angle_step_rad` apart), keeping the one most folds match.

A walk's returns beyond the line are folded about it. A fold *matches* when a direct return of
the scan lies within `match_n_sigma` x the two ranges' noise (at least the detection block's
`min_error_m`) of it along its bearing (+-1 beam), is *contradicted* when the scan's beams
there see past it (empty space where the reflected scene puts a surface), else is hidden.
Returns within the tolerance of the line are not judged (a fold that hardly moves a point
proves nothing), and neither is a fold landing on a surface that runs within `square_rad` of
the line's normal: a wall square to the line folds onto itself, mirror or not. A line is a
mirror when at least `min_support` folds match and matches are at least `match_share` of the
matched and contradicted ones. Then its walk's returns are flagged surface by surface (the
scan's own surfaces): those of a surface at least half of whose judged folds match (a ghost
surface is a virtual copy of one the scan sees; a real surface met past a free-standing
mirror's edge folds onto itself or nowhere), on an open walk only up to the first two
contradicted folds in a row and its last match.

A clean room has no returns beyond its walls. Beyond the end of an opaque wall a beam crosses
the wall's line outside the wall's extent (else the wall would have stopped it), which is why
a wall end needs the frame on the far side of the gap: only then did the beam cross the line
within the candidate's extent. A rectangular room is symmetric about its midlines, but none
of its returns lies behind a surface its beam crossed.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from .base import DetectorResult, ScanContext, register
from .single_scan import (
    BEYOND,
    Lines,
    ScanGeometry,
    end_lines,
    first_step_class,
    patch_lines,
    scan_geometry,
    walk,
)

if TYPE_CHECKING:
    from ...params import Params

__all__ = ["ScanMirror", "fold_match"]

UNJUDGED, MATCHED, HIDDEN, CONTRADICTED, SELF = 0, 1, 2, 3, 4


def fold_match(g: ScanGeometry, alpha: np.ndarray, d: np.ndarray, beam: np.ndarray,
               n_sigma: float, min_error_m: float, sigma_m: float, sigma_rel: float,
               range_max: float, square_rad: float, chord_m: float) -> np.ndarray:
    """Fold the returns of `beam` (any shape, each with its line `alpha`, `d` broadcast to
    it) about their lines and judge them against the scan's direct returns: UNJUDGED (not
    beyond the line by more than the tolerance), MATCHED, HIDDEN, CONTRADICTED (see the
    module docstring) or SELF: matched only where the direct surface runs within `square_rad`
    of the line's normal, its direction taken over `chord_m` (a wall square to the line folds
    onto itself, mirror or not: consistent, but no evidence)."""
    cos_square = math.cos(square_rad)
    r = g.r[beam]
    th = g.th[beam]
    gx, gy = r * np.cos(th), r * np.sin(th)
    nx, ny = np.cos(alpha), np.sin(alpha)
    s = gx * nx + gy * ny - d
    qx, qy = gx - 2.0 * s * nx, gy - 2.0 * s * ny
    rq = np.hypot(qx, qy)
    sig_g = np.maximum(sigma_m, sigma_rel * r)
    sig_q = np.maximum(sigma_m, sigma_rel * rq)
    tol = np.maximum(n_sigma * np.sqrt(sig_g * sig_g + sig_q * sig_q), min_error_m)
    tx, ty = g.tangent(chord_m)
    a = (np.arctan2(qy, qx) - g.angle_min) / g.inc
    j0 = np.rint(a).astype(np.int64)
    n = g.n
    best = np.full(r.shape, np.inf)
    best_j = np.zeros(r.shape, dtype=np.int64)
    past = np.ones(r.shape, dtype=bool)
    seen = np.zeros(r.shape, dtype=bool)
    for dj in (-1, 0, 1):
        j = j0 + dj
        if g.full:
            j = np.mod(j, n)
            inside = np.ones(j.shape, dtype=bool)
        else:
            inside = (j >= 0) & (j < n)
            j = np.where(inside, j, 0)
        rj = g.r[j]
        fin = inside & np.isfinite(rj)
        with np.errstate(invalid="ignore"):
            diff = np.where(fin, rj - rq, np.inf)
        closer = np.abs(diff) < best
        best = np.where(closer, np.abs(diff), best)
        best_j = np.where(closer, j, best_j)
        past &= fin & (diff > tol)
        seen |= fin
    matched = best <= tol
    with np.errstate(invalid="ignore"):
        square = np.abs(tx[best_j] * nx + ty[best_j] * ny) >= cos_square
    judged = np.isfinite(r) & (s > tol) & (rq < range_max)
    out = np.where(matched & ~square, MATCHED, np.where(matched, SELF,
                                            np.where(past & seen, CONTRADICTED, HIDDEN)))
    return np.where(judged, out, UNJUDGED).astype(np.int8)


@register(lambda p: p.detection.scan_mirror.enabled)
class ScanMirror:
    """The single-scan mirror-symmetry detector (see the module docstring).

    Per scan: `scan_mirror` = 1 - flagged share of valid beams, `n_scan_mirror` flagged
    beams, `scan_mirror_lines` lines found to be mirrors."""

    name = "scan_mirror"
    columns = ("n_scan_mirror", "scan_mirror_lines")

    def __init__(self, params: Params) -> None:
        d = params.detection
        self.p = d.scan_mirror
        self.d = d
        self.masks = bool(self.p.mask)

    def reset(self) -> None:
        pass

    def geometry(self, ctx: ScanContext) -> ScanGeometry:
        sc, d = ctx.scan, self.d
        return scan_geometry(sc.ranges, ctx.valid, float(sc.angle_min),
                             float(sc.angle_increment), d.range_sigma_m, d.range_sigma_rel,
                             d.n_sigma, d.object_break_angle_rad, self.p.max_gap_beams)

    def candidates(self, g: ScanGeometry) -> tuple[Lines, np.ndarray]:
        """The candidate lines with something beyond them, and whether each is a patch (its
        walk is open and its normal is searched)."""
        p, d = self.p, self.d
        ends = end_lines(g, p.min_line_m, p.straight_n_sigma)
        patches, owner = patch_lines(g, 2, p.straight_n_sigma, 0.0, p.cone_rad)
        lines = Lines.concat([ends, patches])
        is_patch = np.concatenate([np.zeros(ends.size, bool), np.ones(patches.size, bool)])
        first = first_step_class(g, lines, d.n_sigma, d.min_error_m, d.range_sigma_m,
                                 d.range_sigma_rel, p.max_gap_beams, p.min_depth_m)
        keep = first == BEYOND
        if patches.size:
            # a patch stands clear of both neighbours (a surface's end piece has its own
            # surface on one side)
            pk = keep[ends.size:]
            both = np.zeros(int(owner.max()) + 1, dtype=np.int64)
            np.add.at(both, owner, pk.astype(np.int64))
            keep[ends.size:] = pk & (both[owner] == 2)
        return lines.take(keep), is_patch[keep]

    def score(self, ctx: ScanContext) -> DetectorResult:
        if ctx.ref_map is not None and not self.p.when_map:
            return DetectorResult(reason="map given")
        n = ctx.n_beams
        flags = np.zeros(n, dtype=bool)
        g = self.geometry(ctx)
        lines, is_patch = self.candidates(g)
        found = 0
        if lines.size:
            flags, found = self.judge(g, lines, is_patch, float(ctx.limits[1]))
        nf = int(np.count_nonzero(flags))
        nv = max(int(np.count_nonzero(ctx.valid)), 1)
        return DetectorResult(score=1.0 - nf / nv, flags=flags,
                              values={"n_scan_mirror": float(nf),
                                      "scan_mirror_lines": float(found)})

    def judge(self, g: ScanGeometry, lines: Lines, is_patch: np.ndarray, range_max: float
              ) -> tuple[np.ndarray, int]:
        """Flags of the walks of `lines` that are mirrors, and how many are."""
        p, d = self.p, self.d
        # a patch's normal is known to within its half-span: try offsets across it
        offs = np.arange(-p.cone_rad, p.cone_rad + 1e-12, p.angle_step_rad) \
            if p.angle_step_rad > 0 else np.zeros(1)
        parts, owner = [lines.take(~is_patch)], [np.flatnonzero(~is_patch)]
        pi = np.flatnonzero(is_patch)
        for o in offs:
            if pi.size:
                pl = lines.take(pi)
                parts.append(Lines(pl.alpha + o, pl.d * 1.0, pl.anchor, pl.step))
                owner.append(pi)
        cand = Lines.concat(parts)
        own = np.concatenate(owner)
        hyp_patch = is_patch[own]
        w = walk(g, cand, p.max_extent_m, p.frame_m, d.n_sigma, d.min_error_m,
                 d.range_sigma_m, d.range_sigma_rel)
        use = w.inside & (w.cls == BEYOND)
        beam = np.where(use, w.beam, 0)
        judged = fold_match(g, np.broadcast_to(cand.alpha[:, None], beam.shape),
                            np.broadcast_to(cand.d[:, None], beam.shape), beam,
                            p.match_n_sigma, d.min_error_m, d.range_sigma_m,
                            d.range_sigma_rel, range_max, p.square_rad,
                            p.min_line_m)
        judged = np.where(use, judged, UNJUDGED)
        contra = judged == CONTRADICTED
        # the open walk of a patch ends at the first two contradicted folds in a row
        two = np.zeros_like(contra)
        if contra.shape[1] > 1:
            two[:, :-1] = contra[:, :-1] & contra[:, 1:]
        cut = np.where(two.any(axis=1), np.argmax(two, axis=1), contra.shape[1])
        within = np.arange(contra.shape[1])[None, :] < cut[:, None]
        within = np.where(hyp_patch[:, None], within, True)
        judged = np.where(within, judged, UNJUDGED)
        # nor does it reach past its last match: beyond a free-standing mirror's edge the
        # beams meet real walls whose folds land behind the room's walls (hidden)
        mt = judged == MATCHED
        last_m = np.where(mt.any(axis=1), mt.shape[1] - np.argmax(mt[:, ::-1], axis=1), 0)
        upto = np.arange(mt.shape[1])[None, :] < last_m[:, None]
        judged = np.where(upto | ~hyp_patch[:, None], judged, UNJUDGED)
        m = np.count_nonzero(judged == MATCHED, axis=1)
        c = np.count_nonzero(judged == CONTRADICTED, axis=1)
        ok = (m >= p.min_support) & (m >= p.match_share * (m + c))
        ok &= np.where(hyp_patch, True, w.framed)
        # of a patch's normal offsets, the one with most matches speaks for it
        best = np.full(lines.size, -1, dtype=np.int64)
        score = np.where(ok, m, -1)
        order = np.lexsort((-score, own))
        firsts = np.ones(order.size, dtype=bool)
        firsts[1:] = own[order][1:] != own[order][:-1]
        win = order[firsts]
        best[own[win]] = np.where(score[win] >= 0, win, -1)
        chosen = best[best >= 0]
        flags = np.zeros(g.n, dtype=bool)
        if chosen.size:
            sel = judged[chosen]
            hit = (sel == MATCHED) | (sel == HIDDEN) | (sel == SELF)
            # a ghost surface is a virtual copy of one the scan sees: most of its folds
            # match; a real surface met past the mirror's edge folds onto itself or nowhere
            surf = g.surface[np.where(hit, w.beam[chosen], 0)]
            ns = max(int(g.surface.max()) + 1, 1)
            key = np.arange(chosen.size)[:, None] * ns + surf
            mt = np.bincount(key[hit & (sel == MATCHED)], minlength=chosen.size * ns)
            jd = np.bincount(key[hit & (sel != HIDDEN)], minlength=chosen.size * ns)
            ghost = (mt >= 1) & (2 * mt >= jd)
            hit &= ghost[key]
            flags[w.beam[chosen][hit]] = True
        return flags, int(chosen.size)

