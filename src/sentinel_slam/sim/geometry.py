"""Vectorised 2D ray / segment casting (all rays x all segments in one numpy expression)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .kernels import compiled

__all__ = ["cast_all", "cast_nearest", "incidence", "reflect", "segment_arrays"]

_EPS_T = 1e-5  # minimum ray parameter (m): a continued ray must not re-hit where it left


def segment_arrays(walls: Sequence) -> tuple[np.ndarray, np.ndarray]:
    """(S, 4) [x0, y0, x1, y1] and (S, 2) unit normals of wall segments."""
    segs = np.array([[*w.p0, *w.p1] for w in walls], dtype=np.float64).reshape(-1, 4)
    e = segs[:, 2:] - segs[:, :2]
    n = np.stack([-e[:, 1], e[:, 0]], 1)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return segs, n


def cast_all(
    ox: np.ndarray, oy: np.ndarray, dx: np.ndarray, dy: np.ndarray, segs: np.ndarray,
    exclude: np.ndarray | None = None,
) -> np.ndarray:
    """Ray parameter t (N, S) at which ray n meets segment s (inf: no hit), float32.

    Rays are o + t d with t > 0 (d need not be unit: t is in units of |d|). Segments hit exactly
    at an end point count as hit. `exclude` (N,) gives one segment index per ray to ignore (the
    surface the ray just left), -1 for none. Computed in float32 (memory-bound; 0.3 um at 3 m)
    with coordinates taken relative to the first ray's origin.
    """
    f = np.float32
    if ox.size == 0:
        return np.zeros((0, segs.shape[0]), f)
    x_ref, y_ref = float(ox[0]), float(oy[0])
    px = (segs[:, 0] - x_ref).astype(f)
    py = (segs[:, 1] - y_ref).astype(f)
    ex = (segs[:, 2] - segs[:, 0]).astype(f)
    ey = (segs[:, 3] - segs[:, 1]).astype(f)
    oxc = (ox - x_ref).astype(f)[:, None]
    oyc = (oy - y_ref).astype(f)[:, None]
    dxc = dx.astype(f)[:, None]
    dyc = dy.astype(f)[:, None]
    kern = compiled()
    if kern is not None:
        # the same float32 arithmetic per pair, compiled (bit-identical)
        t = kern.cast_all(oxc[:, 0], oyc[:, 0], dxc[:, 0], dyc[:, 0], px, py, ex, ey,
                          float(f(_EPS_T)))
        return _excluded(t, exclude)
    qx = px - oxc
    qy = py - oyc
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        den = dxc * ey
        den -= dyc * ex
        inv = np.divide(f(1.0), den, out=den)
        t = qx * ey
        t -= qy * ex
        t *= inv
        s = qx * dyc
        qy *= dxc
        s -= qy
        s *= inv
        # NaN and +-inf (parallel rays) fail these comparisons, so they need no separate test.
        bad = s < 0.0
        bad |= s > 1.0
        bad |= ~(t > _EPS_T)
    t[bad] = np.inf
    return _excluded(t, exclude)


def _excluded(t: np.ndarray, exclude: np.ndarray | None) -> np.ndarray:
    if exclude is not None:
        rows = np.flatnonzero(exclude >= 0)
        t[rows, exclude[rows]] = np.inf
    return t


def cast_nearest(
    ox: np.ndarray, oy: np.ndarray, dx: np.ndarray, dy: np.ndarray, segs: np.ndarray,
    exclude: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Nearest hit per ray: (t (N,), segment index (N,), -1 and inf where nothing is hit)."""
    if segs.shape[0] == 0:
        n = np.asarray(ox).shape[0]
        return np.full(n, np.inf), np.full(n, -1, dtype=np.intp)
    t = cast_all(ox, oy, dx, dy, segs, exclude)
    idx = np.argmin(t, axis=1)
    tmin = t[np.arange(t.shape[0]), idx].astype(np.float64)
    idx = np.where(np.isfinite(tmin), idx, -1)
    return tmin, idx


def incidence(dx: np.ndarray, dy: np.ndarray, normals: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """Angle of incidence (rad, 0 = normal) of unit directions on segments `idx`."""
    n = normals[idx]
    c = np.abs(dx * n[:, 0] + dy * n[:, 1])
    return np.arccos(np.clip(c, 0.0, 1.0))


def reflect(
    dx: np.ndarray, dy: np.ndarray, normals: np.ndarray, idx: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Mirror-law reflection of unit directions on segments `idx`."""
    n = normals[idx]
    dot = dx * n[:, 0] + dy * n[:, 1]
    return dx - 2 * dot * n[:, 0], dy - 2 * dot * n[:, 1]
