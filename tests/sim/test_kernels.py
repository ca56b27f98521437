"""The simulator's compiled paths (ray casting, depth painting and noise) against numpy."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from sentinel_slam.core import kernels
from sentinel_slam.sim import builtin_world, simulate_run
from sentinel_slam.sim.geometry import cast_all

pytestmark = pytest.mark.skipif(importlib.util.find_spec("numba") is None,
                                reason="numba is not installed: only the numpy path exists")


@pytest.mark.parametrize("seed", range(5))
def test_cast_all_bit_identical(seed):
    rng = np.random.default_rng(seed)
    n, m = 300, 40
    segs = rng.uniform(-3, 3, (m, 4))
    segs[:5, 2] = segs[:5, 0]  # vertical segments
    segs[5:8, 3] = segs[5:8, 1]  # horizontal ones
    ox, oy = rng.uniform(-1, 1, n) + 10.0, rng.uniform(-1, 1, n) - 5.0
    ang = rng.uniform(-np.pi, np.pi, n)
    dx, dy = np.cos(ang), np.sin(ang)
    dx[:10] = 1.0  # axis-parallel rays meet parallel segments
    dy[:10] = 0.0
    segs[:, [0, 2]] += 10.0
    segs[:, [1, 3]] -= 5.0
    exclude = rng.integers(-1, m, n)
    for ex in (None, exclude):
        fast, slow = kernels.on_both(lambda ex=ex: cast_all(ox, oy, dx, dy, segs, ex))
        assert fast.dtype == slow.dtype == np.float32
        assert np.array_equal(fast, slow)
        assert np.isfinite(fast).sum() > n  # rays do hit segments


@pytest.mark.slow
@pytest.mark.parametrize("condition", ["clean", "glass", "mirror", "shining", "mixed"])
def test_paper_resolution_run_identical(condition):
    """A short arena run at 848x480: every depth image and scan bit-identical on both paths
    (the RNG stream is consumed in the same order, so the noise draws are the same)."""
    world = builtin_world("arena", condition).with_sensors(depth_preset="d435i_848x480")
    world = world.with_duration(6.0)
    fast, slow = kernels.on_both(lambda: simulate_run(world, 1, 3))
    assert len(fast.depth_frames) == len(slow.depth_frames) > 20
    for a, b in zip(fast.depth_frames, slow.depth_frames, strict=True):
        assert a.image.shape == (480, 848)
        assert np.array_equal(a.image, b.image)
    for a, b in zip(fast.scans, slow.scans, strict=True):
        assert np.array_equal(a.ranges, b.ranges, equal_nan=True)
