"""Objects in a scan (consecutive returns on one surface): the run finder against a plain
loop, the breakpoint distance, and the flicker test leaving a person who steps in unflagged."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sentinel_slam.core.surfaces import surface_gaps, surface_runs


def surface_runs_loop(short, qx, qy, gap, k, circular):
    """Plain loop: grow each run of consecutive linked short beams, wrapping if circular."""
    n = len(short)
    out = np.zeros(n, dtype=bool)

    def linked(i):                  # beam i continues the surface of beam i - 1
        j = (i - 1) % n
        return bool(short[i] and short[j]
                    and math.hypot(qx[i] - qx[j], qy[i] - qy[j]) <= gap[i])

    for i in range(n):
        if not short[i]:
            continue
        members = {i}
        j = i
        while (j + 1 < n or circular) and len(members) < n and linked((j + 1) % n):
            j = (j + 1) % n
            members.add(j)
        j = i
        while (j > 0 or circular) and len(members) < n and linked(j):
            j = (j - 1) % n
            members.add(j)
        out[i] = len(members) >= k
    return out


@pytest.mark.parametrize("seed", range(6))
def test_surface_runs_match_a_plain_loop(seed):
    rng = np.random.default_rng(seed)
    n = 120
    inc = 2 * math.pi / n
    th = np.arange(n) * inc
    r = np.where(rng.random(n) < 0.5, 2.0, rng.uniform(0.5, 3.0, n))
    short = rng.random(n) < 0.7
    short[:3] = short[-3:] = seed % 2 == 0      # runs across the seam in half the cases
    qx, qy = r * np.cos(th), r * np.sin(th)
    gap = surface_gaps(r, np.full(n, 0.01), inc, 3.0, math.radians(10.0))
    for k in (1, 2, 3, 5):
        for circ in (False, True):
            got = surface_runs(short, qx, qy, gap, k, circ)
            np.testing.assert_array_equal(got, surface_runs_loop(short, qx, qy, gap, k, circ))
    assert surface_runs(short, qx, qy, gap, 3, True).any()


def test_surface_gap_is_the_breakpoint_distance():
    """At 2 m, 1 deg apart, a 10 deg grazing surface leaves 2 sin 1 / sin 9 = 0.223 m."""
    g = surface_gaps(np.array([2.0, 2.0]), np.array([0.01, 0.01]), math.radians(1.0), 3.0,
                     math.radians(10.0))
    assert g[1] == pytest.approx(2 * math.sin(math.radians(1)) / math.sin(math.radians(9))
                                 + 0.03, rel=1e-12)
    assert np.isinf(surface_gaps(np.ones(2), np.zeros(2), 0.2, 3.0, 0.1)).all()


def test_flicker_leaves_a_person_who_steps_in_unflagged():
    """Twenty scans of a matte room, then a person 0.6 m in front of the wall over 12 beams:
    the earlier views agree on the wall, yet the person is a surface, not flicker. The same
    ranges on every other beam (foil's multipath) are flagged, and so is the person with
    ``detection.object_min_beams: 0``."""
    from sentinel_slam.core.detectors.base import ScanContext
    from sentinel_slam.core.detectors.flicker import Flicker
    from sentinel_slam.params import Params
    from sentinel_slam.types import Scan

    from .test_mapless import INC, N, drive

    def _params(**kv):
        return Params().with_values({"detection.flicker.enabled": True, **kv})

    seq = drive("opaque", 21, noise=0.01, seed=4)
    ctx = seq[20][0]

    def scored(p, beams):
        fl = Flicker(p)
        for c, _ in seq[:20]:
            fl.score(c)
        r = np.array(ctx.scan.ranges)
        r[beams] = r[beams] - np.float32(0.6)
        sc = Scan(ranges=r, angle_min=ctx.scan.angle_min, angle_increment=INC, range_min=0.05,
                  range_max=12.0, stamp_ns=ctx.stamp_ns)
        return fl.score(ScanContext(scan=sc, valid=ctx.valid, limits=ctx.limits,
                                    laser_in_odom=ctx.laser_in_odom)).flags

    person = np.arange(300, 312)
    scatter = np.arange(500, 524, 2)
    assert N > 600
    flags = scored(_params(), np.concatenate([person, scatter]))
    assert not flags[person].any()
    assert flags[scatter].all()
    flags = scored(_params(**{"detection.object_min_beams": 0}), person)
    assert flags[person].all()
