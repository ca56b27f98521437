"""Mirror ghosts by reflection symmetry within one scan.

A planar mirror returns the beam only near normal incidence; elsewhere it folds it, and the
LiDAR reports the folded path length: a point behind the mirror's plane, where the scene in
front of the mirror appears reflected. So in one scan, folded about the mirror's line, the
returns behind it land on surfaces the same scan sees directly (or behind them, hidden), and
never in space the scan sees to be empty.

Candidate lines (:mod:`.single_scan`) are of two kinds:

- a *framed gap*: a straight surface end (its last `min_line_m`, a clear jump of at least
  `min_depth_m` to the next return) whose line is met again, after a stretch of returns
  beyond it, by returns on it spanning `frame_m` (the wall the mirror hangs on, or its frame,
  on both sides). The mirror spans the gap; a doorway in a straight wall is the same shape,
  and its returns fold onto the robot's side, where nothing is;
- a *square-on patch*: the few returns of the mirror's face itself near normal incidence (half
  their span at most `cone_rad`), the line perpendicular to their middle bearing, with ghosts
  beyond it on both sides. A free-standing mirror has no frame, so its walk is open; the
  normal is refined by trying offsets within `angle_search_rad` (`angle_step_rad` apart) and
  keeping the one most folds match, when the middle bearing already matches
  `min_support_beams` folds.

A walk's returns beyond the line are folded about it. A fold *matches* when a direct return of
the scan lies within `match_n_sigma` x the two ranges' noise (at least the detection block's
`min_error_m`) of it along its bearing (+-1 beam), is *contradicted* when the scan's beams
there see past it (empty space where the reflected scene puts a surface), else is *hidden*.
Not judged: returns within the tolerance of the line (a fold that hardly moves a point proves
nothing); and a match is no evidence on a surface running within `square_rad` of the line's
normal (a wall square to the line folds onto itself, mirror or not), on the folded return's
own surface, or where that surface's direction (over `chord_m`) is unknown.

A line is a mirror when at least `min_support_beams` consecutive folds match over at least
`min_support_m` of ghost returns (a virtual surface matches fold after fold; coincidences come
one by one or bunch at a corner; any judged fold that does not match breaks the run) and
matches are at least `match_share` of the matched and contradicted folds (on an open walk, up
to its last match); a patch, when this holds on both of its sides (a corner's diagonal symmetry
folds one wall onto the other on one side only).
Its walk's matched, hidden and square-wall returns are then flagged: on an open
walk only up to the end of its last run of matches that long and its first two contradicted
folds in a row (past a free-standing mirror's edge the real walls fold onto themselves or
nowhere), and only on the scan's surfaces at least half of whose judged folds match (a ghost
surface is a virtual copy of one the scan sees).

A clean room has no returns beyond its walls. Beyond the end of an opaque wall a beam crosses
the wall's line outside the wall's extent (else the wall would have stopped it), which is why
a wall end needs the frame on the far side of the gap: only then did the beam cross the line
within the candidate's extent. A rectangular room is symmetric about its midlines, but none
of its returns lies behind a surface its beam crossed. What one scan cannot tell apart: a
doorway into a room that is the mirror image of the robot's own (every fold lands on a wall
the scan sees), and a mirror's ghosts of walls square to it, which coincide with the real
walls' continuation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from ...paramfields import param
from ..kernels import compiled
from ..session_map import is_session_map
from .base import DetectorResult, ScanContext
from .single_scan import (
    BEYOND,
    Lines,
    ScanGeometry,
    SingleScanCue,
    Walks,
    end_lines,
    first_step_class,
    jumps,
    patch_lines,
    walk,
)

if TYPE_CHECKING:
    pass

__all__ = ["ScanMirror", "ScanMirrorParams", "fold_match"]


@dataclass(frozen=True)
class ScanMirrorParams:
    """Single-scan mirror ghosts: the returns behind a candidate mirror line that, folded about
    it, land on surfaces the same scan sees directly (on in deployment; off in the paper)."""

    enabled: bool = param(False, source="on in the deployment profile: precise on every "
                          "simulated failure run, rare on real buildings; a first visit or a "
                          "robot standing still gives the evidence grid no motion",
                          doc="run the single-scan mirror-symmetry detector")
    when_map: bool = param(False, source="with a reference map the map-aware detectors decide",
                           doc="also run when a reference map is set")
    mask: bool = param(True, source="a folded return draws a phantom room behind the mirror",
                        doc="its flags join the per-beam mask")
    match_n_sigma: float = param(3.0, "-", "3 sigma of the two ranges' noise (ghost and direct)",
                                 lo=0.0, lo_open=True,
                                 doc="a folded return matches a direct one within this many "
                                     "sigma (at least detection.min_error_m)")
    min_support_m: float = param(0.2, "m", "[E] a virtual wall, not a coincidence: folds bunching "
                                 "at a corner within the tolerance span a few cm", lo=0.0,
                                 lo_open=True,
                                 doc="length of ghost returns whose folds match one after another "
                                     "that a mirror line needs")
    min_support_beams: int = param(6, "beams", "[E] 20 cm at 2 m is 3 beams of a 1 deg scanner: "
                                   "a few coincidences within the +-1 beam match", lo=1,
                                   doc="and how many such consecutive matched folds")
    match_share: float = param(0.8, "-", "[E] a mirror's folds never land in empty space; noise "
                               "and beam width leave a few", lo=0.0, hi=1.0,
                               doc="matched / (matched + contradicted) folds of a mirror line")
    square_rad: float = param(0.2618, "rad", "[E] 15 deg: a wall square to the mirror folds "
                              "onto itself, so matching it proves nothing", lo=0.0, hi=1.5,
                              doc="a fold landing on a surface within this of the line's normal "
                                  "is no evidence")
    min_line_m: float = param(0.3, "m", "[E] a wall end's direction to ~2 deg with 1 cm noise",
                              lo=0.0, lo_open=True,
                              doc="length of a surface end fitted as a candidate mirror's wall")
    straight_n_sigma: float = param(2.0, "-", "[E] RMS off the line of a flat surface is 1 sigma",
                                    lo=0.0, lo_open=True,
                                    doc="returns within this many sigma (RMS) of their line are "
                                        "straight")
    cone_rad: float = param(0.0873, "rad", "[E] 5 deg: a mirror returns within ~2 deg of normal "
                            "(the beam's own divergence and the noise widen it)", lo=0.0,
                            lo_open=True, hi=0.8,
                            doc="largest half-span of a mirror's square-on patch")
    angle_search_rad: float = param(0.0349, "rad", "[E] 2 deg: the middle bearing of a patch "
                                    "whose ends fall at random within the cone's soft edge",
                                    lo=0.0, hi=0.8,
                                    doc="a patch's normal is searched this far either side of its "
                                        "middle bearing")
    angle_step_rad: float = param(0.0175, "rad", "1 deg: a fold 1 m from the foot moves 3.5 cm "
                                  "per step, under the match tolerance", lo=0.0,
                                  doc="step of that search (0 = the middle bearing only)")
    chord_m: float = param(0.15, "m", "[E] 1 cm noise at both ends turns it by ~5 deg, a third "
                           "of square_rad", lo=0.0, lo_open=True,
                           doc="the chord a surface's direction is taken over")
    max_extent_m: float = param(3.0, "m", "[E] a wall mirror or a mirrored wardrobe door",
                                lo=0.0, lo_open=True,
                                doc="farthest a mirror is followed along its line from the "
                                    "candidate's end")
    frame_m: float = param(0.3, "m", "[E] a wall continuing the line; one crossing it at "
                           "more than ~20 deg keeps its returns within 5 cm of the line over "
                           "less", lo=0.0, lo_open=True,
                           doc="span along the line of consecutive returns on it that frame a gap")
    min_depth_m: float = param(0.15, "m", "[E] a ghost lies as far behind the mirror as its "
                               "surface lies in front of it; 3 sigma of a surface seen at grazing "
                               "incidence (its noise x3) is ~10 cm", lo=0.0,
                               doc="the first return past a candidate's end lies at least this far "
                                   "beyond its line")
    max_gap_beams: int = param(2, "beams", "[E] mirrors and glass drop some beams near normal",
                               lo=0, doc="beams without a return bridged within one surface")

UNJUDGED, MATCHED, HIDDEN, CONTRADICTED, SELF = 0, 1, 2, 3, 4


def fold_match(g: ScanGeometry, alpha: np.ndarray, d: np.ndarray, beam: np.ndarray,
               n_sigma: float, min_error_m: float, sigma_m: float, sigma_rel: float,
               range_max: float, square_rad: float, chord_m: float) -> np.ndarray:
    """Fold the returns of `beam` (any shape, each with its line `alpha`, `d` broadcast to
    it) about their lines and judge them against the scan's direct returns: UNJUDGED (not
    beyond the line by more than the tolerance), MATCHED, HIDDEN, CONTRADICTED (see the
    module docstring) or SELF: matched only where the direct surface runs within `square_rad`
    of the line's normal, its direction taken over `chord_m` (a wall square to the line folds
    onto itself, mirror or not: consistent, but no evidence), or on the folded return's own
    surface, or where that direction is unknown."""
    cos_square = math.cos(square_rad)
    r = g.r[beam]
    gx, gy = g.x[beam], g.y[beam]
    nx, ny = np.cos(alpha), np.sin(alpha)
    s = gx * nx + gy * ny - d
    qx, qy = gx - 2.0 * s * nx, gy - 2.0 * s * ny
    rq = np.hypot(qx, qy)
    sig_g = np.maximum(sigma_m, sigma_rel * r)
    sig_q = np.maximum(sigma_m, sigma_rel * rq)
    tol = np.maximum(n_sigma * np.sqrt(sig_g * sig_g + sig_q * sig_q), min_error_m)
    # the beam index of the folded point's bearing, counted from angle_min the way the scan
    # turns (either sense), so that bearings past +-pi of a partial scan are found too
    turn = np.mod((np.arctan2(qy, qx) - g.angle_min) * math.copysign(1.0, g.inc), 2.0 * math.pi)
    a = turn / abs(g.inc)
    if not g.full:      # past the scan's end: nearer its last beam or before its first
        period = 2.0 * math.pi / abs(g.inc)
        a = np.where(a > 0.5 * (g.n - 1 + period), a - period, a)
    j0 = np.rint(a).astype(np.int64)
    kern = compiled()
    if kern is not None:
        # the rest in one pass per fold (the same operations; numpy's trigonometry above)
        shape = j0.shape
        flat = [v.ravel() if v.shape == shape else np.broadcast_to(v, shape).ravel()
                for v in (j0, rq, tol, s, r, nx, ny, g.surface[beam])]
        out = np.empty(flat[0].shape, dtype=np.int8)
        kern.mirror_fold(*flat, g.r, g.x, g.y, g.surface, g.full, float(g.inc),
                         float(chord_m), cos_square, float(range_max), out)
        return out.reshape(shape)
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
        diff = np.where(fin, rj - rq, np.inf)
        closer = np.abs(diff) < best
        best = np.where(closer, np.abs(diff), best)
        best_j = np.where(closer, j, best_j)
        past &= fin & (diff > tol)
        seen |= fin
    matched = best <= tol
    tx, ty = g.tangent(chord_m, best_j)      # only at each fold's nearest direct return
    # no direction known, or the ghost's own surface: no evidence either
    square = ~(np.abs(tx * nx + ty * ny) < cos_square) \
        | (g.surface[best_j] == g.surface[beam])
    judged = np.isfinite(r) & (s > tol) & (rq < range_max)
    out = np.where(matched & ~square, MATCHED, np.where(matched, SELF,
                                            np.where(past & seen, CONTRADICTED, HIDDEN)))
    return np.where(judged, out, UNJUDGED).astype(np.int8)


def _first_last(keys: np.ndarray, vals: np.ndarray, size: int, fill: int
                ) -> tuple[np.ndarray, np.ndarray]:
    """The first and the last of `vals` per key (`keys` non-decreasing, `vals` increasing
    within a key: their minimum and maximum) as (size,) arrays; a key without any gets `fill`
    as its first and -1 as its last (ufunc.at's result without its per-element cost)."""
    first = np.full(size, fill, dtype=np.int64)
    last = np.full(size, -1, dtype=np.int64)
    if keys.size:
        new = np.ones(keys.size, dtype=bool)
        new[1:] = keys[1:] != keys[:-1]
        starts = np.flatnonzero(new)
        ends = np.append(starts[1:] - 1, keys.size - 1)
        first[keys[starts]] = vals[starts]
        last[keys[starts]] = vals[ends]
    return first, last


class ScanMirror(SingleScanCue):
    """The single-scan mirror-symmetry detector (see the module docstring).

    Per scan: `scan_mirror` = 1 - flagged share of valid beams, `n_scan_mirror` flagged
    beams, `scan_mirror_lines` lines found to be mirrors."""

    name = "scan_mirror"
    parameters = ScanMirrorParams  # detection.scan_mirror
    # what its flags mean, in summaries
    finding = "mirror ghosts (one scan: they fold onto what the scan sees)"
    finding_short = "fold"
    columns = ("n_scan_mirror", "scan_mirror_lines")
    column_docs: ClassVar[dict[str, str]] = {
        "scan_mirror": "1 - share of valid beams whose fold about a mirror line of this scan "
                       "lands on what the scan sees",
        "n_scan_mirror": "beams flagged as mirror ghosts by one scan's reflection symmetry",
        "scan_mirror_lines": "lines of this scan found to be mirrors",
    }


    @staticmethod
    def warm_up() -> None:
        """The geometry kernels, and this cue's fold and judging kernels (loaded only where
        a scan has a candidate line, which may be long after the first scan)."""
        SingleScanCue.warm_up()
        kern = compiled()
        if kern is None:
            return
        f, i = np.zeros(1), np.zeros(1, dtype=np.int64)
        kern.mirror_fold(i, f, f, f, f, f, f, i, f, f, f, i, True, 0.01, 0.15, 0.9, 10.0,
                         np.zeros(1, dtype=np.int8))
        kern.mirror_judge(np.zeros((1, 1), dtype=np.int8), i, i, 1, np.ones(1, dtype=bool),
                          np.ones(1, dtype=bool), i, f, f, i, 1, 0.2, 6, 0.8,
                          np.zeros(1, dtype=bool))

    def candidates(self, g: ScanGeometry) -> tuple[Lines, np.ndarray]:
        """The candidate lines with something beyond them, and the patch each belongs to (-1:
        a wall end; a patch's walk is open and its normal is searched)."""
        p, d = self.p, self.d
        left, right = jumps(g, p.max_gap_beams, p.min_depth_m)
        ends = end_lines(g, p.min_line_m, p.straight_n_sigma, left, right)
        patches, owner = patch_lines(g, 2, p.straight_n_sigma, 0.0, p.cone_rad,
                                     only=left & right)
        lines = Lines.concat([ends, patches])
        pid = np.concatenate([np.full(ends.size, -1, np.int64), owner.astype(np.int64)])
        if not lines.size:
            return lines, pid  # no candidate (most scans): nothing to class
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
        return lines.take(keep), pid[keep]

    def score(self, ctx: ScanContext) -> DetectorResult:
        if ctx.ref_map is not None and not self.p.when_map \
                and not is_session_map(ctx.ref_map):
            return DetectorResult(reason="map given")
        n = ctx.n_beams
        flags = np.zeros(n, dtype=bool)
        # beams without a return are NaN throughout: one errstate for the whole scan
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            g = self.geometry(ctx)
            lines, pid = self.candidates(g)
            found = 0
            if lines.size:
                flags, found = self.judge(g, lines, pid, float(ctx.limits[1]))
        nf = int(np.count_nonzero(flags))
        nv = max(int(np.count_nonzero(ctx.valid)), 1)
        return DetectorResult(score=1.0 - nf / nv, flags=flags,
                              values={"n_scan_mirror": float(nf),
                                      "scan_mirror_lines": float(found)})

    def judge(self, g: ScanGeometry, lines: Lines, pid: np.ndarray, range_max: float
              ) -> tuple[np.ndarray, int]:
        """Flags of the walks of `lines` (of patches `pid`, -1: a wall end) that are mirrors,
        and how many are."""
        p, d = self.p, self.d
        is_patch = pid >= 0
        w = walk(g, lines, p.max_extent_m, p.frame_m, d.n_sigma, d.min_error_m,
                 d.range_sigma_m, d.range_sigma_rel)
        # a wall end counts only across a framed gap: drop the others before any fold
        keep = is_patch | w.framed
        if not keep.all():
            lines, is_patch, pid = lines.take(keep), is_patch[keep], pid[keep]
            w = Walks(*(getattr(w, f)[keep] for f in ("beam", "cls", "tol", "inside", "framed",
                                                       "frame_at", "dr")))
        ci, _ = np.nonzero(w.inside & (w.cls == BEYOND))      # in walk order per line
        beam = w.beam[w.inside & (w.cls == BEYOND)]
        n_l, n_u = lines.size, beam.size
        flags = np.zeros(g.n, dtype=bool)
        if n_u == 0:
            return flags, 0
        # a patch's normal is known to about its middle bearing: try offsets around it (the
        # walk's beams barely change with them); a wall end's fit is kept as it is
        k_off = round(p.angle_search_rad / p.angle_step_rad) if p.angle_step_rad > 0 else 0
        offs = p.angle_step_rad * np.arange(-k_off, k_off + 1)
        n_h = offs.size
        fold_args = (p.match_n_sigma, d.min_error_m, d.range_sigma_m, d.range_sigma_rel,
                     range_max, p.square_rad, p.chord_m)
        # every line at its own normal first (a wall end's fit; a patch's middle bearing)
        mid = fold_match(g, lines.alpha[ci], lines.d[ci], beam, *fold_args)
        judged = np.broadcast_to(mid, (n_h, n_u)).copy()
        # the other offsets only for a patch whose middle bearing already matches
        # min_support_beams folds (a pane's see-through returns fold onto nothing)
        m0 = np.bincount(ci, mid == MATCHED, n_l)
        search = is_patch & (m0 >= p.min_support_beams)
        on = search[ci]
        if on.any() and n_h > 1:
            alpha = lines.alpha[ci[on]][None, :] + offs[:, None]
            judged[:, on] = fold_match(
                g, alpha, np.broadcast_to(lines.d[ci[on]], alpha.shape),
                np.broadcast_to(beam[on], alpha.shape), *fold_args)
        kern = compiled()
        if kern is not None:
            ns = max(int(g.surface.max()) + 1, 1)
            # (np.nonzero's rows are a strided view: contiguous, the warmed signature)
            found = kern.mirror_judge(judged, np.ascontiguousarray(ci), beam, n_l, is_patch,
                                      np.asarray(w.framed), pid, g.x, g.y, g.surface, ns,
                                      float(p.min_support_m), int(p.min_support_beams),
                                      float(p.match_share), flags)
            return flags, int(found)
        pos = np.arange(n_u)
        same = np.zeros(n_u, dtype=bool)
        same[:-1] = ci[:-1] == ci[1:]
        contra = judged == CONTRADICTED
        hh = np.repeat(np.arange(n_h), n_u)
        cc = np.tile(ci, n_h)
        # an open walk is judged up to its last match (past a free-standing mirror's edge
        # the folds of real walls land nowhere) and flagged only up to its first two
        # contradicted folds in a row before that
        key = hh * n_l + cc                     # non-decreasing along the flat entries
        fpos = np.tile(pos, n_h)
        mt = (judged == MATCHED).ravel()
        _, last = _first_last(key[mt], fpos[mt], n_h * n_l, -1)
        last = last.reshape(n_h, n_l)
        two = (contra & np.roll(contra, -1, axis=1) & same[None, :]).ravel()
        cut, _ = _first_last(key[two], fpos[two], n_h * n_l, n_u)
        cut = cut.reshape(n_h, n_l)
        open_walk = is_patch[ci][None, :]
        judged = np.where(open_walk & (pos[None, :] > last[:, ci]), UNJUDGED, judged)
        flaggable = ~open_walk | (pos[None, :] < cut[:, ci])
        m = np.bincount(key, (judged == MATCHED).ravel(), n_h * n_l).reshape(n_h, n_l)
        c = np.bincount(key, (judged == CONTRADICTED).ravel(), n_h * n_l).reshape(n_h, n_l)
        # a virtual surface matches fold after fold; coincidences come one by one: the
        # support is the longest run of matches (any judged fold that does not match breaks
        # it)
        brk = (judged == CONTRADICTED) | (judged == HIDDEN) | (judged == SELF) \
            | ~np.roll(same, 1)[None, :]
        # (its length along the ghosts, so that it means the same at any beam spacing)
        run_id = np.cumsum(brk.ravel())
        mflat = (judged == MATCHED).ravel()
        n_runs = int(run_id[-1]) + 1
        lo, hi = _first_last(run_id[mflat], fpos[mflat], n_runs, -1)
        has = hi >= 0
        gx, gy = g.x[beam], g.y[beam]
        lo_c, hi_c = np.where(has, lo, 0), np.where(has, hi, 0)
        span = np.where(has, np.hypot(gx[hi_c] - gx[lo_c], gy[hi_c] - gy[lo_c]), 0.0)
        n_match = np.bincount(run_id[mflat], minlength=n_runs)
        # long enough: min_support_m of ghosts and min_support_beams matches (a coarse
        # scanner's few beams span 20 cm far away, where a coincidence is cheap)
        long_run = (span >= p.min_support_m) & (n_match >= p.min_support_beams)
        has_long = np.zeros(n_h * n_l, dtype=bool)
        has_long[key[mflat & long_run[run_id]]] = True
        # an open walk is flagged up to the end of its last run that long
        lr = mflat & long_run[run_id]
        _, reach = _first_last(key[lr], fpos[lr], n_h * n_l, -1)
        reach = reach.reshape(n_h, n_l)
        ok = has_long.reshape(n_h, n_l) & (m >= p.match_share * (m + c))
        ok &= (is_patch | w.framed)[None, :]
        ok[1:, ~is_patch] = False                   # a wall end has one hypothesis
        score = np.where(ok, m, -1)
        best_h = np.argmax(score, axis=0)
        found = score[best_h, np.arange(n_l)] >= 0
        if is_patch.any():
            # a patch is a mirror's face only when its ghosts go on to both sides (a corner's
            # diagonal symmetry folds one wall onto the other on one side only)
            both = np.bincount(pid[is_patch & found], minlength=int(pid.max()) + 1)
            found &= ~is_patch | (both[np.maximum(pid, 0)] == 2)
        if not found.any():
            return flags, 0
        bh = best_h[ci]
        sel = judged[bh, pos]
        use = found[ci] & flaggable[bh, pos]
        use &= ~is_patch[ci] | (pos <= reach[bh, ci])
        hit = use & ((sel == MATCHED) | (sel == HIDDEN) | (sel == SELF))
        # and surface by surface: a ghost surface is a virtual copy of one the scan sees, at
        # least half of its judged folds match
        ns = max(int(g.surface.max()) + 1, 1)
        sk = ci * ns + g.surface[beam]
        mk = np.bincount(sk[hit & (sel == MATCHED)], minlength=n_l * ns)
        jk = np.bincount(sk[hit & (sel != HIDDEN)], minlength=n_l * ns)
        hit &= ((mk >= 1) & (2 * mk >= jk))[sk]
        flags[beam[hit]] = True
        return flags, int(np.count_nonzero(found))
