"""The live node with a reference map: dynamic /tf for the pose, /sentinel/beams, the mask in
the status line; equal to offline map-aware scoring of the same messages."""

from __future__ import annotations

import math

import numpy as np

from sentinel_slam.apps.live import NodeCore
from sentinel_slam.core import Engine
from sentinel_slam.core.grid_map import GridMap
from sentinel_slam.params import BEAM_SUITE, get_profile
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
        r[phantom] = (r[phantom] * 1.5).astype(np.float32)   # a mirror ghost 50 % farther
    return r


def _scan(i: int, ranges: np.ndarray) -> Scan:
    return Scan(ranges, 0.0, INC, 0.1, 12.0, T0 + i * S // 10, "laser", scan_time=0.1)


def tf_edge(x, y, yaw, parent, child):
    return Transform.from_rpy((x, y, 0.0), (0.0, 0.0, yaw), parent, child)


def _compose():
    mo = tf_edge(*MAP_ODOM, "", "").matrix @ tf_edge(*ODOM_BASE, "", "").matrix
    return float(mo[0, 3]), float(mo[1, 3]), math.atan2(mo[1, 0], mo[0, 0])


POSE = _compose()               # base_link in the map (both yaws add up to 0.3 rad)


def _messages(n: int = 20):
    """(key, payload) in arrival order: /tf_static once, then per scan the /tf at its stamp
    (map -> odom, odom -> base_link), then the scan; scans 10.. have a phantom sector."""
    out = [("tf_static", m.serialize(m.transforms_to_tfmsg([tf_edge(0, 0, 0, "base_link", "laser")],
                                                           T0)))]
    for i in range(n):
        st = T0 + i * S // 10
        tfs = [tf_edge(*MAP_ODOM, "map", "odom"), tf_edge(*ODOM_BASE, "odom", "base_link")]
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
    assert "flags only: /scan_adapted keeps them" in line   # the paper's gate mode: scan
    assert "| profile paper, lidar-only" in line
    assert " by beam_cross, map, ghost" in line               # what makes the mask
    found = line.split("| found ")[1]                        # what was found, in words
    assert "off-map 400 b/10 scans" in found
    # with gate.mode mask the masked beams leave /scan_adapted: no such note
    masking = NodeCore(params.with_detectors(*BEAM_SUITE).with_values({"gate.mode": "mask"}),
                       lambda k, p: None, log=lambda _: None, mono_ns=lambda: 0,
                       wall_ns=lambda: 0, ref_map=grid)
    for key, payload in _messages():
        masking.handle(key, payload)
    assert masking.beams_masked == 10 * 40
    assert "mask 400 of" in masking.status_line()
    assert "keeps them" not in masking.status_line()

    # offline: the same scans, map and transforms through MapAware and a fresh engine
    eng = Engine(params.with_detectors(*BEAM_SUITE))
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


# --------------------------------------------------------------------------- the map topic

# A cabinet in front of the x = 4 wall, in view of the laser, in a map made before it was
# moved out: the laser now sees the wall behind it, returns behind a wall the map knows (as a
# mirror's ghosts are). A cabinet the map lacks would be an object the map test never masks.
CABINET = np.array([[3.5, 0.8, 3.5, 1.6]])


def room_ranges(segments: np.ndarray) -> np.ndarray:
    from sentinel_slam.core.map_consistency import cast_rays

    x, y, yaw = POSE
    a = yaw + np.arange(N) * INC
    t, _ = cast_rays(np.cos(a), np.sin(a), segments - np.array([x, y, x, y]))
    return t.astype(np.float32)


WORLD_WITH_CABINET = room_ranges(np.vstack([ROOM, CABINET]))
WORLD_CABINET_GONE = room_ranges(ROOM)
STALE_MAP_SEGMENTS = np.vstack([ROOM, CABINET])   # the map still has the cabinet


def scan_messages(i0: int, n: int, ranges: np.ndarray):
    """Per scan i0..i0+n-1: the /tf at its stamp (map -> odom -> base_link), then the scan."""
    out = []
    for i in range(i0, i0 + n):
        st = T0 + i * S // 10
        tfs = [tf_edge(*MAP_ODOM, "map", "odom"), tf_edge(*ODOM_BASE, "odom", "base_link")]
        out.append(("tf", m.serialize(m.transforms_to_tfmsg(tfs, st))))
        out.append(("scan", m.serialize(m.scan_to_msg(_scan(i, ranges)))))
    return out


def static_tf():
    return ("tf_static", m.serialize(m.transforms_to_tfmsg(
        [tf_edge(0, 0, 0, "base_link", "laser")], T0)))


def map_payload(grid) -> bytes:
    from sentinel_slam.ros.maps import grid_to_msg
    from sentinel_slam.transport.dds_codec import encode

    return bytes(encode(grid_to_msg(grid, T0)))


def _beams(out):
    return np.array([m.deserialize(p, m.MSGTYPES["scan"]).intensities
                     for k, p in out if k == "beams"])


def cabinet_beams() -> np.ndarray:
    """The beams the cabinet shortens (vs the bare room), less two at either end: those a
    stale map masks (where a wall ends is known only to half a cell: a beam beside the end
    may have passed it)."""
    cab = room_ranges(np.vstack([ROOM, CABINET])) < room_ranges(ROOM) - 0.05
    idx = np.flatnonzero(cab)
    cab[idx[:2]] = cab[idx[-2:]] = False
    return cab


def test_map_topic_masks_and_a_newer_map_replaces_it():
    """The first map has a cabinet the world no longer has: the beams to the wall behind it
    are masked; the map republished without it (as slam_toolbox would) unmasks them; the same
    map again changes nothing."""
    room = GridMap.from_segments(STALE_MAP_SEGMENTS, 0.05)       # the stale map first
    furnished = GridMap.from_segments(ROOM, 0.05)                 # then the updated one
    world = WORLD_CABINET_GONE
    cab = cabinet_beams()
    assert 20 < cab.sum() < 200
    out, logs = [], []
    params = get_profile("paper").with_values({"topics.depth": ""})
    core = NodeCore(params, lambda k, p: out.append((k, bytes(p))), log=logs.append,
                    mono_ns=lambda: 0, wall_ns=lambda: 0, map_topic="/map",
                    background_maps=False)
    assert core.publishes_beams                   # the map detectors run with the map
    core.handle(*static_tf())
    for key, payload in scan_messages(0, 3, world):
        core.handle(key, payload)
    diag = [m.deserialize(p, m.MSGTYPES["diagnostics"]) for k, p in out if k == "diagnostics"]
    assert "no map yet" in {kv.key: kv.value for kv in diag[-1].status[0].values}["reason"]
    assert "3 scans before a map on /map" in core.status_line()

    core.handle("map", map_payload(room))
    size = f"{room.width}x{room.height}"
    assert any(f"map {size} in use" in x for x in logs)
    out.clear()
    for key, payload in scan_messages(3, 5, world):
        core.handle(key, payload)
    rel = _beams(out)
    assert rel.shape == (5, N)
    assert np.all(rel[:, cab] == 0.0)               # this map still has the cabinet
    assert np.mean(rel[:, ~cab] == 1.0) > 0.98

    core.handle("map", map_payload(furnished))
    assert any("replacing the previous one" in x for x in logs)
    out.clear()
    for key, payload in scan_messages(8, 5, world):
        core.handle(key, payload)
    rel = _beams(out)
    assert np.mean(rel[:, cab] == 1.0) > 0.9        # now it is gone from the map too
    assert np.mean(rel == 1.0) > 0.98

    n_logs = len(logs)
    core.handle("map", map_payload(furnished))     # republished unchanged
    assert core.maps.unchanged == 1
    assert core.maps.offered == 2
    assert len(logs) == n_logs
    assert f"map {size} from /map (3 received)" in core.status_line()


def test_live_map_topic_equals_map_aware_with_the_same_grid():
    """The topic path and the file path give the same masks for the same grid."""
    grid = GridMap.from_segments(STALE_MAP_SEGMENTS, 0.05)
    world = WORLD_CABINET_GONE
    params = get_profile("paper").with_values({"topics.depth": ""})
    results = []
    for kw in ({"ref_map": grid}, {"map_topic": "/map", "background_maps": False}):
        out = []
        core = NodeCore(params, lambda k, p, o=out: o.append((k, bytes(p))),
                        log=lambda _: None, mono_ns=lambda: 0, wall_ns=lambda: 0, **kw)
        core.handle(*static_tf())
        if "map_topic" in kw:
            core.handle("map", map_payload(grid))
        for key, payload in scan_messages(0, 6, world):
            core.handle(key, payload)
        results.append(_beams(out))
    assert results[0].shape == (6, N)
    assert np.array_equal(results[0], results[1])


def test_bad_maps_are_dropped_counted_and_warned_once():
    from sentinel_slam.ros.maps import grid_to_msg
    from sentinel_slam.transport.dds_codec import encode

    logs = []
    params = get_profile("paper").with_values({"topics.depth": "",
                                               "live.max_message_bytes": 65536})
    core = NodeCore(params, lambda k, p: None, log=logs.append, mono_ns=lambda: 0,
                    wall_ns=lambda: 0, map_topic="/map", background_maps=False)
    msg = grid_to_msg(GridMap.from_segments(ROOM, 0.05), T0)
    msg.info.width += 1                              # header and cells disagree
    core.handle("map", bytes(encode(msg)))
    core.handle("map", bytes(encode(msg)))
    msg.info.width, msg.info.resolution = msg.info.width - 1, 0.0   # no resolution
    core.handle("map", bytes(encode(msg)))
    core.handle("map", b"\x00\x01\x00\x00garbage")   # not an OccupancyGrid
    big = GridMap(np.zeros((300, 300), np.int8), 0.05)   # 90000 cells > 65536 bytes
    core.handle("map", bytes(encode(grid_to_msg(big, T0))))
    assert core.stats.dropped == {"malformed map": 3, "malformed message": 1,
                                  "oversized message": 1}
    assert core.stats.malformed["map"] == 1
    assert sum("dropped malformed map on /map" in x for x in logs) == 1
    assert sum("dropped oversized message on /map" in x for x in logs) == 1
    assert core.aware.grid is None
    assert core.maps.offered == 0


def test_map_inbox_prepares_off_the_caller_and_keeps_only_the_newest():
    import threading

    from sentinel_slam.apps.live_map import MapInbox

    gate, prepared = threading.Event(), []

    def prepare(g):
        gate.wait(10)
        if g.resolution_m == 0.5:
            raise ValueError("unusable")
        prepared.append(g)

    inbox = MapInbox(prepare)
    a, b, c = (GridMap(np.full((4, 4), v, np.int8), 0.05) for v in (0, 50, 100))
    assert inbox.offer(a)                            # returns at once: the worker blocks
    assert inbox.offer(b)
    assert inbox.offer(c)
    assert not inbox.offer(GridMap(c.data.copy(), 0.05))   # equal to the last one offered
    assert inbox.take() is None
    gate.set()
    assert inbox.wait_idle(10)
    assert prepared == [a, c]
    assert inbox.take() is c
    assert inbox.take() is None
    assert (inbox.offered, inbox.superseded, inbox.unchanged) == (3, 2, 1)
    assert inbox.offer(GridMap(a.data, 0.5))
    assert inbox.wait_idle(10)
    assert inbox.failed == 1
    assert "unusable" in inbox.last_error
    assert inbox.take() is None


def test_background_map_reaches_the_node_without_blocking_handle():
    grid = GridMap.from_segments(STALE_MAP_SEGMENTS, 0.05)
    world = WORLD_CABINET_GONE
    out = []
    params = get_profile("paper").with_values({"topics.depth": ""})
    core = NodeCore(params, lambda k, p: out.append((k, bytes(p))), log=lambda _: None,
                    mono_ns=lambda: 0, wall_ns=lambda: 0, map_topic="/map")
    core.handle(*static_tf())
    core.handle("map", map_payload(grid))
    assert core.maps.wait_idle(30)
    core.tick()                                      # the node loop installs it
    assert core.aware.grid is not None
    assert np.array_equal(core.aware.grid.data, grid.data)
    for key, payload in scan_messages(0, 2, world):
        core.handle(key, payload)
    assert np.all(_beams(out)[:, cabinet_beams()] == 0.0)


# --------------------------------------------------------------------------- map-less poses

MAPLESS = {"topics.depth": "", "detection.sector.without_map": True,
           "detection.beam_cross.without_map": True, "detection.evidence.enabled": True,
           "detection.mirror.enabled": True, "detection.flicker.enabled": True}


def _detection(verdicts):
    # as text, so a NaN score ("could not run") equals a NaN score
    return [{k: repr((r.score, r.reason, sorted(r.values.items()))) for k, r in
             v.detection.items()} for v in verdicts]


def test_mapless_detectors_get_the_odom_pose_live_as_offline():
    """Without a map the node subscribes to /tf and feeds the map-less detectors the odom
    pose exactly as bag scoring does (OdomFeed on the same TF messages)."""
    from sentinel_slam.apps.live import subscribed_inputs
    from sentinel_slam.ros.odom_feed import OdomFeed

    params = get_profile("paper").with_values(MAPLESS)
    world = room_ranges(np.vstack([ROOM, CABINET]))
    msgs = [static_tf(), *scan_messages(0, 12, world)]
    clock = [0]
    core = NodeCore(params, lambda k, p: None, log=lambda _: None, mono_ns=lambda: clock[0],
                    wall_ns=lambda: clock[0])
    assert core.wants_tf
    assert core.aware is None
    assert core.publishes_beams                      # the map-less masks go to /sentinel/beams
    assert subscribed_inputs(core) == ["scan", "tf_static", "tf"]
    live = []
    core.driver.feed = _recording(core.driver.feed, live)
    for key, payload in msgs:
        core.handle(key, payload)
    assert core.odom.poses == 12
    # the last scans wait for the odometry after their sweep until the clock ends the wait
    assert len([v for v in live if v.kind is VerdictKind.SCAN]) < 12
    clock[0] = round(params.deskew.max_wait_s * 1e9) + 200_000_000
    core.tick()
    live_scans = [v for v in live if v.kind is VerdictKind.SCAN]
    assert len(live_scans) == 12
    for res in live_scans[-1].detection.values():
        assert res.reason != "no odom pose"
    for name in ("evidence", "mirror", "flicker"):
        assert math.isfinite(live_scans[-1].detection[name].score)

    eng = Engine(params)
    feed = OdomFeed(eng)
    offline = []
    for key, payload in msgs:
        msg = m.deserialize(payload, m.MSGTYPES["scan" if key == "scan" else "tf"])
        if key == "scan":
            scan = m.msg_to_scan(msg)
            feed.set_laser_frame(scan.frame)         # as bag scoring does
            offline.extend(eng.feed_scan(scan))
        else:
            feed.on_tf(m.tfmsg_to_transforms(msg), static=key == "tf_static")
    assert _detection(live_scans) == _detection(offline)

    # without /tf the same detectors say so (what the node reported before it subscribed)
    blind = NodeCore(params, lambda k, p: None, log=lambda _: None, mono_ns=lambda: 0,
                     wall_ns=lambda: 0)
    got = []
    blind.driver.feed = _recording(blind.driver.feed, got)
    for key, payload in msgs:
        if key == "scan":
            blind.handle(key, payload)
    assert got[-1].detection["evidence"].reason == "no odom pose"


def _recording(feed, sink):
    def wrapped(event):
        vs = feed(event)
        sink.extend(vs)
        return vs
    return wrapped


def test_subscriptions_follow_what_the_detectors_need():
    from sentinel_slam.apps.live import input_qos, subscribed_inputs
    from sentinel_slam.transport import qos as Q

    params = get_profile("paper").with_values({"topics.depth": ""})

    def core(**kw):
        return NodeCore(params, lambda k, p: None, log=lambda _: None, **kw)

    assert subscribed_inputs(core()) == ["scan"]  # LiDAR-only, no detector: no TF at all
    with_camera = get_profile("paper")
    assert subscribed_inputs(NodeCore(with_camera, lambda k, p: None, log=lambda _: None)) == \
        ["scan", "depth", "camera_info", "tf_static"]
    assert subscribed_inputs(core(ref_map=GridMap.from_segments(ROOM, 0.05))) == \
        ["scan", "tf_static", "tf"]
    assert subscribed_inputs(core(map_topic="/map")) == ["scan", "tf_static", "tf", "map"]
    assert core(map_topic="/map").topics["map"] == "/map"
    # map_server / slam_toolbox: reliable, transient local, keep last 1
    assert input_qos("map") == Q.MAP == Q.QosProfile(Q.RELIABLE, Q.TRANSIENT_LOCAL, 1)
    assert Q.incompatibilities(Q.MAP, input_qos("map")) == []
    # a volatile map publisher cannot give a late joiner its map: DDS refuses the match
    assert Q.incompatibilities(Q.DEFAULT, input_qos("map")) == ["durability"]


def test_when_map_detectors_get_the_odom_pose_beside_a_map():
    """With a map the map-less detectors stand down unless `when_map`; those that run beside
    it still get the odom pose from /tf (they used to report "no odom pose" on every scan)."""
    grid = GridMap.from_segments(ROOM, 0.05)
    beside = {**MAPLESS, **{f"detection.{k}.when_map": True for k in
                            ("evidence", "mirror", "flicker")}}

    def core(values):
        return NodeCore(get_profile("paper").with_values(values), lambda k, p: None,
                        log=lambda _: None, mono_ns=lambda: 0, wall_ns=lambda: 0, ref_map=grid)

    assert core(MAPLESS).odom is None
    node = core(beside)
    assert node.odom is not None
    world = room_ranges(np.vstack([ROOM, CABINET]))
    for key, payload in [static_tf(), *scan_messages(0, 12, world)]:
        node.handle(key, payload)
    assert node.odom.poses == 12
