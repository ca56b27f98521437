"""`sentinel live` with detectors that need a pose, over real DDS on loopback.

- `--map /map`: a participant here publishes an OccupancyGrid latched (reliable, transient
  local, keep last 1, as map_server does) *before* the node starts, then /tf and a scan stream;
  the node's /sentinel/beams masks the beams of a cabinet the map lacks; the map republished
  with the cabinet (as slam_toolbox republishes) unmasks them; a malformed map after it is
  dropped and the good map stays in use.
- `sentinel replay` of a bag with /map (the simulator's layout) feeds `sentinel live --map
  /map`, even when the replay starts after the map's recording time.
- Without a map, the switched-on map-less detectors get the odom pose from /tf live: their
  scores in /diagnostics are numbers, not "could not run".

Every process is started here with bounded timeouts and killed in teardown. The first waits
allow for a node that compiles its kernels (a machine's first run, or kernels changed since).
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

pytest.importorskip("cyclonedds")

from rosbags.rosbag2 import StoragePlugin, Writer

from sentinel_slam.core.grid_map import GridMap
from sentinel_slam.ros import messages as m
from sentinel_slam.ros.maps import OCCUPANCY_GRID, grid_to_msg
from sentinel_slam.transport import qos as Q
from sentinel_slam.transport.dds import DdsGraph

from .live_support import Collector, Proc, diag_values, domain_for, processes, until
from .test_live_map import (
    INC,
    MAP_ODOM,
    ODOM_BASE,
    ROOM,
    STALE_MAP_SEGMENTS,
    WORLD_CABINET_GONE,
    N,
    cabinet_beams,
    tf_edge,
)

pytestmark = [pytest.mark.dds, pytest.mark.slow]

SCAN, TF = m.MSGTYPES["scan"], m.MSGTYPES["tf"]
WORLD = WORLD_CABINET_GONE      # the stale map's cabinet was moved out



def _params(tmp_path, extra: str = "") -> str:
    p = tmp_path / "params.yaml"
    p.write_text("sentinel:\n  ros__parameters:\n    profile: paper\n    topics:\n"
                 "      depth: ''\n    live:\n      status_period_s: 1.0\n" + extra)
    return str(p)


def _scan_msg(stamp_ns: int):
    from sentinel_slam.types import Scan

    return m.scan_to_msg(Scan(WORLD, 0.0, INC, 0.1, 12.0, stamp_ns, "laser", scan_time=0.1))


def _odom_tf(stamp_ns: int, with_map: bool):
    tfs = [tf_edge(*ODOM_BASE, "odom", "base_link")]
    if with_map:
        tfs.insert(0, tf_edge(*MAP_ODOM, "map", "odom"))
    return m.transforms_to_tfmsg(tfs, stamp_ns)


class _Robot:
    """The robot side in this process: /tf_static latched, then /tf + /scan at 10 Hz."""

    def __init__(self, graph: DdsGraph, with_map: bool) -> None:
        self.with_map = with_map
        self.static = graph.writer("/tf_static", TF, Q.TF_STATIC_PUB)
        self.tf = graph.writer("/tf", TF, Q.TF)
        self.scan = graph.writer("/scan", SCAN, Q.SENSOR_DATA)
        self.static.publish(m.transforms_to_tfmsg([tf_edge(0, 0, 0, "base_link", "laser")],
                                                  time.time_ns()))

    def drive(self, n: int) -> list[int]:
        stamps = []
        for _ in range(n):
            st = time.time_ns()
            self.tf.publish(_odom_tf(st, self.with_map))
            self.scan.publish(_scan_msg(st))
            stamps.append(st)
            time.sleep(0.1)
        return stamps


def _start_live(procs, tmp_path, domain: int, duration_s: int, *args: str,
                extra: str = "") -> Proc:
    """`sentinel live` on the loopback domain with the test's parameter file (plus `extra`),
    `args` and a duration, registered with `procs` (killed at the end whatever happens)."""
    live = Proc(["live", "--loopback", "--domain-id", str(domain), "--params",
                 _params(tmp_path, extra), *args, "--duration", str(duration_s)],
                tmp_path / "live.log")
    procs.append(live)
    return live


def _replay(procs, tmp_path, domain: int, bag, *args: str) -> Proc:
    """`sentinel replay BAG` to the end; it must succeed and must not skip the bag's /map."""
    replay = Proc(["replay", str(bag), "--loopback", "--domain-id", str(domain), "--wait", "20",
                   *args, "--quiet"], tmp_path / "replay.log")
    procs.append(replay)
    assert replay.wait(60) == 0, replay.output()
    assert "skipping /map" not in replay.output()
    return replay


def _beams_by_stamp(c: Collector) -> dict[int, np.ndarray]:
    return {m.stamp_ns(b.header.stamp): np.asarray(b.intensities) for b in c.decoded("beams")}


def test_latched_map_before_the_node_masks_and_a_republished_map_replaces_it(tmp_path):
    domain = domain_for(21)
    room = GridMap.from_segments(STALE_MAP_SEGMENTS, 0.05)      # the stale map first
    furnished = GridMap.from_segments(ROOM, 0.05)                # then the updated one
    cab = cabinet_beams()
    pub = DdsGraph(domain, loopback=True)
    sub = DdsGraph(domain, loopback=True)
    c = Collector(sub)
    c.add("beams", "/sentinel/beams", SCAN, Q.DEFAULT)
    c.add("diag", "/diagnostics", m.MSGTYPES["diagnostics"], Q.DEFAULT)
    c.start()
    try:
        # map_server's publisher, before any node exists: only transient local brings it over
        map_w = pub.writer("/map", OCCUPANCY_GRID, Q.MAP)
        map_w.publish(grid_to_msg(room, time.time_ns()))
        robot = _Robot(pub, with_map=True)
        with processes() as procs:
            live = _start_live(procs, tmp_path, domain, 90, "--map", "/map")
            size = f"{room.width}x{room.height}"
            assert live.wait_for(f"map {size} in use", 120), live.output()
            assert until(lambda: robot.scan.matched and robot.tf.matched
                          and c.readers["beams"].matched, 20), live.output()
            first = robot.drive(20)
            assert until(lambda: len(_beams_by_stamp(c)) >= 15, 10), live.output()
            map_w.publish(grid_to_msg(furnished, time.time_ns()))
            assert live.wait_for("replacing the previous one", 30), live.output()
            second = robot.drive(20)
            assert until(lambda: sum(s in _beams_by_stamp(c) for s in second) >= 15, 10)
            bad = grid_to_msg(room, time.time_ns())
            bad.info.width += 1                          # header and cells disagree
            map_w.publish(bad)
            assert live.wait_for("dropped malformed map on /map", 20), live.output()
            third = robot.drive(10)
            assert until(lambda: sum(s in _beams_by_stamp(c) for s in third) >= 7, 10)
            assert live.terminate(10) == 0, live.output()
    finally:
        c.stop()
        sub.close()
        pub.close()
    beams = _beams_by_stamp(c)
    # a scan that overtakes its own /tf on a loaded machine is scored without the map pose
    # (its reason says so): the masks are checked on the scans scored with the map
    posed = {s for s, vals in _scan_diags(c).items() if "no map" not in vals["reason"]}
    before = np.array([beams[s] for s in first if s in beams and s in posed])
    after = np.array([beams[s] for s in second if s in beams])
    assert before.shape[1] == N
    assert len(before) >= 15
    assert len(after) >= 15
    assert np.all(before[:, cab] == 0.0)            # the first map still has the cabinet
    assert np.mean(before[:, ~cab] == 1.0) > 0.98
    assert np.mean(after[:, cab] == 1.0) > 0.9      # the republished map does not
    kept = np.array([beams[s] for s in third if s in beams])
    assert np.mean(kept[:, cab] == 1.0) > 0.9       # a bad map is dropped: the good one stays
    assert "mask " in live.output()                 # the status line's mask totals


def _write_bag(path, t0: int, seconds: float) -> None:
    room = GridMap.from_segments(STALE_MAP_SEGMENTS, 0.05)
    with Writer(path, version=8, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {
            "/map": w.add_connection("/map", OCCUPANCY_GRID, typestore=m.TYPESTORE,
                                     offered_qos_profiles=[m.qos_transient_local(1)]),
            "/tf_static": w.add_connection("/tf_static", TF, typestore=m.TYPESTORE,
                                           offered_qos_profiles=[m.qos_transient_local()]),
            "/tf": w.add_connection("/tf", TF, typestore=m.TYPESTORE,
                                    offered_qos_profiles=[m.qos_reliable()]),
            "/scan": w.add_connection("/scan", SCAN, typestore=m.TYPESTORE,
                                      offered_qos_profiles=[m.qos_sensor_data()]),
        }
        w.write(conns["/map"], t0, m.serialize(grid_to_msg(room, t0)))
        w.write(conns["/tf_static"], t0, m.serialize(m.transforms_to_tfmsg(
            [tf_edge(0, 0, 0, "base_link", "laser")], t0)))
        for i in range(round(seconds * 10)):
            st = t0 + 100_000_000 * (i + 1)
            w.write(conns["/tf"], st, m.serialize(_odom_tf(st, with_map=True)))
            w.write(conns["/scan"], st, m.serialize(_scan_msg(st)))


def test_replayed_bag_map_reaches_the_node_even_after_start_at(tmp_path):
    domain = domain_for(22)
    t0 = 1_700_000_000_000_000_000
    bag = tmp_path / "mapped"
    _write_bag(bag, t0, seconds=7.0)
    sub = DdsGraph(domain, loopback=True)
    c = Collector(sub)
    c.add("beams", "/sentinel/beams", SCAN, Q.DEFAULT)
    c.start()
    try:
        with processes() as procs:
            live = _start_live(procs, tmp_path, domain, 60, "--map", "/map")
            assert live.wait_for("subscribed to", 120), live.output()
            assert until(lambda: c.readers["beams"].matched, 20), live.output()
            _replay(procs, tmp_path, domain, bag, "--start-at", "1.0")
            assert until(lambda: len(c.decoded("beams")) >= 40, 10), live.output()
            assert live.terminate(10) == 0, live.output()
    finally:
        c.stop()
        sub.close()
    assert "in use" in live.output()
    rel = np.array([b.intensities for b in c.decoded("beams")])
    cab = cabinet_beams()
    # the scans before the map was installed carry no mask; the rest mask the cabinet
    masked = rel[np.all(rel[:, cab] == 0.0, axis=1)]
    # 60 scans after --start-at; the first wait for the map's preparation (well under 3 s)
    assert len(masked) >= 30, f"{len(masked)} of {len(rel)} scans masked the cabinet"
    assert np.mean(masked[:, ~cab] == 1.0) > 0.98


MAPLESS = """\
    detection:
      evidence:
        enabled: true
      mirror:
        enabled: true
      flicker:
        enabled: true
"""


def test_mapless_detectors_get_the_odom_pose_from_live_tf(tmp_path):
    domain = domain_for(23)
    pub = DdsGraph(domain, loopback=True)
    sub = DdsGraph(domain, loopback=True)
    c = Collector(sub)
    c.add("diag", "/diagnostics", m.MSGTYPES["diagnostics"], Q.DEFAULT)
    c.start()
    try:
        robot = _Robot(pub, with_map=False)
        with processes() as procs:
            live = _start_live(procs, tmp_path, domain, 60, extra=MAPLESS)
            assert live.wait_for("subscribed to", 120), live.output()
            assert "subscribed to /scan, /tf_static, /tf " in live.output()
            assert until(lambda: robot.scan.matched and robot.tf.matched
                          and c.readers["diag"].matched, 20), live.output()
            stamps = robot.drive(25)
            assert until(lambda: len(_scan_diags(c)) >= 20, 10), live.output()
            assert live.terminate(10) == 0, live.output()
    finally:
        c.stop()
        sub.close()
        pub.close()
    assert "| mask " in live.output()                  # the map-less mask totals
    diags = _scan_diags(c)
    assert set(diags) <= set(stamps)                 # every verdict is for a sent scan
    late = [diags[s] for s in sorted(diags)[5:]]
    assert len(late) >= 15
    for vals in late:
        for name in ("evidence", "mirror", "flicker"):
            assert math.isfinite(float(vals[name])), (name, vals)
        assert float(vals["flicker_judged"]) > 0


def _scan_diags(c: Collector) -> dict[int, dict[str, str]]:
    out = {}
    for d in c.decoded("diag"):
        vals = diag_values(d)
        if d.status[0].name == "sentinel" and vals.get("kind") == "scan":
            out[m.stamp_ns(d.header.stamp)] = vals
    return out


def _window(src, dst, lo_s: float, hi_s: float) -> bytes:
    """Copy the messages of `src` between `lo_s` and `hi_s` (s from its start) to `dst`, with
    its /map and /tf_static first (at the window's start, content unchanged): what `sentinel
    replay --start-at lo_s --stop-at hi_s` publishes. Returns the first /map payload."""
    from rosbags.highlevel import AnyReader

    latched, first_map = ("/map", "/tf_static"), None
    with AnyReader([src], default_typestore=m.TYPESTORE) as r, \
            Writer(dst, version=8, storage_plugin=StoragePlugin.MCAP) as w:
        lo, hi = r.start_time + round(lo_s * 1e9), r.start_time + round(hi_s * 1e9)
        conns = {}

        def put(c, t, raw):
            if c.id not in conns:
                conns[c.id] = w.add_connection(c.topic, c.msgtype, typestore=m.TYPESTORE)
            w.write(conns[c.id], t, raw)

        for c, t, raw in r.messages():
            if c.topic in latched and t < lo:
                put(c, lo - 1_000_000, raw)
                if c.topic == "/map" and first_map is None:
                    first_map = bytes(raw)
            elif lo <= t <= hi:
                put(c, t, raw)
    assert first_map is not None
    return first_map


def test_simulated_run_through_replay_masks_as_score_with_the_bag_map(tmp_path):
    """`sentinel simulate` -> `sentinel replay` -> `sentinel live --map /map`: the simulator's
    latched /map and its /tf reach the node, and every scan masks the same beams as `sentinel
    score --map /map` of the same messages offline.

    The map test carries its pose correction from scan to scan, so both sides start from the
    same scan: the window is cut into a bag of its own for the offline side, and the node gets
    the simulator's map (published latched here, as map_server would) before the window plays,
    so its first scan is scored with the map, as offline."""
    sim = pytest.importorskip("sentinel_slam.sim")
    from sentinel_slam.apps.scoring import score_bag
    from sentinel_slam.params import get_profile
    from sentinel_slam.ros.beams import beam_reliability
    from sentinel_slam.types import VerdictKind

    run = sim.simulate_run(sim.builtin_world("arena", condition="glass"), trial=0, seed=0)
    bag = tmp_path / "glass_00"
    sim.write_bag(run, bag, storage="mcap")
    lo, hi = 16.0, 26.0
    window = tmp_path / "window"
    map_payload = _window(bag, window, lo, hi)
    domain = domain_for(24)
    pub = DdsGraph(domain, loopback=True)
    sub = DdsGraph(domain, loopback=True)
    c = Collector(sub)
    c.add("beams", "/sentinel/beams", SCAN, Q.DEFAULT)
    c.add("diag", "/diagnostics", m.MSGTYPES["diagnostics"], Q.DEFAULT)
    c.start()
    try:
        pub.writer("/map", OCCUPANCY_GRID, Q.MAP).write(map_payload)
        with processes() as procs:
            live = _start_live(procs, tmp_path, domain, 120, "--map", "/map")
            assert live.wait_for(" in use", 120), live.output()
            assert until(lambda: c.readers["beams"].matched, 20), live.output()
            _replay(procs, tmp_path, domain, window)
            time.sleep(0.5)
            assert live.terminate(10) == 0, live.output()
    finally:
        c.stop()
        sub.close()
        pub.close()
    params = get_profile("paper").with_values({"topics.depth": ""})
    offline = []
    score_bag(window, None, params, lidar_only=True, map_spec="/map", on_verdict=offline.append)
    ref = {v.stamp_ns: v for v in offline if v.kind is VerdictKind.SCAN}
    beams = {m.stamp_ns(b.header.stamp): np.asarray(b.intensities)
             for b in c.decoded("beams")}
    assert len(beams) >= 0.9 * len(ref), f"{len(beams)} of {len(ref)} scans"
    diags = _scan_diags(c)
    masked = with_map = same = 0
    for s, rel in beams.items():
        # a scan before the window's first /tf has no map pose, here as offline
        agree = np.array_equal(rel, beam_reliability(ref[s], params)) and (
            s not in diags or ("no map" in diags[s]["reason"]) == ("no map" in ref[s].reason))
        same += agree
        masked += int(ref[s].n_masked)
        with_map += "no map" not in ref[s].reason
    # DDS keeps the order within a topic only: on a loaded machine a scan can overtake the /tf
    # sample it needs and is scored without the map pose, and the pose correction the map test
    # carries from scan to scan then differs a little for a few scans after it
    assert same >= 0.9 * len(beams), f"{same} of {len(beams)} scans as offline"
    assert with_map >= 0.9 * len(beams)
    assert masked > 0                                    # the glass is in view
