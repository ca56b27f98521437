"""Planar pose helpers for the evaluation: SE(2) arrays, odometry sampling, scan points.

Poses are (x, y, yaw) rows in metres and radians. A pose array `P` of shape (N, 3) holds one
pose per scan; `compose(a, b)` is a ∘ b (b expressed in a's frame), `relative(a, b)` is
a^-1 ∘ b. Everything is vectorised over rows.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ...types import Scan, Transform

__all__ = [
    "compose",
    "deskewed_points",
    "matrix_to_pose",
    "planar_mount",
    "pose_to_matrix",
    "relative",
    "sample_track",
    "wrap_angle",
]


def wrap_angle(a: np.ndarray | float) -> np.ndarray:
    """Angles wrapped to (-pi, pi]."""
    return np.angle(np.exp(1j * np.asarray(a, dtype=np.float64)))


def compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a ∘ b for pose rows (broadcasting (3,) against (N, 3))."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = a[..., 0] + c * b[..., 0] - s * b[..., 1]
    y = a[..., 1] + s * b[..., 0] + c * b[..., 1]
    return np.stack([x, y, wrap_angle(a[..., 2] + b[..., 2])], axis=-1)


def relative(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a^-1 ∘ b: pose b expressed in the frame of pose a."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    dx, dy = b[..., 0] - a[..., 0], b[..., 1] - a[..., 1]
    return np.stack([c * dx + s * dy, -s * dx + c * dy, wrap_angle(b[..., 2] - a[..., 2])],
                    axis=-1)


def pose_to_matrix(p: Sequence[float]) -> np.ndarray:
    """4x4 homogeneous transform of a planar pose (z = 0)."""
    x, y, yaw = (float(v) for v in p)
    c, s = np.cos(yaw), np.sin(yaw)
    m = np.eye(4)
    m[:2, :2] = [[c, -s], [s, c]]
    m[:2, 3] = (x, y)
    return m


def matrix_to_pose(m: np.ndarray) -> np.ndarray:
    """The planar part (x, y, yaw) of a 4x4 transform (roll, pitch and z are dropped)."""
    return np.array([m[0, 3], m[1, 3], np.arctan2(m[1, 0], m[0, 0])])


def planar_mount(t: Transform) -> np.ndarray:
    """(x, y, yaw) of a sensor on base_link from its static transform (base_link <- sensor)."""
    return matrix_to_pose(np.asarray(t.matrix, dtype=np.float64))


def sample_track(stamp_ns: np.ndarray, x: np.ndarray, y: np.ndarray, yaw: np.ndarray,
                 at_ns: np.ndarray) -> np.ndarray:
    """Linear interpolation of a pose track at `at_ns` (yaw unwrapped first), clamped at the ends.

    Times are taken relative to the first sample in float seconds: int64 ns since the epoch
    would lose sub-microsecond bits in float64.
    """
    st = np.asarray(stamp_ns, dtype=np.int64)
    if st.size == 0:
        raise ValueError("empty pose track")
    t0 = st[0]
    ts = (st - t0) * 1e-9
    tq = (np.asarray(at_ns, dtype=np.int64) - t0) * 1e-9
    uy = np.unwrap(np.asarray(yaw, dtype=np.float64))
    return np.stack([np.interp(tq, ts, np.asarray(x, np.float64)),
                     np.interp(tq, ts, np.asarray(y, np.float64)),
                     wrap_angle(np.interp(tq, ts, uy))], axis=-1)


def deskewed_points(scan: Scan, ranges: np.ndarray, mount: np.ndarray, sweep: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Valid beams as points in the base frame at the scan's stamp, motion-compensated.

    A spinning LiDAR measures beam i at fraction i/(n-1) of its sweep; `sweep` is the base
    motion over the sweep (start^-1 ∘ end, from odometry), applied linearly to the laser pose
    (the constant-velocity deskew KISS-ICP uses). Valid = finite and strictly inside
    (range_min, range_max), the beams slam_toolbox would use. Returns (points (M, 2) in the
    base frame, beam origins (M, 2) in the base frame, indices of the valid beams).
    """
    r = np.asarray(ranges, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(r) & (r > scan.range_min) & (r < scan.range_max)
    idx = np.flatnonzero(ok)
    n = r.size
    frac = idx / max(n - 1, 1)
    ang = scan.angle_min + idx * scan.angle_increment
    # Laser motion over the sweep, in the laser frame at the sweep's start.
    lm = relative(mount, compose(sweep, mount))
    ox, oy, oyaw = frac * lm[0], frac * lm[1], frac * lm[2]
    px = ox + r[idx] * np.cos(ang + oyaw)
    py = oy + r[idx] * np.sin(ang + oyaw)
    pts = compose(mount, np.stack([px, py, np.zeros_like(px)], axis=-1))[:, :2]
    org = compose(mount, np.stack([ox, oy, np.zeros_like(ox)], axis=-1))[:, :2]
    return pts, org, idx
