"""Ray / segment casting against hand-computed cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sentinel_slam.sim.geometry import cast_all, cast_nearest, incidence, reflect, segment_arrays
from sentinel_slam.sim.world import Wall


def _segs(*pairs):
    walls = [Wall(f"w{i}", a, b, 1.0, "white") for i, (a, b) in enumerate(pairs)]
    return segment_arrays(walls)


def test_hits_match_hand_computed_distances():
    segs, _ = _segs(((2.0, -1.0), (2.0, 1.0)), ((-1.0, 3.0), (1.0, 3.0)))
    ox = np.zeros(5)
    oy = np.zeros(5)
    ang = np.array([0.0, math.pi / 2, math.pi, math.atan2(0.5, 2.0), math.atan2(1.0, 2.0)])
    t = cast_all(ox, oy, np.cos(ang), np.sin(ang), segs)
    assert t[0, 0] == pytest.approx(2.0, abs=1e-6)          # straight ahead
    assert math.isinf(t[0, 1])
    assert t[1, 1] == pytest.approx(3.0, abs=1e-6)          # straight up
    assert math.isinf(t[2, 0])
    assert math.isinf(t[2, 1])
    assert t[3, 0] == pytest.approx(math.hypot(2.0, 0.5), abs=1e-6)
    assert t[4, 0] == pytest.approx(math.hypot(2.0, 1.0), abs=1e-5)  # exactly the end point


def test_parallel_and_offset_rays_miss():
    segs, _ = _segs(((0.0, 1.0), (4.0, 1.0)))
    t = cast_all(np.array([0.0, 5.0]), np.array([0.0, 0.0]), np.array([1.0, 0.0]),
                 np.array([0.0, 1.0]), segs)
    assert np.all(np.isinf(t))  # parallel; and a vertical ray past the segment's end


def test_nearest_and_exclude():
    segs, _ = _segs(((1.0, -1.0), (1.0, 1.0)), ((3.0, -1.0), (3.0, 1.0)))
    one = np.array([0.0])
    t, idx = cast_nearest(one * 0, one * 0, one + 1, one * 0, segs)
    assert idx[0] == 0
    assert t[0] == pytest.approx(1.0)
    t, idx = cast_nearest(np.array([1.0]), one * 0, one + 1, one * 0, segs, np.array([0]))
    assert idx[0] == 1
    assert t[0] == pytest.approx(2.0)


def test_incidence_and_reflection():
    _, n = _segs(((1.0, -1.0), (1.0, 1.0)))
    a = math.radians(30)
    dx, dy = np.array([math.cos(a)]), np.array([math.sin(a)])
    assert incidence(dx, dy, n, np.array([0]))[0] == pytest.approx(a)
    rx, ry = reflect(dx, dy, n, np.array([0]))
    assert rx[0] == pytest.approx(-math.cos(a))
    assert ry[0] == pytest.approx(math.sin(a))
