"""Cross-modal reliability R_cross: agreement of the scan with a depth image.

For each valid beam i (angle theta_i = angle_min + i * angle_increment, range d_i):

1. p = (d cos theta, d sin theta, 0) in the laser frame is mapped into the camera's optical frame
   (z forward, x right, y down) with T_cam<-laser: p_cam = R p + t.
2. z = p_cam.z <= min_z: not comparable. Else u = fx x / z + cx, v = fy y / z + cy, rounded to the
   nearest pixel as floor(. + 0.5) (pixel centres at integer coordinates, ROS convention); a
   pixel outside the image: not comparable.
3. d_cam = median of the valid pixels in the depth_window x depth_window window centred there,
   clipped at the image border (16UC1: millimetres, 0 invalid; 32FC1: metres, 0 / NaN / inf /
   negative invalid). Even counts take the mean of the two middle values, as numpy.median does.
   No valid pixel: not comparable.
4. The beam agrees iff |z - d_cam| < agree_threshold (z is what a depth image stores).

``R_cross = n_agree / n_compare`` if ``n_compare >= n_min`` (and > 0), else 0 with reason
"few comparable". A depth frame or camera model that cannot be used gives R_cross = 0 with a
reason; nothing here raises on data.

Speed: the beam directions in the camera frame depend only on (N, angle_min, angle_increment),
the valid range interval and the extrinsic, so `CrossModalScorer` caches them and keeps only the
beams that can ever reach the image; the window median is a gather into an (n, w*w) block of
integer sort keys with every invalid pixel 0 (sorting first), one sort along the rows, and a
pick at the middle of each row's valid count.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..params import CrossModalParams, GeometricParams
from ..types import CameraModel, DepthFrame, Scan, Transform
from .geometric import effective_limits, scan_problem, score_geometric
from .kernels import compiled

__all__ = [
    "Comparison",
    "CrossModalScorer",
    "CrossResult",
    "camera_problem",
    "comparison_result",
    "depth_problem",
    "score_cross_modal",
    "window_median",
]

ENCODINGS = ("16UC1", "32FC1")

REASON_CAMERA = "bad camera model"
REASON_EXTRINSIC = "bad extrinsic"
REASON_ENCODING = "unknown encoding"
REASON_SIZE = "depth size mismatch"
REASON_DTYPE = "depth dtype mismatch"
REASON_SCAN = "scan unusable"
REASON_FEW = "few comparable"

_CACHE_SIZE = 8
# native-endian dtypes the compiled kernels take; anything else runs on the numpy path
_KERNEL_RANGES = (np.dtype(np.float32), np.dtype(np.float64))
_KERNEL_PIXELS = (np.dtype(np.uint16), np.dtype(np.float32), np.dtype(np.float64))
_ANY_RANGE = (0.0, math.inf)


class CrossResult(NamedTuple):
    """R_cross for one (scan, depth frame) pair; `reason` is "" when it was computed normally."""

    r_cross: float
    n_compare: int
    n_agree: int
    reason: str = ""


@dataclass(frozen=True)
class Comparison:
    """Per-beam detail of the comparable beams (for analysis and tests).

    `beam` are indices into the scan, `z` the projected optical-axis depth (m), `d_cam` the window
    median (m), `row`/`col` the pixel, `agree` the agreement flags.
    """

    beam: np.ndarray
    row: np.ndarray
    col: np.ndarray
    z: np.ndarray
    d_cam: np.ndarray
    agree: np.ndarray


def camera_problem(camera: CameraModel | None, extrinsic: Transform | None) -> str:
    """Why (camera, extrinsic) cannot be used for projection, or ""."""
    if camera is None:
        return REASON_CAMERA
    k = camera.k
    try:
        w, h = int(camera.width), int(camera.height)
    except (TypeError, ValueError):
        return REASON_CAMERA
    if w <= 0 or h <= 0 or not np.all(np.isfinite(k)):
        return REASON_CAMERA
    if not (k[0, 0] > 0 and k[1, 1] > 0):
        return REASON_CAMERA
    if extrinsic is None:
        return REASON_EXTRINSIC
    m = extrinsic.matrix
    if not np.all(np.isfinite(m)):
        return REASON_EXTRINSIC
    r = m[:3, :3]
    if not np.allclose(r.T @ r, np.eye(3), atol=1e-6) or np.linalg.det(r) < 0:
        return REASON_EXTRINSIC
    return ""


def depth_problem(depth: DepthFrame, camera: CameraModel) -> str:
    """Why `depth` cannot be compared against `camera`'s model, or ""."""
    if depth.encoding not in ENCODINGS:
        return REASON_ENCODING
    img = depth.image
    if img.ndim == 3 and img.shape[2] == 1:
        img = img[:, :, 0]
    if img.ndim != 2 or img.shape != (int(camera.height), int(camera.width)):
        return REASON_SIZE
    kind, size = img.dtype.kind, img.dtype.itemsize
    if depth.encoding == "16UC1" and not (kind == "u" and size == 2):
        return REASON_DTYPE
    if depth.encoding == "32FC1" and not (kind == "f" and size in (4, 8)):
        return REASON_DTYPE
    return ""


_OFFSETS: dict[tuple[int, int], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}


def _offsets(window: int, width: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(dr, dc, flat offset dr * width + dc) of a window, row-major, cached."""
    key = (window, width)
    off = _OFFSETS.get(key)
    if off is None:
        h = window // 2
        dr, dc = np.meshgrid(np.arange(-h, h + 1), np.arange(-h, h + 1), indexing="ij")
        off = (dr.ravel(), dc.ravel(), (dr * width + dc).ravel())
        if len(_OFFSETS) > 64:
            _OFFSETS.clear()
        _OFFSETS[key] = off
    return off


_BAND_ROWS = 96  # copy a zero-padded band of rows when the windows span at most this many


def _gather(
    image: np.ndarray, rows: np.ndarray, cols: np.ndarray, window: int, invalid: float
) -> np.ndarray:
    """The (n, window^2) raw pixels of each window; pixels outside the image read `invalid`."""
    height, width = image.shape
    h = window // 2
    r0, r1 = int(rows.min()), int(rows.max())
    if r1 - r0 + window <= _BAND_ROWS:
        # The beams of a level laser land on a thin band of rows: copy it once into a buffer
        # with an `invalid` border, so no window needs clipping.
        bw = width + 2 * h
        band = np.full((r1 - r0 + 1 + 2 * h, bw), invalid, dtype=image.dtype)
        lo, hi = max(r0 - h, 0), min(r1 + h + 1, height)
        band[lo - (r0 - h):hi - (r0 - h), h:h + width] = image[lo:hi]
        _, _, off = _offsets(window, bw)
        centre = (rows - r0 + h) * bw + cols + h
        return band.reshape(-1).take(centre[:, None] + off)
    dr, dc, off = _offsets(window, width)
    flat_img = image.reshape(-1)
    if height < window or width < window:
        # tiny image: clip every pixel and mask the ones outside
        rr = rows[:, None] + dr
        cc = cols[:, None] + dc
        inside = (rr >= 0) & (rr < height) & (cc >= 0) & (cc < width)
        flat = np.clip(rr, 0, height - 1) * width + np.clip(cc, 0, width - 1)
        raw = flat_img.take(flat)
        raw[~inside] = invalid
        return raw
    # Shift windows that cross the border inwards so every index is inside the image, then
    # blank the pixels of a shifted window that are not in the true (clipped) window.
    rc = np.minimum(np.maximum(rows, h), height - 1 - h)
    cc = np.minimum(np.maximum(cols, h), width - 1 - h)
    raw = flat_img.take((rc * width + cc)[:, None] + off)
    shifted = np.flatnonzero((rc != rows) | (cc != cols))
    if shifted.size:
        sr = (rc[shifted] - rows[shifted])[:, None] + dr
        sc = (cc[shifted] - cols[shifted])[:, None] + dc
        outside = (np.abs(sr) > h) | (np.abs(sc) > h)
        sub = raw[shifted]
        sub[outside] = invalid
        raw[shifted] = sub
    return raw


_TABLES: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}


def _median_tables(window: int, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(lo, hi) position of the middle value(s) in a sorted row by its valid count, and the
    flat offset of each of n rows. Valid values sort last, so with c of them the middle ones
    sit at w2 - c + (c - 1) // 2 and w2 - c + c // 2; a row without any (c = 0) reads its own
    last entry, which the caller masks."""
    w2 = window * window
    tables = _TABLES.get(window)
    if tables is None or tables[2].shape[0] < n:
        c = np.arange(w2 + 1)
        first = w2 - np.maximum(c, 1)
        size = max(n, 4096)
        tables = (first + (c - 1) // 2 * (c > 0), first + c // 2, np.arange(size) * w2)
        _TABLES[window] = tables
    return tables[0], tables[1], tables[2][:n]


def _row_counts(mask: np.ndarray) -> np.ndarray:
    """Per-row count of an (n, k) bool mask (a small integer matmul beats sum(axis=1) here)."""
    k = mask.shape[1]
    dtype = np.uint8 if k < 256 else np.int64
    return mask.view(np.uint8) @ np.ones(k, dtype=dtype)


def window_median(
    image: np.ndarray, encoding: str, rows: np.ndarray, cols: np.ndarray, window: int
) -> tuple[np.ndarray, np.ndarray]:
    """Median (m) of the valid pixels in each window; returns (d_cam, has_valid_pixel).

    `image` is a 2-D depth image in `encoding` (16UC1 or 32FC1); `rows`/`cols` are int pixel
    centres inside it. Rows without a valid pixel get an arbitrary d_cam (check the mask).
    16UC1 takes the median in millimetres, then converts: (a + b) / 2000 for the two middle
    values a, b in mm (a == b for odd counts) is the correctly rounded median_mm / 1000.
    """
    n = rows.shape[0]
    if n == 0:
        return np.zeros(0), np.zeros(0, dtype=bool)
    # Sort keys are signed integers (the fastest numpy sort for these tiny, nearly sorted
    # rows) in which every invalid pixel is 0 and sorts before every valid one.
    if encoding == "16UC1":
        raw = _gather(image, rows, cols, window, 0)
        count = _row_counts(raw != 0)
        key = raw.astype(np.int32)
    else:
        raw = _gather(image, rows, cols, window, np.nan)
        ok = raw > 0
        ok &= raw < np.inf
        count = _row_counts(ok)
        # the bit patterns of positive IEEE floats order like the floats themselves
        as_int = np.int32 if raw.dtype.itemsize == 4 else np.int64
        key = np.where(ok, raw, raw.dtype.type(0)).view(as_int)
    key.sort(axis=1)
    lo_at, hi_at, row_start = _median_tables(window, n)
    flat = key.reshape(-1)
    a = flat.take(row_start + lo_at.take(count))
    b = flat.take(row_start + hi_at.take(count))
    if encoding != "16UC1":
        a, b = a.view(raw.dtype), b.view(raw.dtype)
    a = a.astype(np.float64)
    a += b  # lo == hi for odd counts, where (a + a) / 2 == a exactly
    a /= 2000.0 if encoding == "16UC1" else 2.0
    return a, count > 0


class CrossModalScorer:
    """R_cross for one camera model and extrinsic, with per-geometry caches."""

    def __init__(
        self,
        params: CrossModalParams | None,
        camera: CameraModel,
        extrinsic: Transform,
    ) -> None:
        self.params = params if params is not None else CrossModalParams()
        self.camera = camera
        self.extrinsic = extrinsic
        self.problem = camera_problem(camera, extrinsic)
        self._cache: dict[tuple[int, float, float, float, float], tuple[np.ndarray, ...]] = {}
        # the per-frame fast path (:meth:`_fast_args`): the last frame layout that passed
        # depth_problem, and the last geometry with its kernel arguments
        self._frame_ok: tuple[str, tuple[int, ...], np.dtype] | None = None
        self._last_key: tuple[int, float, float, float, float] | None = None
        self._last_args: tuple[object, ...] = ()
        self._consts = np.zeros(0)
        if not self.problem:
            t = extrinsic.translation
            self._tz = float(t[2])
            # u = fx x / z + cx with x = d dx + tx, folded into u = (d (fx dx) + fx tx) / z + cx;
            # +0.5 then truncation rounds to the nearest pixel for u >= 0.
            self._bu = camera.fx * float(t[0])
            self._bv = camera.fy * float(t[1])
            self._cu = camera.cx + 0.5
            self._cv = camera.cy + 0.5
            p = self.params
            # the kernels' scalar arguments in one array (see kernels_numba.cross_counts)
            self._consts = np.array([
                self._tz, self._bu, self._bv, self._cu, self._cv, float(p.min_z),
                int(camera.width), int(camera.height), int(p.depth_window),
                float(p.agree_threshold)], dtype=np.float64)

    def _geometry(
        self, n: int, angle_min: float, angle_increment: float, d_lo: float, d_hi: float
    ) -> tuple[np.ndarray, ...]:
        """Per-geometry constants over the beams that can ever be comparable.

        A valid beam has d in (d_lo, d_hi). Along a beam, z and the pixel coordinates are
        Moebius functions of d, monotone wherever z > 0, so the pixels a beam can reach lie in
        the box spanned by its two end points; beams whose box misses the image (by more than
        a pixel, for rounding) or that never get z > min_z are dropped once here. The exact
        test still runs per frame on the survivors.
        """
        key = (n, angle_min, angle_increment, d_lo, d_hi)
        geo = self._cache.get(key)
        if geo is None:
            theta = angle_min + np.arange(n) * angle_increment
            c, s = np.cos(theta), np.sin(theta)
            rot = self.extrinsic.rotation
            cam = self.camera
            dx = rot[0, 0] * c + rot[0, 1] * s
            dy = rot[1, 0] * c + rot[1, 1] * s
            dz = rot[2, 0] * c + rot[2, 1] * s
            au, av = cam.fx * dx, cam.fy * dy
            cand = self._reachable(dz, au, av, max(d_lo, 0.0), min(d_hi, 1e6))
            # the kernels take the three coefficient rows as one block (fewer arguments to
            # type on every call)
            coef = np.stack([dz[cand], au[cand], av[cand]])
            geo = (cand, coef[0], coef[1], coef[2], coef)
            if len(self._cache) >= _CACHE_SIZE:
                self._cache.clear()
            self._cache[key] = geo
        return geo

    def _reachable(
        self, dz: np.ndarray, au: np.ndarray, av: np.ndarray, d_lo: float, d_hi: float
    ) -> np.ndarray:
        """Indices of the beams that can project into the image for some d in [d_lo, d_hi]."""
        min_z, tz = self.params.min_z, self._tz
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            d_z = (min_z - tz) / dz  # where z crosses min_z
            lo = np.where(dz > 0, np.maximum(d_lo, d_z), d_lo)
            hi = np.where(dz < 0, np.minimum(d_hi, d_z), d_hi)
            ok = lo < hi
            ok &= ~((dz == 0) & (tz <= min_z))
            ends = []
            for d in (lo, hi):
                z = d * dz + tz
                u = (d * au + self._bu) / z + self._cu
                v = (d * av + self._bv) / z + self._cv
                ends.append((u, v))
        (u1, v1), (u2, v2) = ends
        w, h = self.camera.width, self.camera.height
        for a, b, size in ((u1, u2, w), (v1, v2, h)):
            miss = (np.maximum(a, b) < -1.0) | (np.minimum(a, b) > size + 1.0)
            ok &= ~miss | np.isnan(a) | np.isnan(b)  # undetermined ends: keep the beam
        return np.flatnonzero(ok)

    def _project(
        self, scan: Scan, valid: np.ndarray, d_range: tuple[float, float]
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(beam, row, col, z) of the valid beams that land in the image in front of it."""
        cand, dz, au, av, _ = self._geometry(
            scan.ranges.shape[0], float(scan.angle_min), float(scan.angle_increment),
            float(d_range[0]), float(d_range[1]))
        cam = self.camera
        d = scan.ranges.take(cand)
        # invalid beams (inf, NaN) and z <= 0 make garbage here that the mask below drops
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            z = d * dz
            z += self._tz
            u = d * au
            u += self._bu
            u /= z
            v = d * av
            v += self._bv
            v /= z
        u += self._cu
        v += self._cv
        m = valid.take(cand)
        m &= z > self.params.min_z
        m &= u >= 0.0
        m &= u < cam.width
        m &= v >= 0.0
        m &= v < cam.height
        idx = np.flatnonzero(m)
        return (cand[idx], v[idx].astype(np.intp), u[idx].astype(np.intp), z[idx])

    def _kernel_args(
        self, scan: Scan, valid: np.ndarray, depth: DepthFrame, d_range: tuple[float, float]
    ) -> tuple[object, tuple[object, ...]] | None:
        """The compiled kernel module and its arguments for this pair, or None to use numpy
        (no compiler, or dtypes the kernels are not built for)."""
        kern = compiled()
        if kern is None:
            return None
        ranges, img = scan.ranges, self._image(depth)
        if ranges.dtype not in _KERNEL_RANGES or img.dtype not in _KERNEL_PIXELS:
            return None
        if valid.dtype != np.bool_:
            return None
        cand, _, _, _, coef = self._geometry(
            ranges.shape[0], float(scan.angle_min), float(scan.angle_increment),
            float(d_range[0]), float(d_range[1]))
        return kern, (ranges, valid, cand, coef, img, self._consts, depth.encoding == "16UC1")

    def _fast_args(
        self, scan: Scan, valid: np.ndarray, depth: DepthFrame, d_range: tuple[float, float]
    ) -> tuple[object, tuple[object, ...]] | None:
        """:meth:`_kernel_args` for the common case with the checks of :meth:`_check` done by
        comparison with the last frame and geometry that passed them (a stream's frames
        share one layout and its scans one geometry), else None (then the full checks run).
        """
        if self.problem:
            return None
        kern = compiled()
        if kern is None:
            return None
        img = depth.image
        ranges = scan.ranges
        am, ai = scan.angle_min, scan.angle_increment
        ok = self._frame_ok
        if (ok is None or depth.encoding != ok[0] or img.shape != ok[1] or img.dtype is not ok[2]
                or ranges.ndim != 1 or ranges.dtype not in _KERNEL_RANGES
                or valid.dtype.kind != "b" or type(am) is not float or type(ai) is not float):
            return None
        n = ranges.shape[0]
        key = self._last_key
        if (key is None or n != key[0] or am != key[1] or ai != key[2] or valid.shape != (n,)
                or d_range[0] != key[3] or d_range[1] != key[4]):
            return None
        cand, coef, consts, mm = self._last_args
        return kern, (ranges, valid, cand, coef, img, consts, mm)

    def _remember(self, scan: Scan, depth: DepthFrame, d_range: tuple[float, float],
                  args: tuple[object, ...]) -> None:
        """After a frame passed every check: what :meth:`_fast_args` compares the next with."""
        img = depth.image
        if img.ndim != 2 or type(scan.angle_min) is not float:
            return
        if type(scan.angle_increment) is not float:
            return
        self._frame_ok = (depth.encoding, img.shape, img.dtype)
        self._last_key = (scan.ranges.shape[0], scan.angle_min, scan.angle_increment,
                          float(d_range[0]), float(d_range[1]))
        self._last_args = (args[2], args[3], args[5], args[6])  # cand, coef, consts, mm

    def _check(self, scan: Scan, valid: np.ndarray, depth: DepthFrame) -> str:
        if self.problem:
            return self.problem
        problem = depth_problem(depth, self.camera)
        if problem:
            return problem
        ranges = scan.ranges
        n = ranges.shape[0] if ranges.ndim == 1 else -1
        if n <= 0 or valid.shape != (n,) or ranges.dtype.kind not in "fiu":
            return REASON_SCAN
        if not (math.isfinite(float(scan.angle_min))
                and math.isfinite(float(scan.angle_increment))):
            return REASON_SCAN
        return ""

    def _image(self, depth: DepthFrame) -> np.ndarray:
        img = depth.image
        return img[:, :, 0] if img.ndim == 3 else img

    def compare(
        self,
        scan: Scan,
        valid: np.ndarray,
        depth: DepthFrame,
        d_range: tuple[float, float] = _ANY_RANGE,
    ) -> Comparison | str:
        """Per-beam comparison of the comparable beams, or the reason it cannot be made.

        `d_range` = (r_min, r_max) of the valid beams (the geometric limits) lets the geometry
        cache drop beams that can never reach the image; any superset is correct.
        """
        kern = self._fast_args(scan, valid, depth, d_range)
        if kern is None:
            problem = self._check(scan, valid, depth)
            if problem:
                return problem
            kern = self._kernel_args(scan, valid, depth, d_range)
            if kern is not None:
                self._remember(scan, depth, d_range, kern[1])
        if kern is not None:
            fn, args = kern
            beam, row, col, z, d_cam, agree = fn.cross_detail(*args)
            return Comparison(beam=beam, row=row, col=col, z=z, d_cam=d_cam, agree=agree)
        beam, row, col, z = self._project(scan, valid, d_range)
        d_cam, has = window_median(self._image(depth), depth.encoding, row, col,
                                   self.params.depth_window)
        if not has.all():
            beam, row, col, z, d_cam = beam[has], row[has], col[has], z[has], d_cam[has]
        agree = np.abs(z - d_cam) < self.params.agree_threshold
        return Comparison(beam=beam, row=row, col=col, z=z, d_cam=d_cam, agree=agree)

    def score(
        self,
        scan: Scan,
        valid: np.ndarray,
        depth: DepthFrame,
        d_range: tuple[float, float] = _ANY_RANGE,
    ) -> CrossResult:
        """R_cross of `depth` against `scan` (whose geometric valid mask is `valid`; `d_range`
        as in :meth:`compare`)."""
        fast = self._fast_args(scan, valid, depth, d_range)
        if fast is not None:
            n_compare, n_agree = fast[0].cross_counts(*fast[1])
            return _result(n_compare, n_agree, self.params.n_min)
        problem = self._check(scan, valid, depth)
        if problem:
            return CrossResult(0.0, 0, 0, problem)
        kern = self._kernel_args(scan, valid, depth, d_range)
        if kern is not None:
            fn, args = kern
            self._remember(scan, depth, d_range, args)
            n_compare, n_agree = fn.cross_counts(*args)
            return _result(n_compare, n_agree, self.params.n_min)
        _, row, col, z = self._project(scan, valid, d_range)
        d_cam, has = window_median(self._image(depth), depth.encoding, row, col,
                                   self.params.depth_window)
        agree = np.abs(z - d_cam) < self.params.agree_threshold
        agree &= has
        return _result(int(np.count_nonzero(has)), int(np.count_nonzero(agree)),
                       self.params.n_min)


def _result(n_compare: int, n_agree: int, n_min: int) -> CrossResult:
    """R_cross from the counts: n_agree / n_compare, or 0 with "few comparable" below n_min."""
    # tuple.__new__: CrossResult without its Python-level __new__ (once per depth frame)
    if n_compare == 0 or n_compare < n_min:
        return _new_result(CrossResult, (0.0, n_compare, n_agree, REASON_FEW))
    return _new_result(CrossResult, (n_agree / n_compare, n_compare, n_agree, ""))


_new_result = tuple.__new__


def comparison_result(comp: Comparison | str, params: CrossModalParams) -> CrossResult:
    """The R_cross of a per-beam comparison (`CrossModalScorer.compare`): identical to
    `CrossModalScorer.score` on the same scan and frame, so a caller that needs the beams
    (the per-beam agreement detector) compares once. A string is the reason it failed."""
    if isinstance(comp, str):
        return CrossResult(0.0, 0, 0, comp)
    return _result(int(comp.beam.shape[0]), int(np.count_nonzero(comp.agree)), params.n_min)


def score_cross_modal(
    scan: Scan,
    depth: DepthFrame,
    camera: CameraModel,
    extrinsic: Transform,
    params: CrossModalParams | None = None,
    valid: np.ndarray | None = None,
    geometric: GeometricParams | None = None,
) -> CrossResult:
    """One-shot R_cross (no caching across calls; use `CrossModalScorer` for streams).

    `valid` is the geometric valid mask; computed from `geometric` (GeometricParams, default
    paper values) when not given.
    """
    g = geometric if geometric is not None else GeometricParams()
    if valid is None:
        valid = score_geometric(scan, g)[1]
    d_range = _ANY_RANGE if scan_problem(scan, g) else effective_limits(scan, g)
    return CrossModalScorer(params, camera, extrinsic).score(scan, valid, depth, d_range)
