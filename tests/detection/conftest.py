"""Shared builders for the detection tests: a box room, scans cast in it, loop references."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sentinel_slam.core.map_consistency import SegmentMap, cast_rays
from sentinel_slam.params import BEAM_SUITE, Params
from sentinel_slam.types import Scan

ROOM = np.array([[0.0, 0.0, 4.0, 0.0], [4.0, 0.0, 4.0, 3.0], [4.0, 3.0, 0.0, 3.0],
                 [0.0, 3.0, 0.0, 0.0],
                 # a box obstacle
                 [2.5, 1.0, 3.0, 1.0], [3.0, 1.0, 3.0, 1.5], [3.0, 1.5, 2.5, 1.5],
                 [2.5, 1.5, 2.5, 1.0]])
N_BEAMS = 720


@pytest.fixture
def det_params() -> Params:
    return Params().with_detectors(*BEAM_SUITE)


@pytest.fixture
def room() -> SegmentMap:
    return SegmentMap(ROOM)


def room_scan(x, y, yaw, n=N_BEAMS, noise=0.0, rng=None, stamp_ns=0, segments=ROOM,
              range_min=0.05, range_max=12.0):
    """A scan of the room from laser pose (x, y, yaw), exact ranges plus optional noise.
    Returns (scan, true ranges)."""
    inc = 2 * math.pi / n
    th = -math.pi + np.arange(n) * inc
    local = segments - np.array([x, y, x, y])
    t, _ = cast_rays(np.cos(th + yaw), np.sin(th + yaw), local)
    r = t.copy()
    if noise:
        r = r + (rng or np.random.default_rng(0)).normal(0.0, noise, n)
    r = np.where(np.isfinite(r), r, np.inf).astype(np.float32)
    return Scan(ranges=r, angle_min=-math.pi, angle_increment=inc, range_min=range_min,
                range_max=range_max, stamp_ns=stamp_ns), t


def valid_of(scan: Scan) -> np.ndarray:
    return (scan.ranges > scan.range_min) & (scan.ranges < scan.range_max)


def median_loop(x, valid, half, wrap=True):
    """Plain-loop reference of the local median of the valid neighbours (NaN if none)."""
    n = len(x)
    out = np.full(n, np.nan)
    for i in range(n):
        vals = []
        for j in range(i - half, i + half + 1):
            k = j % n if wrap else min(max(j, 0), n - 1)
            if valid[k]:
                vals.append(float(x[k]))
        if vals:
            out[i] = float(np.median(vals))
    return out
