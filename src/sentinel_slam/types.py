"""Typed values at the boundary between transports (sim, bag, DDS) and the pure core.

Times are integer nanoseconds (`stamp_ns`) so that a value written to a bag and read back is
bit-identical to the one produced in memory; `.stamp` gives float seconds for convenience.
Angles are radians, distances metres.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = [
    "CameraModel",
    "DepthFrame",
    "GateState",
    "Pose2D",
    "Scan",
    "Transform",
    "Verdict",
    "VerdictKind",
]


_new_object = object.__new__


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a)
    if a.flags.writeable:
        a = a.view()
        a.flags.writeable = False
    return a


@dataclass(frozen=True, eq=False)
class Scan:
    """One sensor_msgs/LaserScan as the core sees it.

    `ranges` is kept exactly as received (float32 for ROS messages); the core never mutates it.
    """

    ranges: np.ndarray
    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float
    stamp_ns: int
    frame: str = "laser"
    angle_max: float = math.nan
    time_increment: float = 0.0
    scan_time: float = 0.0
    intensities: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))

    def __post_init__(self) -> None:
        object.__setattr__(self, "ranges", _readonly(self.ranges))
        object.__setattr__(self, "intensities", _readonly(self.intensities))

    @property
    def stamp(self) -> float:
        """Header stamp in seconds."""
        return self.stamp_ns * 1e-9

    @property
    def n_beams(self) -> int:
        return int(self.ranges.size)

    def angles(self) -> np.ndarray:
        """Beam angles `angle_min + i * angle_increment` (float64)."""
        return self.angle_min + np.arange(self.ranges.size) * self.angle_increment


@dataclass(frozen=True, eq=False)
class DepthFrame:
    """A depth image: `16UC1` millimetres (0 invalid) or `32FC1` metres (0 / NaN invalid).

    Other encodings may be carried (so a bad frame can be reported), but the core flags them.
    """

    image: np.ndarray
    encoding: str
    stamp_ns: int
    frame: str = "camera_depth_optical_frame"

    def __post_init__(self) -> None:
        object.__setattr__(self, "image", _readonly(self.image))

    @property
    def stamp(self) -> float:
        return self.stamp_ns * 1e-9

    @property
    def height(self) -> int:
        return int(self.image.shape[0]) if self.image.ndim >= 1 else 0

    @property
    def width(self) -> int:
        return int(self.image.shape[1]) if self.image.ndim >= 2 else 0


@dataclass(frozen=True, eq=False)
class CameraModel:
    """Pinhole intrinsics of the (rectified) depth image; distortion is ignored."""

    k: np.ndarray  # 3x3
    width: int
    height: int
    frame: str = "camera_depth_optical_frame"

    def __post_init__(self) -> None:
        k = np.asarray(self.k, dtype=np.float64).reshape(3, 3)
        object.__setattr__(self, "k", _readonly(k))

    @property
    def fx(self) -> float:
        return float(self.k[0, 0])

    @property
    def fy(self) -> float:
        return float(self.k[1, 1])

    @property
    def cx(self) -> float:
        return float(self.k[0, 2])

    @property
    def cy(self) -> float:
        return float(self.k[1, 2])

    @classmethod
    def from_fov(
        cls,
        width: int,
        height: int,
        hfov_rad: float,
        vfov_rad: float | None = None,
        frame: str = "camera_depth_optical_frame",
    ) -> CameraModel:
        """Ideal pinhole with the principal point at the image centre."""
        fx = (width / 2.0) / math.tan(hfov_rad / 2.0)
        fy = fx if vfov_rad is None else (height / 2.0) / math.tan(vfov_rad / 2.0)
        k = np.array([[fx, 0.0, (width - 1) / 2.0], [0.0, fy, (height - 1) / 2.0], [0, 0, 1.0]])
        return cls(k=k, width=width, height=height, frame=frame)


def _quat_to_matrix(qx: float, qy: float, qz: float, qw: float) -> np.ndarray:
    n = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    if n == 0.0 or not math.isfinite(n):
        raise ValueError("quaternion has zero or non-finite norm")
    x, y, z, w = qx / n, qy / n, qz / n, qw / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _matrix_to_quat(r: np.ndarray) -> tuple[float, float, float, float]:
    # Shepperd's method: numerically stable for every rotation.
    m = r
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        w, x = 0.25 * s, (m[2, 1] - m[1, 2]) / s
        y, z = (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2
        w, x = (m[2, 1] - m[1, 2]) / s, 0.25 * s
        y, z = (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s
    elif m[1, 1] > m[2, 2]:
        s = math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2
        w, x = (m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s
        y, z = 0.25 * s, (m[1, 2] + m[2, 1]) / s
    else:
        s = math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2
        w, x = (m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s
        y, z = (m[1, 2] + m[2, 1]) / s, 0.25 * s
    return (float(x), float(y), float(z), float(w))


@dataclass(frozen=True, eq=False)
class Transform:
    """Rigid transform mapping points from `source` frame coordinates into `target` frame.

    `p_target = R @ p_source + t`. In TF terms this is the transform with header.frame_id =
    target (parent) and child_frame_id = source (child). The extrinsic the cross-modal score needs
    is `T_cam<-laser`, i.e. target = camera optical frame, source = laser frame.
    """

    matrix: np.ndarray  # 4x4 homogeneous
    target: str = ""
    source: str = ""

    def __post_init__(self) -> None:
        m = np.asarray(self.matrix, dtype=np.float64).reshape(4, 4)
        object.__setattr__(self, "matrix", _readonly(m))

    @property
    def rotation(self) -> np.ndarray:
        return self.matrix[:3, :3]

    @property
    def translation(self) -> np.ndarray:
        return self.matrix[:3, 3]

    @classmethod
    def identity(cls, target: str = "", source: str = "") -> Transform:
        return cls(np.eye(4), target, source)

    @classmethod
    def from_quat(
        cls,
        translation: tuple[float, float, float] | np.ndarray,
        quat_xyzw: tuple[float, float, float, float] | np.ndarray,
        target: str = "",
        source: str = "",
    ) -> Transform:
        m = np.eye(4)
        m[:3, :3] = _quat_to_matrix(*[float(q) for q in quat_xyzw])
        m[:3, 3] = np.asarray(translation, dtype=np.float64)
        return cls(m, target, source)

    @classmethod
    def from_rpy(
        cls,
        translation: tuple[float, float, float] | np.ndarray,
        rpy: tuple[float, float, float] | np.ndarray,
        target: str = "",
        source: str = "",
    ) -> Transform:
        """Roll-pitch-yaw (fixed axes X, Y, Z; R = Rz(yaw) Ry(pitch) Rx(roll)), as TF uses."""
        r, p, y = (float(a) for a in rpy)
        cr, sr, cp, sp, cy, sy = (
            math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
        )
        rot = np.array(
            [
                [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                [-sp, cp * sr, cp * cr],
            ]
        )
        m = np.eye(4)
        m[:3, :3] = rot
        m[:3, 3] = np.asarray(translation, dtype=np.float64)
        return cls(m, target, source)

    def quaternion(self) -> tuple[float, float, float, float]:
        """(x, y, z, w) of the rotation part."""
        return _matrix_to_quat(self.rotation)

    def inverse(self) -> Transform:
        m = np.eye(4)
        rt = self.rotation.T
        m[:3, :3] = rt
        m[:3, 3] = -rt @ self.translation
        return Transform(m, self.source, self.target)

    def __matmul__(self, other: Transform) -> Transform:
        """Compose: (A @ B) maps B.source into A.target; requires A.source == B.target if named."""
        if self.source and other.target and self.source != other.target:
            raise ValueError(f"cannot compose {self.target}<-{self.source} with "
                             f"{other.target}<-{other.source}")
        return Transform(self.matrix @ other.matrix, self.target, other.source)

    def apply(self, points: np.ndarray) -> np.ndarray:
        """Transform an (N, 3) array of points."""
        p = np.asarray(points, dtype=np.float64)
        return p @ self.rotation.T + self.translation


@dataclass(frozen=True)
class Pose2D:
    """Planar pose of `base_link` in the map/odom frame."""

    x: float
    y: float
    yaw: float
    stamp_ns: int = 0

    @property
    def stamp(self) -> float:
        return self.stamp_ns * 1e-9


class GateState(str, enum.Enum):
    """The adapter's state; the value is the string used in CSV and diagnostics."""

    PASS = "pass"
    DEGRADED = "degraded"
    REJECT = "reject"


class VerdictKind(str, enum.Enum):
    SCAN = "scan"          # a scan was scored
    WATCHDOG = "watchdog"  # no scan for timeout_s: R = 0, reason "timeout"


@dataclass(frozen=True, eq=False)
class Verdict:
    """The immutable result for one scan or one watchdog tick.

    `adapted` holds the ranges to publish on /scan_adapted (float32, same length as the input),
    or None when nothing is to be published (watchdog ticks, `reject_output: drop`).
    `reason` is empty for a normal scan; otherwise a short machine-readable phrase
    (e.g. "timeout", "empty scan", "lidar-only", "stale cross", "depth size mismatch").
    With a detector enabled, `mask` flags the beams found unreliable ((N,) bool, the valid
    beams some masking detector flagged; None for a scan that cannot be interpreted) and
    `detection` maps each enabled detector's name to its result (read-only).
    `dispersion` and `gate_period_ns` are what replaying R and the gate under other constants
    needs (:mod:`sentinel_slam.core.rescoring`).
    """

    stamp_ns: int
    r_geo: float
    r_cross: float
    r: float
    validity: float
    variance: float
    n_beams: int
    n_valid: int
    n_compare: int
    n_agree: int
    gate: GateState
    reason: str = ""
    kind: VerdictKind = VerdictKind.SCAN
    adapted: np.ndarray | None = None
    scan: Scan | None = None
    # None unless a detector is enabled: per-beam mask (True = unreliable) and each detector's
    # result by its name (a core.detectors.DetectorResult: typed loosely here, as the value
    # types sit below the engine and import none of it)
    mask: np.ndarray | None = None
    detection: Mapping[str, Any] | None = None
    # What rescoring under other constants needs (not an output column): the variance model's
    # dispersion q that s compares with its limit (= variance for the paper's absolute model;
    # 0 for a tick or a scan that could not be interpreted), and the scan period [ns] the
    # gate's counts given in seconds were set from before this verdict's step (0: counts in
    # frames, or no period known yet).
    dispersion: float = 0.0
    gate_period_ns: int = 0

    def __post_init__(self) -> None:
        if self.adapted is not None:
            object.__setattr__(self, "adapted", _readonly(self.adapted))
        if self.mask is not None:
            object.__setattr__(self, "mask", _readonly(self.mask))

    @classmethod
    def from_fields(cls, fields: dict[str, Any]) -> Verdict:
        """A Verdict from a dict holding every field by name, without the checks of
        ``__init__``: its arrays (`adapted`, `mask`) must already be read-only.

        For the engine's per-scan path, where the dataclass's ``__init__`` (seventeen
        frozen-attribute assignments and the read-only views) costs about 3 us a verdict
        and this about 0.8 us; the result is the same immutable value.
        """
        v = _new_object(cls)
        v.__dict__.update(fields)
        return v

    @property
    def stamp(self) -> float:
        return self.stamp_ns * 1e-9

    @property
    def is_timeout(self) -> bool:
        return self.kind is VerdictKind.WATCHDOG

    @property
    def n_masked(self) -> int:
        """Beams the mask set unreliable (0 without a mask)."""
        return 0 if self.mask is None else int(np.count_nonzero(self.mask))
