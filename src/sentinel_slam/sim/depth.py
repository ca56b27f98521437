"""Depth-camera presets and 2.5D depth rendering.

Walls are vertical slabs (base..height) standing on an infinite floor. For a level pinhole camera
every pixel of one image column shares one azimuth, so each column is one 2D ray: the walls it
crosses become depth layers (constant forward depth z per column), each covering the rows whose
3D rays pass the wall between its base and top; the floor fills the rows below the horizon
(z = h fy / (v - cy)); rows above everything see nothing (0 = invalid). Layers are painted far to
near over the floor (a painter's algorithm, exact for vertical slabs).

Materials act per layer and per patch of `patch_px` columns (one random draw per patch, so holes
and see-through regions are spatially coherent as on a real stereo camera): transmit removes the
layer (the rows see what lies behind), drop paints 0, scatter a spurious depth in front, specular
shows the folded scene (the wall the reflected ray meets, at the unfolded path length, clipped to
the mirror's rows; the floor of the virtual scene below it).

Noise: sigma_z = z^2 * subpixel / (fx * baseline) (Keselman et al. 2017), times the surface's band
factor. Normals are drawn from a per-run bank with a random offset per frame (a fresh 848x480
normal image per frame would cost more than rendering it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..types import CameraModel
from .geometry import cast_all, incidence, reflect
from .kernels import compiled
from .trace import trace_rays

__all__ = ["DEPTH_PRESETS", "DepthRenderer", "DepthSpec"]


@dataclass(frozen=True)
class DepthSpec:
    """A depth camera as its ROS driver presents it (16UC1 millimetres, 0 = invalid)."""

    name: str
    width: int
    height: int
    hfov_deg: float
    vfov_deg: float
    fps: float
    min_z_m: float
    max_z_m: float
    baseline_m: float
    subpixel: float
    band: str
    patch_px: int
    frame: str = "camera_depth_optical_frame"
    source: str = ""

    def camera(self) -> CameraModel:
        return CameraModel.from_fov(self.width, self.height, math.radians(self.hfov_deg),
                                    math.radians(self.vfov_deg), frame=self.frame)


_D435 = ("D435i depth: 87 x 58 deg FOV, 16UC1 mm 0 = invalid (realsense-ros, REP 118), baseline "
         "50 mm, subpixel 0.08 [S Keselman 2017; subpixel E], Min-Z ~0.17-0.2 m at 848x480 [D], "
         "30 fps, frame camera_depth_optical_frame [S notes]")

DEPTH_PRESETS: dict[str, DepthSpec] = {
    "d435i_848x480": DepthSpec("d435i_848x480", 848, 480, 87.0, 58.0, 30.0, 0.18, 10.0, 0.050,
                               0.08, "ir850", 8, source=_D435),
    "d435i_424x240": DepthSpec("d435i_424x240", 424, 240, 87.0, 58.0, 30.0, 0.12, 10.0, 0.050,
                               0.08, "ir850", 4, source=_D435 + "; Min-Z scales with resolution"),
    "stereo_visible_640x360": DepthSpec(
        "stereo_visible_640x360", 640, 360, 90.0, 60.0, 30.0, 0.3, 15.0, 0.12, 0.1, "visible", 8,
        source="[E] a passive visible-light stereo camera (ZED-class: 12 cm baseline), which "
               "matches texture on glass rather than seeing through it"),
}

_DIFFUSE, _TRANSMIT, _SPECULAR, _SCATTER, _DROP = range(5)


class DepthRenderer:
    """Renders 16UC1 depth images of one world for one camera (precomputes per-column rays)."""

    def __init__(
        self, spec: DepthSpec, segs: np.ndarray, normals: np.ndarray, z_lo: np.ndarray,
        z_hi: np.ndarray, optics: list, cam_height_m: float, rng: np.random.Generator,
        bounce_limit: int = 3,
    ) -> None:
        self.spec = spec
        self.cam = spec.camera()
        self.segs, self.normals = segs, normals
        self.z_lo, self.z_hi = z_lo, z_hi
        self.optics = list(optics)
        self.h = float(cam_height_m)
        self.bounce_limit = bounce_limit
        w, hgt = spec.width, spec.height
        fx, fy, cx, cy = self.cam.fx, self.cam.fy, self.cam.cx, self.cam.cy
        xn = (np.arange(w) - cx) / fx
        self.az = -np.arctan(xn)            # image right = clockwise
        self.cosa = 1.0 / np.sqrt(1.0 + xn * xn)
        self.rows = np.arange(hgt, dtype=np.int16)[:, None]
        dv = np.arange(hgt) - cy
        with np.errstate(divide="ignore"):
            floor = np.where(dv > 0, self.h * fy / dv, 0.0)
        floor[(floor < spec.min_z_m) | (floor > spec.max_z_m)] = 0.0
        self.floor = floor.astype(np.float32)[:, None]
        self.patch = np.arange(w) // max(1, spec.patch_px)
        self.noise_k = spec.subpixel / (fx * spec.baseline_m)
        # Pre-scaled to millimetres: depth_mm = 1000 z + (1000 k) z^2 n.
        self.bank = rng.standard_normal(2 * w * hgt, dtype=np.float32)
        self.bank *= np.float32(1000.0 * self.noise_k)
        self._scat_lo = np.array([o.scatter_range[0] for o in self.optics] or [0.0])
        self._scat_hi = np.array([o.scatter_range[1] for o in self.optics] or [1.0])

    def render(
        self, x: float, y: float, yaw: float, rng: np.random.Generator,
        active: np.ndarray | None = None,
    ) -> np.ndarray:
        """Depth image (uint16 mm) from a camera at (x, y, yaw) in the world, level."""
        spec, cam = self.spec, self.cam
        w, hgt = spec.width, spec.height
        fy, cy = cam.fy, cam.cy
        ang = yaw + self.az
        dx, dy = np.cos(ang), np.sin(ang)
        ox, oy = np.full(w, x), np.full(w, y)
        t = cast_all(ox, oy, dx, dy, self.segs)
        if active is not None:
            t[:, ~active] = np.inf
        order = np.argsort(t, axis=1)
        ts = np.take_along_axis(t, order, axis=1)
        n_layers = int(np.isfinite(ts).sum(axis=1).max()) if ts.size else 0
        img = np.broadcast_to(self.floor, (hgt, w)).copy()
        fac = None
        spec_cols: list[tuple[np.ndarray, int]] = []
        for k in range(n_layers - 1, -1, -1):
            tk = ts[:, k]
            valid = np.isfinite(tk)
            seg = np.where(valid, order[:, k], 0)
            z = tk * self.cosa
            theta = incidence(dx, dy, self.normals, seg)
            u = rng.random(int(self.patch[-1]) + 1)[self.patch]
            out = np.full(w, _DIFFUSE, dtype=np.int8)
            sfac = np.ones(w)
            for s in np.unique(seg[valid]):
                m = valid & (seg == s)
                opt = self.optics[s]
                out[m] = opt.sample(theta[m], tk[m], u[m])
                sfac[m] = opt.sigma_factor(theta[m])
            vis = valid & (out != _TRANSMIT)
            if not vis.any():
                continue
            value = np.where((out == _DROP) | (z < spec.min_z_m) | (z > spec.max_z_m), 0.0, z)
            sc = out == _SCATTER
            if sc.any():
                lo, hi = self._scat_lo[seg[sc]], self._scat_hi[seg[sc]]
                spur = z[sc] * (lo + (hi - lo) * rng.random(int(sc.sum())))
                value[sc] = np.where(spur >= spec.min_z_m, spur, 0.0)  # nearer than Min-Z: hole
            spc = vis & (out == _SPECULAR)
            if spc.any():
                value[spc] = -(k + 1)  # resolved after painting, where still visible
                spec_cols.append((np.flatnonzero(spc), k))
            zz = np.where(valid, z, 1.0)
            top = cy + (self.h - self.z_hi[seg]) * fy / zz
            bot = cy + (self.h - self.z_lo[seg]) * fy / zz
            # Integer row bounds: pixel centre v is covered iff top <= v <= bot.
            top_i = np.where(vis, np.clip(np.ceil(top), 0, hgt), hgt).astype(np.int16)
            bot_i = np.clip(np.floor(bot), -1, hgt - 1).astype(np.int16)
            r0 = int(top_i.min())
            r1 = int(bot_i[vis].max()) + 1
            if r0 >= r1:
                continue
            use_fac = fac is not None or np.any(np.abs(sfac[vis] - 1.0) > 1e-6)
            if use_fac and fac is None:
                fac = np.ones((hgt, w), dtype=np.float32)
            self._paint(img, value.astype(np.float32), top_i, bot_i, r0, r1)
            if use_fac:
                self._paint(fac, sfac.astype(np.float32), top_i, bot_i, r0, r1)
        if spec_cols:
            self._resolve_specular(img, spec_cols, ts, order, x, y, dx, dy, rng)
        return self._finish(img, fac, rng)

    def _resolve_specular(
        self, img: np.ndarray, spec_cols: list[tuple[np.ndarray, int]], ts: np.ndarray,
        order: np.ndarray, x: float, y: float, dx: np.ndarray, dy: np.ndarray,
        rng: np.random.Generator,
    ) -> None:
        fy, cy = self.cam.fy, self.cam.cy
        vv, uu = np.nonzero(img < 0)
        if vv.size == 0:
            return
        slot = (-img[vv, uu]).astype(np.intp) - 1
        # One folded trace per (column, slot) that still shows a mirror.
        key = uu * 64 + slot
        ukeys, inv = np.unique(key, return_inverse=True)
        cols, slots = ukeys // 64, ukeys % 64
        t0 = ts[cols, slots]
        seg = order[cols, slots]
        hx, hy = x + dx[cols] * t0, y + dy[cols] * t0
        rx, ry = reflect(dx[cols], dy[cols], self.normals, seg)
        tr = trace_rays(hx, hy, rx, ry, self.segs, self.normals, self.optics, rng,
                        self.spec.max_z_m * 2, self.bounce_limit - 1)
        unfolded = t0 + tr.path_m
        zv = unfolded * self.cosa[cols]
        ls = np.where(tr.last_surface >= 0, tr.last_surface, 0)
        has = np.isfinite(zv) & (zv <= self.spec.max_z_m)
        zz = np.where(has, zv, 1.0)
        top = cy + (self.h - self.z_hi[ls]) * fy / zz
        bot = cy + (self.h - self.z_lo[ls]) * fy / zz
        v = vv.astype(np.float64)
        i = inv.reshape(-1)
        on_wall = has[i] & (v >= top[i]) & (v <= bot[i])
        val = np.where(on_wall, zv[i], self.floor[vv, 0])
        val = np.where(on_wall | (v > bot[i]) | ~has[i], val, 0.0)
        img[vv, uu] = val.astype(np.float32)

    def _paint(self, img: np.ndarray, value: np.ndarray, top: np.ndarray, bot: np.ndarray,
               r0: int, r1: int) -> None:
        """img[v, u] = value[u] on the rows r0 <= v < r1 with top[u] <= v <= bot[u]."""
        kern = compiled()
        if kern is not None:
            kern.paint_columns(img, value, top, bot, r0, r1)
            return
        rows = self.rows[r0:r1]
        np.copyto(img[r0:r1], value[None, :], where=(rows >= top) & (rows <= bot))

    def _finish(self, img: np.ndarray, fac: np.ndarray | None, rng: np.random.Generator
                ) -> np.ndarray:
        n = img.size
        off = int(rng.integers(0, self.bank.size - n + 1))
        noise = self.bank[off:off + n].reshape(img.shape)
        kern = compiled()
        if kern is not None:
            # the same float32 operations in the same order, one pass (bit-identical)
            return kern.depth_mm(img, noise, img if fac is None else fac, fac is not None)
        # img is 0 where invalid, so the expression stays 0 there (0 + 0 + 0.5 truncates to 0).
        mm = img * img
        mm *= noise
        if fac is not None:
            mm *= fac
        mm += img * np.float32(1000.0)
        mm += np.float32(0.5)
        np.clip(mm, 0.0, 65535.0, out=mm)
        return mm.astype(np.uint16)
