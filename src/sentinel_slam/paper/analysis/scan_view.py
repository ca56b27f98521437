"""The data of the scan-view figure, kept free of matplotlib so experiment workers and the
CLI start fast."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ScanView"]


@dataclass(frozen=True, eq=False)
class ScanView:
    """One scan placed in the world for the scan-view figure.

    `laser_xy`/`laser_yaw` is the laser's pose in the world frame; `angles`/`ranges` the beams;
    `valid` the geometric valid mask; `compared`/`agree` the cross-modal comparison per beam
    (False where not comparable). Scores are the verdict's. `failure` (optional) marks the
    beams whose first surface was a failure material; `camera_*` place the depth camera's
    horizontal field of view (None: not drawn).
    """

    condition: str
    trial: int
    tile: str
    stamp_s: float
    laser_xy: tuple[float, float]
    laser_yaw: float
    angles: np.ndarray
    ranges: np.ndarray
    valid: np.ndarray
    compared: np.ndarray
    agree: np.ndarray
    r_geo: float
    r_cross: float
    r: float
    fail_share: float = float("nan")
    failure: np.ndarray | None = None  # beam met a failure surface first
    camera_xy: tuple[float, float] = (0.0, 0.0)
    camera_yaw: float = 0.0
    camera_hfov_rad: float | None = None
