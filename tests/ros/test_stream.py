"""The stream pipeline: the one place that builds and feeds an Engine, one transform buffer per
stream, every pose / mount / map as a driver event, the map note joined once, the feeds
decided from the parameters and what is given."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

from sentinel_slam.core.driver import MapEvent, MountEvent, PoseEvent
from sentinel_slam.params import BEAM_SUITE, get_profile
from sentinel_slam.ros.map_aware import REASON_NO_MAP, REASON_NO_POSE
from sentinel_slam.ros.stream import Stream
from sentinel_slam.ros.tf import TfTree
from sentinel_slam.sim import builtin_world, simulate_run
from sentinel_slam.sim.localisation import map_to_odom, rasterised_map
from sentinel_slam.types import CameraModel, DepthFrame, Scan, Transform, VerdictKind

SRC = Path(__file__).resolve().parents[2] / "src" / "sentinel_slam"
STREAM = SRC / "ros" / "stream.py"
MAPLESS = ("evidence", "mirror", "flicker")


def _constructed(path: Path, names: tuple[str, ...]) -> list[int]:
    """Lines of `path` that call one of `names` (a bare name or an attribute)."""
    lines = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Call):
            f = node.func
            name = f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) \
                else None
            if name in names:
                lines.append(node.lineno)
    return lines


def test_only_the_stream_builds_an_engine_or_a_driver():
    # outside tests, every Engine is built (and so fed) by the stream pipeline
    hits = {p.relative_to(SRC).as_posix(): _constructed(p, ("Engine", "Driver"))
            for p in sorted(SRC.rglob("*.py"))}
    hits = {k: v for k, v in hits.items() if v}
    assert set(hits) == {"ros/stream.py"}, hits
    # the check sees a construction where there is one
    assert _constructed(STREAM, ("Engine",))
    assert _constructed(STREAM, ("Driver",))


def test_outside_the_core_nothing_scores_scans_but_the_stream():
    # scans, depth frames and the clock reach an engine through a driver, which only the
    # stream builds; the one engine call the live node needs is the stream's skip_ticks
    calls = ("feed_scan", "feed_depth", "advance", "skip_ticks", "set_camera")
    hits = {}
    for p in sorted(SRC.rglob("*.py")):
        rel = p.relative_to(SRC).as_posix()
        if rel.startswith("core/"):
            continue
        lines = list(_constructed(p, calls))
        if lines:
            hits[rel] = lines
    assert set(hits) <= {"ros/stream.py", "apps/live.py"}, hits
    assert "apps/live.py" not in hits or "self.stream.skip_ticks(" in (
        SRC / "apps" / "live.py").read_text()


@pytest.fixture(scope="module")
def arena():
    run = simulate_run(builtin_world("arena", "glass").with_duration(3.0), trial=0, seed=1)
    return run, rasterised_map(run.world, stamp_ns=run.start_ns), map_to_odom(run)


def _params(when_map: bool = False, session: bool = False):
    p = get_profile("paper").with_detectors(*BEAM_SUITE, *MAPLESS)
    values = {f"detection.{k}.when_map": when_map for k in MAPLESS}
    values["session_map.enabled"] = session
    return p.with_values(values)


def _play(stream: Stream, run, localiser, tf: bool = True) -> list:
    """The run's messages into `stream` as a bag scorer hands them; the scan verdicts (those
    a TF message released too, and at the end those still waiting)."""
    out = []
    for topic, stamp, value in run.events():
        if topic == "/tf_static" and tf:
            stream.on_tf([(stamp, t) for t in value], static=True)
        elif topic == "/tf" and tf:
            extra = [localiser[stamp]] if stamp in localiser else []
            stream.on_tf([(stamp, t) for t in [*extra, *value]])
            out += [v for v in stream.take_released() if v.kind is VerdictKind.SCAN]
        elif isinstance(value, CameraModel):
            stream.on_camera(value)
        elif isinstance(value, DepthFrame):
            stream.on_depth(value)
        elif isinstance(value, Scan):
            out += [v for v in stream.on_scan(value) if v.kind is VerdictKind.SCAN]
    return out + [v for v in stream.flush() if v.kind is VerdictKind.SCAN]


def test_the_feeds_follow_the_parameters_and_what_is_given(arena):
    _, grid, _ = arena
    assert Stream(_params()).odom is not None                 # map-less detectors, no map
    with_map = Stream(_params(), ref_map=grid)
    assert with_map.aware is not None
    assert with_map.odom is None
    both = Stream(_params(when_map=True), ref_map=grid)
    assert both.aware is not None
    assert both.odom is not None
    topic = Stream(_params(), map_topic="/map")
    assert topic.aware is not None
    assert topic.aware.grid is None
    plain = Stream(get_profile("paper"))
    assert (plain.aware, plain.odom, plain.session) == (None, None, None)
    assert not plain.wants_tf
    session = Stream(get_profile("paper").with_values({"session_map.enabled": True}))
    # the session map without a map reads the odom pose, through its layer
    assert session.session is not None
    assert session.odom is not None
    assert session.odom.engine is session.session


def test_one_transform_buffer_per_stream(arena):
    run, grid, _ = arena
    s = Stream(_params(when_map=True), ref_map=grid, tf_configures=True)
    assert s.aware.tf is s.tf
    assert s.odom.tf is s.tf
    tree = TfTree()
    s.on_tf([(run.start_ns, t) for t in run.tf_static], static=True)
    for t in run.tf_static:
        tree.add(t, static=True)
    laser = run.scans[0].frame
    # the driver's static chains are the buffer's, composed as a tree composes them
    got = s.driver.tf.lookup("base_link", laser)
    assert got is not None
    assert np.array_equal(got.matrix, tree.lookup("base_link", laser).matrix)
    assert np.array_equal(s.tf.static_lookup("base_link", laser).matrix, got.matrix)


def test_poses_mounts_and_maps_reach_the_engine_only_as_driver_events(arena, monkeypatch):
    run, grid, localiser = arena
    s = Stream(_params(when_map=True), ref_map=grid)
    seen: list[object] = []
    inside = [0]
    feed_iter = s.driver.feed_iter

    def recording(event):
        seen.append(event)
        inside[0] += 1
        try:
            yield from feed_iter(event)
        finally:
            inside[0] -= 1

    monkeypatch.setattr(s.driver, "feed_iter", recording)
    for name in ("feed_pose", "set_mount", "set_map", "feed_scan", "feed_depth"):
        method = getattr(s.engine, name)

        def guarded(*a, _m=method, _n=name, **k):
            assert inside[0], f"engine.{_n} called outside the driver"
            return _m(*a, **k)

        monkeypatch.setattr(s.engine, name, guarded)
    verdicts = _play(s, run, localiser)
    assert len(verdicts) == len(run.scans)
    kinds = {type(e) for e in seen}
    assert {MountEvent, MapEvent, PoseEvent} <= kinds
    frames = {e.frame for e in seen if isinstance(e, PoseEvent)}
    assert frames == {"map", "odom"}   # the map pose and, with when_map, the odom pose
    late = verdicts[len(verdicts) // 2:]
    assert not any("no odom pose" in v.reason for v in late)
    assert all(np.isfinite(v.detection["evidence"].score) for v in late)


def test_the_map_note_joins_the_scan_verdicts_reason_once(arena):
    run, grid, _ = arena
    s = Stream(_params(), ref_map=grid)
    verdicts = _play(s, run, {}, tf=False)   # no TF: no map pose for any scan
    assert verdicts
    assert all(v.reason.count(REASON_NO_POSE) == 1 for v in verdicts)
    waiting = Stream(_params(), map_topic="/map")
    v = waiting.on_scan(run.scans[0])[-1]
    assert v.reason.split("; ").count(REASON_NO_MAP) == 1


def test_an_undecodable_scan_is_served_by_no_feed(arena):
    run, grid, _ = arena
    s = Stream(_params(), ref_map=grid)
    first = run.scans[0]
    empty = Scan(np.zeros(0, np.float32), first.angle_min, first.angle_increment,
                 first.range_min, first.range_max, first.stamp_ns, first.frame)
    v = list(s.scan_iter(empty, undecodable="undecodable scan"))[-1][-1]
    assert v.reason.startswith("undecodable scan")
    assert REASON_NO_POSE not in v.reason
    assert s.aware.counts.scans_without_pose == 0


def test_a_restarted_stream_keeps_static_tf_camera_and_map(arena):
    run, grid, _ = arena
    s = Stream(_params(), ref_map=grid, tf_configures=True)
    s.on_tf([(run.start_ns, t) for t in run.tf_static], static=True)
    s.on_camera(run.camera)
    s.on_scan(run.scans[0])
    assert s.driver.extrinsic is not None
    r = s.restarted()
    assert r.engine is not s.engine
    assert r.tf is not s.tf
    assert r.aware.grid is grid
    assert r.driver.camera is run.camera
    laser = run.scans[0].frame
    assert np.array_equal(r.tf.static_lookup("base_link", laser).matrix,
                          s.tf.static_lookup("base_link", laser).matrix)
    assert r.engine.counters.scans == 0


def test_a_given_engine_is_driven_as_it_is():
    from sentinel_slam.core.engine import Engine

    eng = Engine(get_profile("paper"))
    s = Stream(eng.params, engine=eng)
    s.feed(MountEvent(Transform.identity("base_link", "laser")))
    assert s.engine is eng
    assert s.driver.engine is eng


def test_the_documented_stream_loop_runs(arena):
    """docs/engine.md's example, on a simulated run's messages."""
    run, _, _ = arena
    text = (SRC.parents[1] / "docs" / "engine.md").read_text()
    block = text.split("## Feeding a stream", 1)[1].split("```python\n", 1)[1].split("```", 1)[0]
    scope = {"messages": run.events(), "end_ns": run.end_ns}
    exec(compile(block, "docs/engine.md", "exec"), scope)
    verdicts = scope["verdicts"]
    scans = [v for v in verdicts if v.kind is VerdictKind.SCAN]
    assert len(scans) == len(run.scans)
    # the camera was configured from the messages (cross-modal scores), and the map-less
    # detectors of the deployment profile read the odom pose from /tf
    assert any(v.r_cross > 0 for v in scans)
    late = scans[len(scans) // 2:]
    assert not any("no odom pose" in v.reason for v in late)
    assert scope["stream"].odom.poses > 0


# ---------------------------------------------------------------- the wait for the odometry

T0 = 1_700_000_000_000_000_000
SWEEP_NS = 500_000_000   # a 2 Hz scanner: its sweep lasts half a second


def _waiting_stream(**values) -> Stream:
    p = get_profile("deployment")
    s = Stream(p.with_values(values) if values else p)
    s.on_tf([(T0 - 10**9, Transform.identity("base_link", "laser"))], static=True)
    return s


def _odom(s: Stream, t_ns: int) -> None:
    """One odometry TF: the base turning at 1 rad/s in place."""
    yaw = (t_ns - T0) * 1e-9
    s.on_tf([(t_ns, Transform.from_rpy((0.0, 0.0, 0.0), (0.0, 0.0, yaw), target="odom",
                                       source="base_link"))])


def _sweep_scan(t_ns: int, n: int = 360) -> Scan:
    return Scan(np.full(n, 3.0, np.float32), -np.pi, 2 * np.pi / n, 0.1, 20.0, t_ns, "laser",
                time_increment=SWEEP_NS * 1e-9 / (n - 1), scan_time=SWEEP_NS * 1e-9)


def _spy_deskew(s: Stream) -> list[str]:
    """How each scan's odom pose was found (the ScanContext's deskew), as the engine asks."""
    seen: list[str] = []
    ask = s.engine.poses.laser_in

    def laser_in(frame, stamp_ns, end_ns=None):
        got = ask(frame, stamp_ns, end_ns)
        if frame == "odom" and end_ns is not None:
            seen.append(got.deskew if got is not None else "none")
        return got

    s.engine.poses.laser_in = laser_in
    return seen


def _scans(verdicts) -> list:
    return [v for v in verdicts if v.kind is VerdictKind.SCAN]


def test_a_scan_waits_for_the_odometry_after_its_sweep_and_is_interpolated():
    s = _waiting_stream()
    seen = _spy_deskew(s)
    for k in range(-5, 1):
        _odom(s, T0 + k * 20_000_000)
    scan = _sweep_scan(T0)
    assert s.on_scan(scan) == []                 # its last beam is newer than the odometry
    assert s.held == 1
    _odom(s, T0 + SWEEP_NS // 2)
    assert s.take_released() == []               # mid-sweep: still waiting
    _odom(s, T0 + SWEEP_NS)                      # at its last beam: scored now
    got = _scans(s.take_released())
    assert [v.scan for v in got] == [scan]
    assert seen == ["interpolated"]
    assert s.waited_out == 0


def test_a_stalled_odometry_delays_a_verdict_by_at_most_max_wait_in_stamp_time():
    s = _waiting_stream()
    seen = _spy_deskew(s)
    _odom(s, T0 - 20_000_000)
    _odom(s, T0)
    scan = _sweep_scan(T0)
    assert s.on_scan(scan) == []
    wait_ns = round(s.params.deskew.max_wait_s * 1e9)
    assert s.clock(T0 + SWEEP_NS + wait_ns - 1) == []           # still within its wait
    got = _scans(s.clock(T0 + SWEEP_NS + wait_ns))
    assert [v.scan for v in got] == [scan]
    assert seen == ["extrapolated"]                              # the first beam's twist
    assert (s.held, s.waited_out) == (1, 1)
    # a later scan's stamp ends the wait too (a bag whose odometry stopped)
    nxt = _sweep_scan(T0 + 2 * SWEEP_NS)
    assert s.on_scan(nxt) == []
    later = _sweep_scan(T0 + 4 * SWEEP_NS)
    assert [v.scan for v in _scans(s.on_scan(later))] == [nxt]
    assert [v.scan for v in _scans(s.flush())] == [later]        # the end: nothing waits


def test_no_timeout_verdict_passes_a_scan_that_waits():
    # the paper's 1 s timeout; a wait longer than it, so the clock can pass the moment a
    # timeout would be due if the waiting scan had not arrived
    s = _waiting_stream(**{"watchdog.timeout_periods": 0.0, "deskew.max_wait_s": 2.0})
    _odom(s, T0 - SWEEP_NS - 20_000_000)
    first = _sweep_scan(T0 - SWEEP_NS)
    s.on_scan(first)
    _odom(s, T0)                                  # covers the first scan's sweep
    assert [v.scan for v in _scans(s.take_released())] == [first]
    held = _sweep_scan(T0)
    assert s.on_scan(held) == []
    # without `held`, a timeout would be due at first + 1 s = T0 + 0.5 s
    assert s.clock(T0 + 900_000_000) == []
    _odom(s, T0 + SWEEP_NS)
    assert [v.scan for v in _scans(s.take_released())] == [held]
    assert s.clock(T0 + 900_000_000) == []        # the watchdog re-armed at the held scan
    ticks = s.clock(T0 + 1_200_000_000)
    assert ticks
    assert all(v.kind is VerdictKind.WATCHDOG and v.stamp_ns >= T0 + 10**9 for v in ticks)


def test_what_arrives_behind_a_waiting_scan_is_fed_after_it_in_order():
    s = _waiting_stream()
    order: list[str] = []
    feed_iter = s.driver.feed_iter

    def recording(event):
        order.append(type(event).__name__)
        yield from feed_iter(event)

    s.driver.feed_iter = recording
    _odom(s, T0)
    first, second = _sweep_scan(T0), _sweep_scan(T0 + SWEEP_NS)
    s.on_scan(first)
    frame = DepthFrame(np.zeros((2, 2), np.float32), "32FC1", T0 + 100_000_000, "camera")
    s.on_depth(frame)
    s.on_scan(second)
    assert "DepthEvent" not in order
    assert "ScanEvent" not in order
    _odom(s, T0 + 2 * SWEEP_NS)                   # covers both sweeps
    got = _scans(s.take_released())
    assert [v.scan for v in got] == [first, second]
    fed = [e for e in order if e in ("ScanEvent", "DepthEvent")]
    assert fed == ["ScanEvent", "DepthEvent", "ScanEvent"]


def test_no_wait_without_the_odom_pose_or_with_max_wait_zero():
    scan = _sweep_scan(T0)
    plain = Stream(get_profile("paper"))                  # no map-less detector: no odom pose
    assert _scans(plain.on_scan(scan))[-1].scan is scan
    off = _waiting_stream(**{"deskew.max_wait_s": 0.0})
    _odom(off, T0)
    assert _scans(off.on_scan(scan))[-1].scan is scan
    assert off.held == 0
    fresh = _waiting_stream()                              # no odometry seen yet
    assert _scans(fresh.on_scan(scan))[-1].scan is scan


def test_a_scan_stamped_before_a_waiting_one_releases_it_first():
    s = _waiting_stream()
    _odom(s, T0)
    held = _sweep_scan(T0)
    s.on_scan(held)
    back = _sweep_scan(T0 - 10 * SWEEP_NS)      # the clock jumped back
    got = _scans(s.on_scan(back))
    assert [v.scan for v in got] == [held, back]
