"""Cross-modal reliability R_cross: agreement of the scan with a depth image (SPEC 2.2).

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

Speed: the beam directions in the camera frame depend only on (N, angle_min, angle_increment)
and the extrinsic, so `CrossModalScorer` caches them and keeps only the beams that can ever lie
in front of the camera; the window median is a gather into an (n, w*w) block with invalid
pixels as +inf, one sort along the rows, and a pick at the middle of each row's valid count.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..params import CrossModalParams, GeometricParams
from ..types import CameraModel, DepthFrame, Scan, Transform
from .geometric import score_geometric

__all__ = [
    "Comparison",
    "CrossModalScorer",
    "CrossResult",
    "camera_problem",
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


@dataclass(frozen=True)
class CrossResult:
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
    if depth.encoding == "32FC1" and kind != "f":
        return REASON_DTYPE
    return ""


def _offsets(window: int) -> tuple[np.ndarray, np.ndarray]:
    h = window // 2
    dr, dc = np.meshgrid(np.arange(-h, h + 1), np.arange(-h, h + 1), indexing="ij")
    return dr.ravel(), dc.ravel()


def window_median(
    image: np.ndarray, encoding: str, rows: np.ndarray, cols: np.ndarray, window: int
) -> tuple[np.ndarray, np.ndarray]:
    """Median (m) of the valid pixels in each window; returns (d_cam, has_valid_pixel).

    `image` is a 2-D depth image in `encoding`; `rows`/`cols` are int pixel centres inside it.
    """
    height, width = image.shape
    dr, dc = _offsets(window)
    h = window // 2
    rr = rows[:, None] + dr
    cc = cols[:, None] + dc
    if rows.size and (rows.min() >= h and rows.max() < height - h
                      and cols.min() >= h and cols.max() < width - h):
        inside = None  # every window lies fully in the image: no clipping needed
        flat = rr * width + cc
    else:
        inside = (rr >= 0) & (rr < height) & (cc >= 0) & (cc < width)
        flat = np.clip(rr, 0, height - 1) * width + np.clip(cc, 0, width - 1)
    raw = image.reshape(-1).take(flat) if image.flags.c_contiguous else image.ravel().take(flat)
    if encoding == "16UC1":
        ok = raw != 0
        vals = raw / 1000.0
    else:
        vals = raw.astype(np.float64)
        ok = (vals > 0.0) & (vals < np.inf)
    if inside is not None:
        ok &= inside
    vals[~ok] = np.inf
    vals.sort(axis=1)
    count = np.count_nonzero(ok, axis=1)
    lo = np.maximum((count - 1) // 2, 0)[:, None]
    hi = (count // 2)[:, None]
    a = np.take_along_axis(vals, lo, axis=1)[:, 0]
    b = np.take_along_axis(vals, np.minimum(hi, vals.shape[1] - 1), axis=1)[:, 0]
    med = np.where(count % 2 == 1, a, (a + b) / 2.0)
    return med, count > 0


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
        self._cache: dict[tuple[int, float, float], tuple[np.ndarray, ...]] = {}

    def _geometry(self, n: int, angle_min: float, angle_increment: float) -> tuple[np.ndarray, ...]:
        key = (n, angle_min, angle_increment)
        geo = self._cache.get(key)
        if geo is None:
            theta = angle_min + np.arange(n) * angle_increment
            c, s = np.cos(theta), np.sin(theta)
            rot = self.extrinsic.rotation
            t = self.extrinsic.translation
            dx = rot[0, 0] * c + rot[0, 1] * s
            dy = rot[1, 0] * c + rot[1, 1] * s
            dz = rot[2, 0] * c + rot[2, 1] * s
            # z = d * dz + tz > min_z > = 0 is impossible for d > 0 when dz <= 0 and tz <= min_z;
            # those beams (behind the camera) are dropped once here instead of every frame.
            if t[2] > self.params.min_z:
                cand = np.arange(n)
            else:
                cand = np.flatnonzero(dz > 0)
            geo = (cand, dx[cand], dy[cand], dz[cand])
            if len(self._cache) >= _CACHE_SIZE:
                self._cache.clear()
            self._cache[key] = geo
        return geo

    def compare(self, scan: Scan, valid: np.ndarray, depth: DepthFrame) -> Comparison | str:
        """Per-beam comparison, or the reason it cannot be made."""
        if self.problem:
            return self.problem
        problem = depth_problem(depth, self.camera)
        if problem:
            return problem
        n = scan.ranges.shape[0] if scan.ranges.ndim == 1 else -1
        if n <= 0 or valid.shape != (n,):
            return REASON_SCAN
        amin, inc = float(scan.angle_min), float(scan.angle_increment)
        if not (math.isfinite(amin) and math.isfinite(inc)):
            return REASON_SCAN
        cand, dx, dy, dz = self._geometry(n, amin, inc)
        p = self.params
        t = self.extrinsic.translation
        keep = valid[cand]
        beam = cand[keep]
        d = scan.ranges[beam].astype(np.float64)
        z = d * dz[keep] + t[2]
        front = z > p.min_z
        if not front.all():
            beam, d, z = beam[front], d[front], z[front]
            dxk, dyk = dx[keep][front], dy[keep][front]
        else:
            dxk, dyk = dx[keep], dy[keep]
        x = d * dxk + t[0]
        y = d * dyk + t[1]
        cam = self.camera
        colf = np.floor(cam.fx * x / z + cam.cx + 0.5)
        rowf = np.floor(cam.fy * y / z + cam.cy + 0.5)
        inside = (colf >= 0) & (colf < cam.width) & (rowf >= 0) & (rowf < cam.height)
        beam, z = beam[inside], z[inside]
        col, row = colf[inside].astype(np.intp), rowf[inside].astype(np.intp)
        img = depth.image
        if img.ndim == 3:
            img = img[:, :, 0]
        d_cam, has = window_median(img, depth.encoding, row, col, p.depth_window)
        if not has.all():
            beam, row, col, z, d_cam = beam[has], row[has], col[has], z[has], d_cam[has]
        agree = np.abs(z - d_cam) < p.agree_threshold
        return Comparison(beam=beam, row=row, col=col, z=z, d_cam=d_cam, agree=agree)

    def score(self, scan: Scan, valid: np.ndarray, depth: DepthFrame) -> CrossResult:
        """R_cross of `depth` against `scan` (whose geometric valid mask is `valid`)."""
        comp = self.compare(scan, valid, depth)
        if isinstance(comp, str):
            return CrossResult(0.0, 0, 0, comp)
        n_compare = int(comp.beam.size)
        n_agree = int(np.count_nonzero(comp.agree))
        if n_compare == 0 or n_compare < self.params.n_min:
            return CrossResult(0.0, n_compare, n_agree, REASON_FEW)
        return CrossResult(n_agree / n_compare, n_compare, n_agree)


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
    if valid is None:
        valid = score_geometric(scan, geometric)[1]
    return CrossModalScorer(params, camera, extrinsic).score(scan, valid, depth)
