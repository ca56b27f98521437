"""The live node with a reference map: dynamic /tf for the pose, /sentinel/beams, the mask in
the status line; equal to offline map-aware scoring of the same messages."""

from __future__ import annotations

import math

import numpy as np

from sentinel_slam.apps.live import NodeCore
from sentinel_slam.core import Engine
from sentinel_slam.core.grid_map import GridMap
from sentinel_slam.params import get_profile
from sentinel_slam.ros import messages as m
from sentinel_slam.ros.map_aware import MapAware
from sentinel_slam.types import Scan, Transform, VerdictKind

S = 1_000_000_000
T0 = 1_700_000_000 * S
ROOM = np.array([[0, 0, 4, 0], [4, 0, 4, 3], [4, 3, 0, 3], [0, 3, 0, 0]], float)
N = 720
INC = 2 * math.pi / N
MAP_ODOM, ODOM_BASE = (1.0, 0.5, 0.1), (0.5, 0.7, 0.2)


def _ranges(phantom: slice | None = None) -> np.ndarray:
    from sentinel_slam.core.map_consistency import cast_rays

    x, y, yaw = POSE
    a = yaw + np.arange(N) * INC
    t, _ = cast_rays(np.cos(a), np.sin(a), ROOM - np.array([x, y, x, y]))
    r = t.astype(np.float32)
    if phantom is not None:
        r[phantom] = (r[phantom] * 0.5).astype(np.float32)   # a person 50 % nearer
    return r


def _scan(i: int, ranges: np.ndarray) -> Scan:
    return Scan(ranges, 0.0, INC, 0.1, 12.0, T0 + i * S // 10, "laser", scan_time=0.1)


def _tf(x, y, yaw, parent, child):
    return Transform.from_rpy((x, y, 0.0), (0.0, 0.0, yaw), parent, child)


def _compose():
    mo = _tf(*MAP_ODOM, "", "").matrix @ _tf(*ODOM_BASE, "", "").matrix
    return float(mo[0, 3]), float(mo[1, 3]), math.atan2(mo[1, 0], mo[0, 0])


POSE = _compose()               # base_link in the map (both yaws add up to 0.3 rad)


def _messages(n: int = 20):
    """(key, payload) in arrival order: /tf_static once, then per scan the /tf at its stamp
    (map -> odom, odom -> base_link), then the scan; scans 10.. have a phantom sector."""
    out = [("tf_static", m.serialize(m.transforms_to_tfmsg([_tf(0, 0, 0, "base_link", "laser")],
                                                           T0)))]
    for i in range(n):
        st = T0 + i * S // 10
        tfs = [_tf(*MAP_ODOM, "map", "odom"), _tf(*ODOM_BASE, "odom", "base_link")]
        out.append(("tf", m.serialize(m.transforms_to_tfmsg(tfs, st))))
        out.append(("scan", m.serialize(m.scan_to_msg(
            _scan(i, _ranges(slice(100, 140) if i >= 10 else None))))))
    return out


def test_live_node_masks_with_the_map_and_publishes_beams():
    grid = GridMap.from_segments(ROOM, 0.05)
    out, logs = [], []
    params = get_profile("paper").with_values({"topics.depth": ""})
    core = NodeCore(params, lambda k, p: out.append((k, bytes(p))), log=logs.append,
                    mono_ns=lambda: 0, wall_ns=lambda: 0, ref_map=grid)
    for key, payload in _messages():
        core.handle(key, payload)
    beams = [m.deserialize(p, m.MSGTYPES["scan"]) for k, p in out if k == "beams"]
    assert len(beams) == 20
    rel = np.array([b.intensities for b in beams])
    assert np.all(rel[:10] == 1.0)                       # the room as the map says
    assert np.all(rel[10:, 100:140] == 0.0)              # the phantom sector masked
    assert core.beams_masked == 10 * 40
    line = core.status_line()
    assert "mask 400 of" in line
    assert "| profile paper, lidar-only" in line

    # offline: the same scans, map and transforms through MapAware and a fresh engine
    eng = Engine(params.with_values({"detection.enabled": True}))
    aware = MapAware(eng, grid=grid)
    masks = []
    for key, payload in _messages():
        if key == "scan":
            scan = m.msg_to_scan(m.deserialize(payload, m.MSGTYPES["scan"]))
            assert aware.before_scan(scan) == ""
            v = eng.feed_scan(scan)[-1]
            assert v.kind is VerdictKind.SCAN
            masks.append(v.mask)
        else:
            aware.on_tf(m.tfmsg_to_transforms(m.deserialize(payload, m.MSGTYPES["tf"])),
                        static=key == "tf_static")
    assert np.array_equal(np.array(masks), rel == 0.0)


def test_live_node_without_a_pose_says_so_and_without_a_map_ignores_tf():
    grid = GridMap.from_segments(ROOM, 0.05)
    out = []
    params = get_profile("paper").with_values({"topics.depth": ""})
    core = NodeCore(params, lambda k, p: out.append((k, bytes(p))), log=lambda _: None,
                    mono_ns=lambda: 0, wall_ns=lambda: 0, ref_map=grid)
    scan = m.serialize(m.scan_to_msg(_scan(0, _ranges())))
    core.handle("scan", scan)                            # no TF at all
    diag = [m.deserialize(p, m.MSGTYPES["diagnostics"]) for k, p in out if k == "diagnostics"]
    reason = {kv.key: kv.value for kv in diag[-1].status[0].values}["reason"]
    assert "no map pose" in reason
    plain = NodeCore(params, lambda k, p: None, log=lambda _: None, mono_ns=lambda: 0,
                     wall_ns=lambda: 0)
    assert plain.aware is None
    plain.handle("tf", _messages(1)[1][1])               # accepted and ignored
    assert "mask" not in plain.status_line()
