"""Shared builders for the core tests."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sentinel_slam.params import Params
from sentinel_slam.types import Scan


def make_scan(ranges, stamp_ns=0, range_min=0.25, range_max=12.0, angle_min=-math.pi,
              angle_increment=None, scan_time=0.0, intensities=None):
    r = np.asarray(ranges, dtype=np.float32)
    inc = angle_increment if angle_increment is not None else 2 * math.pi / max(r.size, 1)
    kw = {}
    if intensities is not None:
        kw["intensities"] = np.asarray(intensities, dtype=np.float32)
    return Scan(ranges=r, angle_min=angle_min, angle_increment=inc, range_min=range_min,
                range_max=range_max, stamp_ns=stamp_ns, scan_time=scan_time, **kw)


@pytest.fixture
def paper() -> Params:
    return Params()


# Laser +x forward, +y left, +z up; optical frame z forward, x right, y down. The camera sits
# `forward_m` ahead of the laser looking along laser +x.
R_OPT_FROM_LASER = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])


def forward_extrinsic(forward_m=0.1, up_m=0.0):
    from sentinel_slam.types import Transform

    m = np.eye(4)
    m[:3, :3] = R_OPT_FROM_LASER
    m[:3, 3] = -R_OPT_FROM_LASER @ np.array([forward_m, 0.0, up_m])
    return Transform(m, "camera_depth_optical_frame", "laser")


def small_camera(width=64, height=48, f=40.0):
    from sentinel_slam.types import CameraModel

    k = np.array([[f, 0, (width - 1) / 2], [0, f, (height - 1) / 2], [0, 0, 1]])
    return CameraModel(k=k, width=width, height=height)


def depth_frame(image, stamp_ns=0, encoding=None):
    from sentinel_slam.types import DepthFrame

    image = np.asarray(image)
    if encoding is None:
        encoding = "16UC1" if image.dtype == np.uint16 else "32FC1"
    return DepthFrame(image=image, encoding=encoding, stamp_ns=stamp_ns)


def numba_missing() -> bool:
    """True when numba is not installed (the compiled-kernel tests skip)."""
    import importlib.util

    return importlib.util.find_spec("numba") is None


@pytest.fixture(params=["numba", "numpy"])
def kernel_backend(request):
    """Run a test once on the compiled kernels and once on the numpy path (modules opt in with
    ``pytestmark = pytest.mark.usefixtures("kernel_backend")``)."""
    from sentinel_slam.core import kernels

    if request.param == "numba" and numba_missing():
        pytest.skip("numba is not installed: only the numpy path exists here")
    with kernels.use(request.param):
        yield request.param

