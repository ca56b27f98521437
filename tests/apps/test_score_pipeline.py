"""The scoring pipeline: bag -> Engine -> verdicts, against in-memory feeding and the formulas."""

from __future__ import annotations

import csv
import io
import math
import statistics
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from sentinel_slam.apps.scoring import MODE_CROSS, MODE_LIDAR, score_bag
from sentinel_slam.core import Engine
from sentinel_slam.params import DEFAULT_PROFILE, get_profile
from sentinel_slam.records import CsvSink
from sentinel_slam.ros import messages as m
from sentinel_slam.types import DepthFrame, GateState, Scan, VerdictKind

from .conftest import (
    CAMERA,
    EXTRINSIC,
    T0_NS,
    Entry,
    make_bag,
    make_scan,
    room_ranges,
    standard_entries,
    write_entries,
)


def in_memory(entries, params=None, lidar_only=False, end_ns=None):
    """Feed the boundary values of `entries` straight into an Engine (no bag)."""
    params = params or get_profile("paper")
    eng = Engine(params) if lidar_only else Engine(params, CAMERA, EXTRINSIC)
    out = []
    for e in sorted(entries, key=lambda e: e.bag_ns):
        if isinstance(e.value, Scan):
            out += eng.feed_scan(e.value)
        elif isinstance(e.value, DepthFrame) and not lidar_only:
            eng.feed_depth(e.value)
    out += eng.finish(end_ns if end_ns is not None else max(e.bag_ns for e in entries))
    return out


def csv_text(verdicts) -> str:
    buf = io.StringIO()
    CsvSink(buf).write_all(verdicts)
    return buf.getvalue()


def read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def assert_same_verdicts(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        for f in ("stamp_ns", "r_geo", "r_cross", "r", "validity", "variance", "n_beams",
                  "n_valid", "n_compare", "n_agree", "gate", "reason", "kind"):
            assert getattr(x, f) == getattr(y, f), f
        if x.adapted is None:
            assert y.adapted is None
        else:
            assert x.adapted.tobytes() == y.adapted.tobytes()


# --------------------------------------------------------------------------- identity


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_bag_path_identical_to_in_memory(tmp_path, storage):
    # Depth alternates between agreeing (2 m) and not (3.5 m) so the gate moves through states.
    entries = standard_entries(60, depth_z=lambda i: 2.0 if (i // 10) % 2 == 0 else 3.5,
                               odometry_hz=50, gap=(45, 1.6))
    write_entries(tmp_path / "in", entries, storage)
    got = []
    res = score_bag(tmp_path / "in", None, get_profile("paper"), csv_path=tmp_path / "v.csv",
                    on_verdict=got.append)
    ref = in_memory(entries)
    assert_same_verdicts(got, ref)
    assert (tmp_path / "v.csv").read_text() == csv_text(ref)  # same R to the last bit
    assert res.mode == MODE_CROSS
    states = {v.gate for v in ref}
    assert states == {GateState.PASS, GateState.DEGRADED, GateState.REJECT}
    assert res.watchdog == sum(v.kind is VerdictKind.WATCHDOG for v in ref) > 0


def _sim_run(condition, dropout):
    import dataclasses

    sim = pytest.importorskip("sentinel_slam.sim")
    if not hasattr(sim, "write_bag"):
        pytest.skip("simulator not available yet")
    world = sim.builtin_world("arena", condition=condition)
    world = dataclasses.replace(world, duration_s=20.0)
    if dropout is not None:
        world = dataclasses.replace(
            world, faults=dataclasses.replace(world.faults, dropouts=(dropout,)))
    return sim, sim.simulate_run(world, trial=1, seed=3)


def _as_recorded(scan):
    """The Scan a LaserScan message carries (its float fields are float32)."""
    return m.msg_to_scan(m.deserialize(m.serialize(m.scan_to_msg(scan)), m.MSGTYPES["scan"]))


def _sim_identity(tmp_path, condition, dropout, recorded):
    sim, run = _sim_run(condition, dropout)
    params = get_profile("paper")
    eng = Engine(params, run.camera, run.extrinsic)
    ref = []
    for _topic, stamp, value in run.events():
        if isinstance(value, Scan):
            ref += eng.feed_scan(_as_recorded(value) if recorded else value)
        elif isinstance(value, DepthFrame):
            eng.feed_depth(value)
        else:
            ref += eng.pace(stamp)
    bag = tmp_path / "sim"
    try:
        sim.write_bag(run, bag, storage="mcap")
    except NotImplementedError:
        pytest.skip("simulator write_bag not available yet")
    got = []
    res = score_bag(bag, None, params, csv_path=tmp_path / "v.csv", on_verdict=got.append)
    with AnyReader([bag], default_typestore=m.TYPESTORE) as r:
        end = r.end_time - 1
    ref += eng.finish(end)
    assert res.mode == MODE_CROSS
    assert res.scans == len(run.scans)
    assert res.depth_used > 0
    if dropout is not None:
        assert res.watchdog > 0
        assert res.gate["reject"] > 0
    assert_same_verdicts(got, ref)
    assert (tmp_path / "v.csv").read_text() == csv_text(ref)


@pytest.mark.parametrize(
    ("condition", "dropout"),
    [
        ("glass", None),
        ("mixed", (8.0, 2.5)),  # a dropout: watchdog ticks, REJECT and recovery
    ],
)
def test_identity_with_simulator_run(tmp_path, condition, dropout):
    """DESIGN.md: a simulated run fed in memory == the same run written and scored."""
    _sim_identity(tmp_path, condition, dropout, recorded=False)


def test_identity_with_simulator_run_as_recorded(tmp_path):
    """The bag path reproduces in-memory feeding of exactly what the bag carries (LaserScan
    floats as float32), isolating the pipeline from how the simulator rounds its values."""
    _sim_identity(tmp_path, "mixed", (8.0, 2.5), recorded=True)


def test_header_clock_offset_does_not_change_verdicts(tmp_path):
    """A driver stamping in another clock (sim time, unsynchronised host): the watchdog still
    measures the gap in bag time, and outputs are written at bag time."""
    base = standard_entries(30, gap=(12, 2.0), odometry_hz=20)
    shifted = standard_entries(30, gap=(12, 2.0), odometry_hz=20, header_offset_ns=-T0_NS + 5)
    write_entries(tmp_path / "a", base)
    write_entries(tmp_path / "b", shifted)
    # b: header stamps ~ 1.7e9 s, bag time ~ 5 ns... i.e. clocks 1.7e9 s apart.
    ra = score_bag(tmp_path / "a", tmp_path / "oa", csv_path=tmp_path / "a.csv")
    rb = score_bag(tmp_path / "b", tmp_path / "ob", csv_path=tmp_path / "b.csv")
    assert (tmp_path / "a.csv").read_text() == (tmp_path / "b.csv").read_text()
    assert ra.watchdog == rb.watchdog == 10
    with AnyReader([tmp_path / "ob"], default_typestore=m.TYPESTORE) as r:
        for c, t, d in r.messages():
            if c.topic == "/diagnostics":
                msg = r.deserialize(d, c.msgtype)
                assert t == m.stamp_ns(msg.header.stamp) - T0_NS + 5


# --------------------------------------------------------------------------- formulas


def _designed_scans():
    """Scans whose valid beams and their variance are chosen by hand."""
    rng = np.random.default_rng(7)
    cases = []
    for n_valid, spread in [(100, 0.1), (80, 1.0), (50, 2.5), (30, 0.0), (1, 0.0), (0, 0.0),
                            (90, 3.0)]:
        r = np.full(100, np.inf, np.float32)
        r[n_valid:n_valid + 5] = 0.01  # below range_min: invalid
        r[n_valid + 5:n_valid + 8] = 20.0  # above range_max: invalid
        r[100:] = np.inf
        vals = (3.0 + spread * rng.standard_normal(n_valid)).clip(0.2, 11.9).astype(np.float32)
        r[:n_valid] = vals
        cases.append(r[:100])
    return cases


RANGE_MIN_F32 = float(np.float32(0.15))


def _formula(ranges, rmin=RANGE_MIN_F32, rmax=12.0, alpha=0.6, var_max=2.0):
    valid = [float(b) for b in ranges if math.isfinite(b) and rmin < b < rmax]
    v = len(valid) / len(ranges)
    var = statistics.pvariance(valid) if valid else 0.0
    s = max(0.0, 1.0 - var / var_max) if len(valid) >= 2 else 0.0
    return alpha * v + (1 - alpha) * s, v, var


def test_known_validity_and_variance_give_formula_r_geo(tmp_path, cli):
    cases = _designed_scans()
    entries = []
    for i, r in enumerate(cases):
        scan = make_scan(T0_NS + i * 100_000_000, r, angle_increment=float(np.float32(0.06)))
        entries.append(Entry("/scan", m.MSGTYPES["scan"], scan.stamp_ns, m.scan_to_msg(scan),
                             scan))
    write_entries(tmp_path / "in", entries, "sqlite3")
    code, _, err = cli("score", tmp_path / "in", "--csv", tmp_path / "v.csv", "--no-progress",
                       "--profile", "paper")  # the paper's formula below
    assert code == 0, err
    rows = read_csv(tmp_path / "v.csv")
    assert len(rows) == len(cases)
    for row, r in zip(rows, cases, strict=True):
        r_geo, v, var = _formula(r)
        assert float(row["r_geo"]) == pytest.approx(r_geo, rel=1e-12, abs=1e-15)
        assert float(row["validity"]) == pytest.approx(v, rel=1e-15)
        assert float(row["variance"]) == pytest.approx(var, rel=1e-9, abs=1e-12)
        assert float(row["r"]) == float(row["r_geo"])  # LiDAR-only: R = R_geo
        assert "lidar-only" in row["reason"]
    assert "LiDAR-only mode: no depth topic" in err
    assert err.count("LiDAR-only mode") == 1


def test_two_second_gap_gives_timeout_verdicts_in_the_gap(tmp_path, cli):
    bag = make_bag(tmp_path / "in", "mcap", n_scans=40, depth=False, gap=(20, 2.0),
                   odometry_hz=50)
    code, _, err = cli("score", bag.path, "--out", tmp_path / "out", "--csv", tmp_path / "v.csv")
    assert code == 0, err
    rows = read_csv(tmp_path / "v.csv")
    stamps = [float(r["stamp"]) for r in rows]
    assert stamps == sorted(stamps)
    last_before = (T0_NS + 19 * 100_000_000) * 1e-9
    first_after = last_before + 2.0
    timeouts = [r for r in rows if r["reason"] == "timeout"]
    # Ticks at last + 1.0 s, then every scan period until the scans return (+2.0 s).
    assert len(timeouts) == 10
    for r in timeouts:
        assert last_before + 1.0 - 1e-6 <= float(r["stamp"]) < first_after
        assert float(r["r"]) == float(r["r_geo"]) == float(r["r_cross"]) == 0.0
    gates = [r["gate"] for r in timeouts]
    assert gates[:4] == ["degraded"] * 4
    assert gates[4:] == ["reject"] * 6  # the 5th frame with R < 0.3 enters REJECT
    # The returning scans need 10 good frames: the first 9 stay in REJECT.
    after = [r["gate"] for r in rows if float(r["stamp"]) >= first_after - 1e-9]
    assert after[:9] == ["reject"] * 9
    assert after[9] == "pass"
    assert "10 watchdog ticks" in err


def test_advance_frequency_does_not_change_verdicts(tmp_path):
    a = standard_entries(30, depth=False, gap=(10, 2.5))
    b = standard_entries(30, depth=False, gap=(10, 2.5), odometry_hz=100)
    write_entries(tmp_path / "a", a)
    write_entries(tmp_path / "b", b)
    score_bag(tmp_path / "a", None, csv_path=tmp_path / "a.csv")
    score_bag(tmp_path / "b", None, csv_path=tmp_path / "b.csv")
    assert (tmp_path / "a.csv").read_text() == (tmp_path / "b.csv").read_text()


# --------------------------------------------------------------------------- modes


def test_lidar_only_on_request(tmp_path, cli):
    bag = make_bag(tmp_path / "in", "mcap", n_scans=10)
    code, _, err = cli("score", bag.path, "--csv", tmp_path / "v.csv", "--lidar-only")
    assert code == 0, err
    rows = read_csv(tmp_path / "v.csv")
    assert all(r["r"] == r["r_geo"] and "lidar-only" in r["reason"] for r in rows)
    assert "mode     lidar-only (requested)" in err
    assert "LiDAR-only mode:" not in err  # asked for: no notice


def test_cross_modal_with_32fc1_depth_agrees(tmp_path):
    bag = make_bag(tmp_path / "in", "mcap", n_scans=10, encoding="32FC1")
    got = []
    res = score_bag(bag.path, None, on_verdict=got.append)
    assert res.mode == MODE_CROSS
    assert res.depth_used > 0
    later = [v for v in got if v.n_compare]
    assert later
    assert all(v.r_cross == 1.0 and v.n_compare == v.n_agree >= 10 for v in later)


def test_disagreeing_depth_lowers_r_cross(tmp_path):
    bag = make_bag(tmp_path / "in", "mcap", n_scans=10, depth_z=lambda i: 3.0)
    got = []
    score_bag(bag.path, None, on_verdict=got.append)
    compared = [v for v in got if v.n_compare]
    assert compared
    assert all(v.r_cross == 0.0 and v.n_agree == 0 for v in compared)


def test_extrinsic_from_parameters_matches_tf_static(tmp_path):
    with_tf = make_bag(tmp_path / "tf", "mcap", n_scans=12)
    no_tf = make_bag(tmp_path / "notf", "mcap", n_scans=12, tf_static=False)
    params = get_profile("paper").with_values({
        "extrinsic.fallback_to_parameters": True,
        "extrinsic.camera_in_laser_rpy": [-math.pi / 2, 0.0, -math.pi / 2],
    })
    a, b = [], []
    ra = score_bag(with_tf.path, None, params, on_verdict=a.append)
    rb = score_bag(no_tf.path, None, params, on_verdict=b.append)
    assert ra.extrinsic_source == "tf_static"
    assert rb.extrinsic_source == "parameters"
    assert any("extrinsic from parameters" in n for n in rb.notes)
    np.testing.assert_allclose(rb.extrinsic.matrix, ra.extrinsic.matrix, atol=1e-12)
    assert [(v.n_compare, v.n_agree, v.gate) for v in a] == \
        [(v.n_compare, v.n_agree, v.gate) for v in b]


# --------------------------------------------------------------------------- malformed data


def test_malformed_messages_are_scored_and_counted(tmp_path, cli):
    entries = standard_entries(20)
    scans = [e for e in entries if e.topic == "/scan"]
    empty = make_scan(scans[5].value.stamp_ns, np.zeros(0, np.float32))
    scans[5].msg, scans[5].value = m.scan_to_msg(empty), empty
    scans[8].msg = b"\x00\x01\x00\x00\x07"  # not a LaserScan: fails to deserialise
    depth = [e for e in entries if e.topic.endswith("image_rect_raw")]
    depth[3].msg = b"\x00\x01\x00\x00"
    bad = DepthFrame(np.zeros((CAMERA.height, CAMERA.width, 3), np.uint8), "rgb8",
                     depth[5].value.stamp_ns, CAMERA.frame)
    msg = m.depth_to_msg(DepthFrame(bad.image.reshape(CAMERA.height, -1), "rgb8",
                                    bad.stamp_ns, bad.frame))
    msg.width = CAMERA.width
    msg.step = CAMERA.width * 3
    depth[5].msg = msg
    write_entries(tmp_path / "in", entries, "mcap")
    code, _, err = cli("score", tmp_path / "in", "--out", tmp_path / "out", "--csv",
                       tmp_path / "v.csv")
    assert code == 0, err
    rows = read_csv(tmp_path / "v.csv")
    assert len(rows) == 20
    assert rows[5]["r_geo"] == "0.0"
    assert rows[5]["reason"].startswith("empty scan")
    assert rows[8]["r_geo"] == "0.0"
    assert rows[8]["reason"].startswith("undecodable scan")
    assert float(rows[8]["stamp"]) == pytest.approx(scans[8].bag_ns * 1e-9)
    assert "2 malformed" in err
    assert "/camera/depth/image_rect_raw x1" in err
    assert "/scan x1" in err
    assert err.count("encoding 'rgb8'") == 1
    assert any("unknown encoding" in r["reason"] for r in rows)
    # The garbage is still copied unchanged into OUT.
    with AnyReader([tmp_path / "out"], default_typestore=m.TYPESTORE) as r:
        raw = [bytes(d) for c, t, d in r.messages() if c.topic == "/scan" and t == scans[8].bag_ns]
    assert raw == [b"\x00\x01\x00\x00\x07"]


def test_summary_and_result(tmp_path, cli):
    bag = make_bag(tmp_path / "in", "sqlite3", n_scans=25, gap=(10, 1.5))
    code, _, err = cli("score", bag.path, "--out", tmp_path / "out", "--no-progress")
    assert code == 0, err
    assert len(err.strip().splitlines()) <= 12
    for text in ("scans    25 on /scan", "timeout verdicts", "pass ", "degraded ", "reject ",
                 "R        min", "mean", "mode     cross-modal", f"profile {DEFAULT_PROFILE}",
                 "extrinsic from tf_static", "(sqlite3,"):
        assert text in err
    res = score_bag(bag.path, None)
    d = res.as_dict()
    assert d["scans"] == 25
    assert d["verdicts"] == res.scans + res.watchdog
    assert sum(d["gate"].values()) == res.scans  # shares of scans; ticks counted apart
    assert sum(d["watchdog_gate"].values()) == res.watchdog
    assert math.isclose(sum(res.share(s) for s in GateState), 1.0)
    assert 0.0 <= d["r_min"] <= d["r_mean"] <= 1.0


def test_progress_flags(tmp_path, cli):
    bag = make_bag(tmp_path / "in", "mcap", n_scans=5, depth=False)
    _, _, err = cli("score", bag.path, "--csv", tmp_path / "a.csv", "--progress")
    assert "scoring" in err
    _, _, err = cli("score", bag.path, "--csv", tmp_path / "b.csv", "--no-progress")
    assert "scoring" not in err
    _, _, err = cli("score", bag.path, "--csv", tmp_path / "c.csv")  # not a terminal
    assert "scoring" not in err


def test_ros1_bag_scores_like_ros2(tmp_path):
    from rosbags.rosbag1 import Writer as Writer1
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ros1 = get_typestore(Stores.ROS1_NOETIC)
    ros1.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms",
                                     "tf2_msgs/msg/TFMessage"))
    entries = standard_entries(20, gap=(10, 1.5))
    write_entries(tmp_path / "ros2", entries, "mcap")
    conns = {}
    with Writer1(tmp_path / "in.bag") as w:
        for e in entries:
            if e.topic not in conns:
                conns[e.topic] = w.add_connection(
                    e.topic, e.msgtype, typestore=ros1, latching=int(e.topic == "/tf_static"))
            data = m.TYPESTORE.cdr_to_ros1(m.serialize(e.msg), e.msgtype)
            w.write(conns[e.topic], e.bag_ns, data)
    ra = score_bag(tmp_path / "ros2", None, csv_path=tmp_path / "a.csv")
    rb = score_bag(tmp_path / "in.bag", tmp_path / "out", csv_path=tmp_path / "b.csv")
    assert rb.mode == MODE_CROSS
    assert rb.storage == "mcap"
    assert (tmp_path / "a.csv").read_text() == (tmp_path / "b.csv").read_text()
    assert ra.scans == rb.scans == 20
    # OUT is a ROS 2 bag whose copied messages are the CDR form of the input.
    msgs = {}
    with AnyReader([tmp_path / "out"], default_typestore=m.TYPESTORE) as r:
        for c, t, d in r.messages():
            msgs.setdefault(c.topic, []).append((t, bytes(d)))
    want = {}
    for e in entries:
        want.setdefault(e.topic, []).append((e.bag_ns, m.serialize(e.msg)))
    for topic, lst in want.items():
        assert msgs[topic] == lst


def test_no_output_bag_and_lidar_only_constant_scene(tmp_path):
    bag = make_bag(tmp_path / "in", "mcap", n_scans=15, depth=False)
    got = []
    res = score_bag(bag.path, None, get_profile("paper"), on_verdict=got.append)
    assert res.out is None
    assert res.messages_out == 0
    assert res.mode == MODE_LIDAR
    assert [p.name for p in tmp_path.iterdir()] == ["in"]
    r_geo, _, _ = _formula(room_ranges())
    assert all(v.r_geo == pytest.approx(r_geo, rel=1e-12) for v in got)


def test_hour_long_gap_is_streamed_in_bounded_memory(tmp_path):
    import tracemalloc

    entries = standard_entries(6, depth=False, gap=(3, 3600.0))
    write_entries(tmp_path / "in", entries, "mcap")
    scans = [e.value for e in entries if e.topic == "/scan"]
    last, nxt = scans[2].stamp_ns, scans[3].stamp_ns
    period = round(float(np.float32(0.1)) * 1e9)
    first = last + 1_000_000_000
    expected = (nxt - 1 - first) // period + 1
    n, prev = 0, -1

    def count(v):
        nonlocal n, prev
        assert v.stamp_ns > prev
        prev = v.stamp_ns
        if v.kind is VerdictKind.WATCHDOG:
            assert last < v.stamp_ns < nxt
            n += 1

    tracemalloc.start()
    try:
        res = score_bag(tmp_path / "in", None, on_verdict=count)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert res.watchdog == n == expected > 35_000
    assert peak < 4 * 2**20  # 1.1 MiB measured; ~10 MiB when ~36k ticks are held at once
