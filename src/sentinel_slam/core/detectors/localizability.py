"""Localizability: does this scan fix the pose, or can it slide along some direction?

A scan can be perfectly valid and still leave a direction of the 2D pose (x, y, yaw)
unconstrained for scan matching: a long featureless corridor fixes the pose across the corridor
and in heading but not along it; a round room fixes the position but not the heading. This
detector measures it from the scan alone (no map, no previous scan needed), the way a
point-to-line ICP sees it.

Method (the degeneracy analysis of Zhang, Kaess & Singh, ICRA 2016, with the per-direction,
noise-filtered contributions of X-ICP, Tuna et al., T-RO 2023):

1. Surface patches. The scan is cut into blocks of beams spanning ``normal_span_m`` at the
   scan's mean range, or eight range sigmas if longer (a patch must spread along its line by
   twice its noise, length >= 2 sqrt(12) sigma, to have an orientation at all). Each block gets
   a total-least-squares line fit; it is a surface when it holds ``min_normal_points`` returns
   and its fit residual is within ``n_sigma`` range sigmas (a corner, an occlusion edge or
   clutter is not). Its normal's own noise follows from the fit: sigma_n = sigma_r /
   (sqrt(m var_along) (1 - sigma_r^2 / var_along)), the slope error of a line fit with the
   errors-in-variables inflation of a short patch.
2. Information. The point-to-line residual of a patch with centroid p and normal n under a
   small pose change (tx, ty, theta) is n.(tx, ty) + theta (p x n): J = (n_x, n_y, (p x n) / L),
   yaw expressed as the arc it moves points at the lever L (the scan's RMS range), so the three
   directions share one unit (metres). A patch of m returns weighs m / sigma_res^2 with
   sigma_res^2 = 2 sigma_r^2: matching one scan against another, both carry the sensor's range
   noise sigma_r = max(range_sigma_m, range_sigma_rel x range) (the datasheet's, shared with the
   other detectors). H = sum of w J J^T.
3. Filtered strength per direction v (X-ICP): only patches whose alignment a = J.v is larger
   than what their normal's noise could produce from a zero alignment count, |a| > tan(z
   sigma_n) |J_perp.v| (J_perp: the change of J when the normal turns). Without that filter
   the noise of estimated normals alone "constrains" a corridor along its axis. z is the
   Bonferroni bound for a ``false_alarm`` share of degenerate scans wrongly called constrained,
   over the scan's independent patches. Lambda(v) = sum of the surviving w a^2. The directions
   examined: the eigenvectors of H, those of its translation block alone (normal noise tilts
   the 3x3 ones towards the heading), and the x, y and yaw axes.
4. Decision against a stated tolerance, not a fitted threshold: the pose standard deviation
   along v implied by that information is 1 / sqrt(Lambda(v)) (Cramér-Rao, metres; for yaw
   metres of arc at L, i.e. tolerance / L radians). A direction is constrained when that is at
   most ``tolerance_m`` (default one 5 cm map cell: a pose error smaller than a cell does not
   show in the map). Strength of a direction = min(1, tolerance / std); the score is the
   weakest direction's strength (1 = every direction constrained; < 1 = degenerate).

Outputs: the score (column ``localizability``); ``loc_x``, ``loc_y``, ``loc_yaw``, the
strengths along the scan frame's axes and heading (each with the other two held); and
``degenerate_dir_deg``, the weak direction's axis in the scan frame in degrees, [-90, 90), when
the scan is degenerate in translation (NaN when constrained or when the weak direction is the
heading, then ``loc_yaw`` < 1 says so).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from statistics import NormalDist
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from ...errors import ParameterError
from ...paramfields import param
from .base import DetectorResult, ScanContext
from .registry import Output

if TYPE_CHECKING:
    from ...params import Params

__all__ = ["NAME", "Localizability", "LocalizabilityParams", "LocalizabilityResult", "degrades",
           "localizability", "result_of", "warm"]


@dataclass(frozen=True)
class LocalizabilityParams:
    """Localizability: whether a valid scan fixes every direction of the 2D pose. Off in the
    paper; the range noise and n_sigma are the detection block's."""

    enabled: bool = param(False, source="false = paper",
                          doc="score how well each scan constrains x, y and yaw for scan matching")
    tolerance_m: float = param(0.05, "m", "slam_toolbox's default map resolution (one cell)",
                               lo=0.0, lo_open=True,
                               doc="a direction is fixed when the pose std along it implied by the "
                                   "scan and the range noise is at most this (yaw: metres of arc "
                                   "at the scan's RMS range)")
    normal_span_m: float = param(0.2, "m", "[E] resolves a 0.25 m door jamb; a 1 cm-noise fit "
                                 "over 0.2 m gives a normal to a few degrees", lo=0.0, lo_open=True,
                                 doc="length of the surface patch each normal is fitted over")
    min_normal_points: int = param(4, "beams", "[E] two more than a line's two unknowns", lo=3,
                                   doc="returns a patch needs to give a normal")
    false_alarm: float = param(0.01, "-", "[E] 1 % of degenerate scans", lo=0.0, hi=1.0,
                               lo_open=True, hi_open=True,
                               doc="share of degenerate scans that normal noise may make look "
                                   "constrained (sets the per-normal significance bound)")
    degrade: bool = param(False, source="false: a degenerate scan is not wrong",
                          doc="a scan that does not fix its pose is at most DEGRADED, so the robot "
                              "leans on odometry; needs enabled")

    def __post_init__(self) -> None:
        if self.degrade and not self.enabled:
            raise ParameterError("parameter 'detection.localizability.degrade' is true but "
                                 "'detection.localizability.enabled' is false")


NAME = "localizability"
REASON_FEW = "too few surfaces"
_COLUMNS = ("loc_x", "loc_y", "loc_yaw", "degenerate_dir_deg")
_MIN_SURFACE_POINTS = 3  # fewer normals than pose dimensions cannot fix a 2D pose


class LocalizabilityResult:
    """Per-scan localizability (see the module docstring). Plain attributes, no arrays kept."""

    __slots__ = ("degenerate_dir_deg", "loc_x", "loc_y", "loc_yaw", "n_normals", "score",
                 "yaw_weak")

    def __init__(self, score: float, loc_x: float, loc_y: float, loc_yaw: float,
                 degenerate_dir_deg: float, yaw_weak: bool, n_normals: int) -> None:
        self.score = score
        self.loc_x = loc_x
        self.loc_y = loc_y
        self.loc_yaw = loc_yaw
        self.degenerate_dir_deg = degenerate_dir_deg
        self.yaw_weak = yaw_weak
        self.n_normals = n_normals

    @property
    def degenerate(self) -> bool:
        return self.score < 1.0


_NONE = LocalizabilityResult(0.0, 0.0, 0.0, 0.0, math.nan, False, 0)
_HALF_PI = 0.5 * math.pi
_EYE3 = np.eye(3)
_trig_cache: dict[tuple[int, float, float], tuple[np.ndarray, ...]] = {}


def _trig(n: int, angle_min: float, inc: float) -> tuple[np.ndarray, ...]:
    """cos, sin, cos^2, sin^2, cos sin of the beam angles (cached per scan geometry)."""
    key = (n, angle_min, inc)
    hit = _trig_cache.get(key)
    if hit is None:
        a = angle_min + np.arange(n) * inc
        c, s = np.cos(a), np.sin(a)
        if len(_trig_cache) > 16:
            _trig_cache.clear()
        hit = _trig_cache[key] = (c, s, c * c, s * s, c * s)
    return hit


def block_beams(mean_range_m: float, angle_increment: float, n: int, normal_span_m: float,
                min_normal_points: int, range_sigma_m: float, range_sigma_rel: float) -> int:
    """Beams per surface patch: those spanning, at the scan's mean range, `normal_span_m` or
    eight range sigmas if longer (a patch must spread along its line by twice its noise to be
    oriented: length >= 2 sqrt(12) sigma), at least `min_normal_points`, at most a third of the
    scan."""
    sigma = max(range_sigma_m, range_sigma_rel * mean_range_m)
    span = max(normal_span_m, 8.0 * sigma) / max(mean_range_m * abs(angle_increment), 1e-9)
    return int(max(min_normal_points, min(math.ceil(span), max(n // 3, 1))))


def _candidate_directions(h: np.ndarray) -> np.ndarray:
    """Unit directions (rows, scaled pose space) whose filtered information is examined: the
    eigenvectors of the 3x3 information, those of its translation block alone (yaw held), and
    the x, y and yaw axes (last three, in that order). Normal noise tilts the 3x3 eigenvectors
    towards the well-constrained heading, so the pure-translation ones are needed to find a
    corridor's axis."""
    _, vecs = np.linalg.eigh(h)
    t = 0.5 * math.atan2(2.0 * h[0, 1], h[0, 0] - h[1, 1])  # strong translation axis
    ct, st = math.cos(t), math.sin(t)
    trans = np.array(((ct, st, 0.0), (-st, ct, 0.0)))
    return np.concatenate((vecs.T, trans, _EYE3))


def kernels():
    """The compiled loops when the package's kernel switch allows numba, else None."""
    from ..kernels import compiled

    if compiled() is None:
        return None
    from . import localizability_numba

    return localizability_numba


def _patches_numpy(ranges, valid, cos_a, sin_a, cc, ss, cs, b, sigma_m, sigma_rel, n_sigma,
                   min_points) -> tuple[int, np.ndarray]:
    """Line fit of every block of `b` beams (see :func:`.localizability_numba.patches`)."""
    n = int(ranges.shape[0])
    nb = -(-n // b)
    r = np.where(valid, ranges, 0.0)
    # One row per sum of the patch line fit; invalid beams have r = 0 and add nothing.
    buf = np.zeros((6, nb * b))
    buf[0, :n] = valid
    np.multiply(r, cos_a, out=buf[1, :n])
    np.multiply(r, sin_a, out=buf[2, :n])
    r2 = r * r
    np.multiply(r2, cc, out=buf[3, :n])
    np.multiply(r2, ss, out=buf[4, :n])
    np.multiply(r2, cs, out=buf[5, :n])
    sums = buf.reshape(6, nb, b).sum(axis=2)
    sums = sums[:, sums[0] >= min_points]
    m = sums[0]
    mx, my = sums[1] / m, sums[2] / m
    cxx = sums[3] / m - mx * mx
    cyy = sums[4] / m - my * my
    cxy = sums[5] / m - mx * my
    half_tr = 0.5 * (cxx + cyy)
    root = np.sqrt(0.25 * (cxx - cyy) ** 2 + cxy * cxy)
    lam_s = half_tr - root           # variance across the fitted line (fit residual)
    lam_b = half_tr + root           # spread along it
    sig = np.maximum(sigma_m, sigma_rel * np.hypot(mx, my))
    var_r = sig * sig
    # Normal = eigenvector of the smaller eigenvalue; of its two algebraic forms take the
    # better conditioned one.
    ax, ay = cxy, lam_s - cxx
    bx, by = lam_s - cyy, cxy
    pick_a = ax * ax + ay * ay >= bx * bx + by * by
    nx = np.where(pick_a, ax, bx)
    ny = np.where(pick_a, ay, by)
    norm = np.hypot(nx, ny)
    # A patch is a surface when it fits a line within the noise, and long enough to orient
    # one: spread along it less than twice its noise gives a normal at random.
    ok = (lam_s <= n_sigma * n_sigma * var_r) & (lam_b >= 4.0 * var_r) & (norm > 0.0)
    norm, lam_b, sig = norm[ok], lam_b[ok], sig[ok]
    # Slope error of the fit, with the errors-in-variables inflation of a total least-squares
    # line whose noise is not small against its spread.
    sig_n = sig / (np.sqrt(m[ok] * lam_b) * (1.0 - sig * sig / lam_b))
    out = np.stack((m[ok], mx[ok], my[ok], nx[ok] / norm, ny[ok] / norm, sig, sig_n))
    return int(out.shape[1]), out


def _information_numpy(pat: np.ndarray):
    """Jacobians, their normal-angle derivatives, weights and the 3x3 information of the
    patches: J = (n_x, n_y, (p x n) / L), yaw as the arc at the lever L = the RMS range."""
    m, mx, my, nx, ny, sig = pat[:6]
    w = m * 0.5 / (sig * sig)  # m points of 1 / sigma_res^2, sigma_res^2 = 2 sigma_r^2
    lever = math.sqrt(float(np.dot(m, mx * mx + my * my)) / float(m.sum()))
    jac = np.stack((nx, ny, (mx * ny - my * nx) / lever))
    jac_perp = np.stack((-ny, nx, (mx * nx + my * ny) / lever))  # d jac / d normal angle
    return jac, jac_perp, w, (jac * w) @ jac.T


def _strengths_numpy(jac, jac_perp, w, sig_n, dirs, z, tolerance_m) -> np.ndarray:
    """Filtered information along each row of `dirs` -> min(1, tolerance sqrt(lambda))."""
    a = dirs @ jac
    a_perp = dirs @ jac_perp
    bound = z * sig_n
    # |a| beyond what a normal turned by z sigma_n can produce from a zero alignment.
    strong = np.abs(a) > np.tan(np.minimum(bound, _HALF_PI)) * np.abs(a_perp)
    strong &= bound < _HALF_PI
    lam = np.where(strong, a * a, 0.0) @ w
    return np.minimum(1.0, tolerance_m * np.sqrt(lam))


def localizability(
    ranges: np.ndarray,
    valid: np.ndarray,
    angle_min: float,
    angle_increment: float,
    *,
    range_sigma_m: float,
    range_sigma_rel: float,
    tolerance_m: float,
    normal_span_m: float,
    min_normal_points: int,
    n_sigma: float,
    false_alarm: float,
) -> LocalizabilityResult:
    """Localizability of one scan (vectorised; the module docstring gives the method).

    Args:
        ranges: (N,) ranges in metres as received.
        valid: (N,) bool, the geometric validity of each beam.
        angle_min: angle of beam 0 in radians.
        angle_increment: angle between beams in radians.
        range_sigma_m: range noise floor (m).
        range_sigma_rel: range noise as a share of the range.
        tolerance_m: the pose standard deviation (m; metres of arc for yaw) still "fixed".
        normal_span_m: length of the surface patch fitted for each normal (m).
        min_normal_points: returns a patch needs to give a normal.
        n_sigma: a patch whose fit residual exceeds n_sigma x the range noise is no surface.
        false_alarm: share of degenerate scans the normal-noise filter may call constrained.

    Returns:
        The score, per-axis strengths and the degenerate direction.
    """
    n = int(ranges.shape[0])
    if n < _MIN_SURFACE_POINTS or not (math.isfinite(angle_increment) and angle_increment):
        return _NONE
    v = np.asarray(valid, dtype=bool)
    n_valid = int(np.count_nonzero(v))
    if n_valid < min_normal_points:
        return _NONE
    c, s, cc, ss, cs = _trig(n, float(angle_min), float(angle_increment))
    mean_r = float(np.dot(np.where(v, ranges, 0.0), np.ones(n))) / n_valid
    b = block_beams(mean_r, angle_increment, n, normal_span_m, min_normal_points,
                    range_sigma_m, range_sigma_rel)
    kern = kernels()
    if kern is not None and ranges.dtype in (np.float32, np.float64):
        k, pat = kern.patches(ranges, v, c, s, b, range_sigma_m, range_sigma_rel, n_sigma,
                              min_normal_points)
        if k < _MIN_SURFACE_POINTS:
            return _NONE
        jac, jac_perp, w, h = kern.information(k, pat)
        sig_n = pat[6, :k]
    else:
        kern = None
        k, pat = _patches_numpy(ranges, v, c, s, cc, ss, cs, b, range_sigma_m,
                                range_sigma_rel, n_sigma, min_normal_points)
        if k < _MIN_SURFACE_POINTS:
            return _NONE
        jac, jac_perp, w, h = _information_numpy(pat)
        sig_n = pat[6]
    dirs = _candidate_directions(h)
    z = NormalDist().inv_cdf(1.0 - false_alarm / (2.0 * k))
    if kern is not None:
        strength = kern.strengths(jac, jac_perp, w, sig_n, dirs, z, tolerance_m)
    else:
        strength = _strengths_numpy(jac, jac_perp, w, sig_n, dirs, z, tolerance_m)
    weak = int(np.argmin(strength))
    score = float(strength[weak])
    wv = dirs[weak]
    yaw_weak = bool(wv[2] * wv[2] > 0.5)
    deg = math.nan
    if score < 1.0 and not yaw_weak:
        deg = (math.degrees(math.atan2(wv[1], wv[0])) + 90.0) % 180.0 - 90.0
    return LocalizabilityResult(score, float(strength[-3]), float(strength[-2]),
                                float(strength[-1]), deg, yaw_weak and score < 1.0, k)


class Localizability:
    """Detector plugin: geometric localizability of each scan (flags no beams, never masks)."""

    name: ClassVar[str] = NAME
    parameters = LocalizabilityParams  # detection.localizability
    columns: ClassVar[tuple[str, ...]] = _COLUMNS
    column_docs: ClassVar[dict[str, str]] = {
        "localizability": "weakest direction's strength (1 = the scan fixes every direction)",
        "loc_x": "strength along the scan frame's x",
        "loc_y": "strength along the scan frame's y",
        "loc_yaw": "strength in heading",
        "degenerate_dir_deg": "the weak direction in the scan frame, degrees [-90, 90) (empty "
                              "when constrained or the heading is weak)",
    }
    # /sentinel/localizability: the scan score per scored scan
    outputs: ClassVar[tuple[Output, ...]] = (Output(NAME, "topics.localizability"),)
    caps_gate: ClassVar[bool] = True  # with `degrade`: a degenerate scan is at most DEGRADED
    masks = False

    def __init__(self, params: Params) -> None:
        d = params.detection
        lp = d.localizability
        self._degrade = bool(lp.degrade)
        self._kw = {
            "range_sigma_m": d.range_sigma_m, "range_sigma_rel": d.range_sigma_rel,
            "tolerance_m": lp.tolerance_m, "normal_span_m": lp.normal_span_m,
            "min_normal_points": lp.min_normal_points, "n_sigma": d.n_sigma,
            "false_alarm": lp.false_alarm,
        }

    def reset(self) -> None:
        """Stateless: every scan is judged on its own."""

    def caps(self, result: DetectorResult) -> bool:
        """With `degrade`: the scan was scored and does not fix its pose."""
        return self._degrade and result.score < 1.0

    @staticmethod
    def status_text(result: DetectorResult) -> str:
        """Its part of the live node's status line, from the last scan it scored."""
        free = result.values.get("degenerate_dir_deg", math.nan)
        return f"localizability {result.score:.2f}" + (
            "" if result.score >= 1.0 else
            f" (free along {free:.0f} deg)" if math.isfinite(free) else " (heading free)")

    @staticmethod
    def warm_up() -> None:
        """The compiled loops, loaded ahead of the first scan (the module's :func:`warm`)."""
        warm()

    def evaluate(self, ctx: ScanContext) -> LocalizabilityResult:
        s = ctx.scan
        return localizability(s.ranges, ctx.valid, s.angle_min, s.angle_increment, **self._kw)

    def score(self, ctx: ScanContext) -> DetectorResult:
        res = self.evaluate(ctx)
        return DetectorResult(
            score=res.score,
            values={"loc_x": res.loc_x, "loc_y": res.loc_y, "loc_yaw": res.loc_yaw,
                    "degenerate_dir_deg": res.degenerate_dir_deg},
            reason=REASON_FEW if res.n_normals < _MIN_SURFACE_POINTS else "",
        )


def result_of(detection: Any) -> DetectorResult | None:
    """The localizability result among a verdict's detector results (None: not computed)."""
    return detection.get(NAME) if isinstance(detection, Mapping) else None


def degrades(detection: Any) -> bool:
    """True when the scan was scored and does not fix its pose (the gate option)."""
    res = result_of(detection)
    return res is not None and res.score < 1.0


def warm() -> None:
    """Compile (or load from the disk cache) the compiled loops for the signatures real scans
    have (float32 ranges, writable or read-only), so the first scan does not wait."""
    if kernels() is None:
        return
    inc = 2.0 * math.pi / 64
    a = np.arange(64) * inc
    # a 2 m x 1 m box around the sensor: enough surfaces for every stage to run
    with np.errstate(divide="ignore"):
        r = np.minimum(np.abs(1.0 / np.cos(a)), np.abs(0.5 / np.sin(a)))
    for readonly in (False, True):
        ranges = r.astype(np.float32)
        ranges.flags.writeable = not readonly
        localizability(ranges, np.isfinite(ranges), 0.0, inc, range_sigma_m=0.01,
                       range_sigma_rel=0.01, tolerance_m=0.05, normal_span_m=0.05,
                       min_normal_points=3, n_sigma=3.0, false_alarm=0.01)
