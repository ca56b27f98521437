"""The session map in a scan stream: without any reference map, the second pass past a pane
is masked by the map detector on the robot's own map, a clean room masks nothing, and the
node publishes /sentinel/reflections (changed grids only, an OccupancyGrid in odom)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from core.session_scenes import drive, scan_rays, walls
from sentinel_slam.apps.live import NodeCore, output_qos
from sentinel_slam.apps.session_layer import SessionLayer
from sentinel_slam.core import Engine
from sentinel_slam.core.poses import FRAME_ODOM
from sentinel_slam.params import get_profile
from sentinel_slam.ros import messages as m
from sentinel_slam.ros.maps import OCCUPANCY_GRID
from sentinel_slam.transport import qos as Q
from sentinel_slam.types import Pose2D, Scan, Transform

N_BEAMS = 1800
INC = 2 * math.pi / N_BEAMS
S = 1_000_000_000
STEP_S = 0.1


def _params(**kw):
    return get_profile("deployment").with_values({"session_map.enabled": True, **kw})


def _scan(x: float, y: float, scene, stamp: int) -> tuple[Scan, np.ndarray]:
    rays, through = scan_rays(x, y, scene, N_BEAMS)
    r = np.full(N_BEAMS, np.inf, np.float32)
    r[rays.index] = rays.r
    return Scan(r, -math.pi, INC, 0.1, 12.0, stamp, "laser", scan_time=0.0), through


def _run(glass: bool, passes: int = 2):
    """Drive the room `passes` times past the pane (laser = base, odom = truth); per scan:
    (pass index, mask, beams through the pane)."""
    params = _params()
    eng = Engine(params)
    layer = SessionLayer(eng, params, map_given=False)
    scene = walls(glass)
    out = []
    per_pass = len(drive(1))
    for i, (x, y) in enumerate(drive(passes)):
        stamp = 1_000 * S + i * int(STEP_S * S)
        yaw = 0.0
        layer.feed_pose(Pose2D(x, y, yaw, stamp), 0.0, 0.0, FRAME_ODOM)
        scan, through = _scan(x, y, scene, stamp)
        v = eng.feed_scan(scan)[-1]
        layer.after_scan(v)
        out.append((i // per_pass, np.asarray(v.mask), through & np.isfinite(scan.ranges)))
    return out, layer


@pytest.fixture(scope="module")
def glass_run():
    return _run(glass=True)


def test_second_pass_past_a_pane_is_masked_on_the_robots_own_map(glass_run):
    out, layer = glass_run
    assert layer.maps_set > 0
    def pass_counts(k):
        scans = [(mk, th) for kk, mk, th in out if kk == k]
        through = sum(int(th.sum()) for _, th in scans)
        caught = sum(int((mk & th).sum()) for mk, th in scans)
        flagged = sum(int(mk.sum()) for mk, _ in scans)
        return through, caught, flagged

    t1, c1, _ = pass_counts(0)
    through, caught, flagged = pass_counts(1)
    assert through > 1000
    # the map-less detectors alone on the first pass; the robot's own map on the second
    assert caught / through >= 0.5
    assert caught / through >= 1.5 * c1 / t1
    assert caught / flagged >= 0.9          # and little else is flagged


def test_the_first_scans_are_not_scored_against_their_own_evidence(glass_run):
    out, _ = glass_run
    # the very first scan has no map at all: nothing the map test could flag
    assert not out[0][1].any()


def test_a_clean_room_masks_nothing():
    out, _ = _run(glass=False)
    valid = sum(int(np.isfinite(_scan(1, 1, walls(False), 0)[0].ranges).sum()) for _ in out)
    masked = sum(int(mk.sum()) for _, mk, _ in out)
    assert masked <= 0.005 * valid


def test_node_publishes_changed_reflections_latched():
    params = _params(**{"session_map.refresh_s": 1.0})
    sink = []
    core = NodeCore(params, lambda k, p: sink.append((k, bytes(p))), log=lambda _l: None,
                    mono_ns=lambda: 0, wall_ns=lambda: 0)
    assert core.publishes_reflections
    assert output_qos("reflections") == Q.MAP
    assert output_qos("reflections").durability == Q.MAP.durability
    scene = walls(True)
    static = Transform.from_rpy((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), "base_link", "laser")
    core.handle("tf_static", m.serialize(m.transforms_to_tfmsg([static], 1_000 * S)))
    path = drive(1)
    for i, (x, y) in enumerate(path):
        stamp = 1_000 * S + i * int(STEP_S * S)
        odom = Transform.from_rpy((x, y, 0.0), (0.0, 0.0, 0.0), "odom", "base_link")
        core.handle("tf", m.serialize(m.transforms_to_tfmsg([odom], stamp)))
        scan, _ = _scan(x, y, scene, stamp)
        core.handle("scan", m.serialize(m.scan_to_msg(scan)))
    grids = [m.deserialize(p, OCCUPANCY_GRID) for k, p in sink if k == "reflections"]
    assert grids
    # at most one per refresh period of scan time
    assert len(grids) <= len(path) * STEP_S / 1.0 + 1
    last = grids[-1]
    assert last.header.frame_id == "odom"
    data = np.asarray(last.data)
    assert set(np.unique(data).tolist()) <= {-1, 0, 100}
    assert (data == 100).sum() > 0
    # consecutive grids differ: an unchanged grid is not published again
    for a, b in itertools.pairwise(grids):
        assert a.info.width != b.info.width or not np.array_equal(a.data, b.data)


def test_reflections_resampled_on_odom_axes_match_a_plain_loop():
    """The published grid in odom equals, cell by cell, the session grid looked up at each odom
    cell centre through the correction (a plain loop)."""
    from sentinel_slam.apps.session_layer import reflections_in_odom
    from sentinel_slam.core.grid_map import GridMap

    rng = np.random.default_rng(4)
    data = rng.choice(np.array([-1, 0, 100], np.int8), size=(30, 40))
    grid = GridMap(data, 0.05, (1.0, -2.0, 0.0), "odom")
    yaw, tx, ty = math.radians(7.0), 0.3, -0.2
    corr = np.array([[math.cos(yaw), -math.sin(yaw), tx], [math.sin(yaw), math.cos(yaw), ty],
                     [0.0, 0.0, 1.0]])
    out = reflections_in_odom(grid, corr)
    assert out.origin[2] == 0.0
    assert out.frame == "odom"
    for r in range(out.height):
        for c in range(out.width):
            x, y = out.to_map(np.array([c + 0.5]), np.array([r + 0.5]))
            sx = corr[0, 0] * x[0] + corr[0, 1] * y[0] + corr[0, 2]
            sy = corr[1, 0] * x[0] + corr[1, 1] * y[0] + corr[1, 2]
            gc, gr = grid.to_grid(np.array([sx]), np.array([sy]))
            ci, ri = math.floor(gc[0]), math.floor(gr[0])
            want = grid.data[ri, ci] if 0 <= ci < grid.width and 0 <= ri < grid.height else -1
            assert out.data[r, c] == want
    # every session cell appears (the odom grid covers the rotated extent)
    assert (out.data == 100).sum() >= 0.9 * (data == 100).sum()
