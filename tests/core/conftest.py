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
