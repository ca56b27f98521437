"""Bags written by the simulator, read back with rosbags; memory and bag feed the engine alike."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.rosbag2.metadata import QosDurability, QosReliability

from sentinel_slam.cli import main
from sentinel_slam.core import Engine
from sentinel_slam.params import get_profile
from sentinel_slam.ros import messages as m
from sentinel_slam.sim import builtin_world, simulate_run, write_bag
from sentinel_slam.types import DepthFrame, Scan


@pytest.fixture(scope="module")
def run():
    return simulate_run(builtin_world("arena", "mixed").with_duration(3.0), trial=0, seed=1)


def _read(path):
    with AnyReader([Path(path)], default_typestore=m.TYPESTORE) as r:
        conns = {c.topic: c for c in r.connections}
        msgs = [(c.topic, t, r.deserialize(raw, c.msgtype)) for c, t, raw in r.messages()]
    return conns, msgs


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_bag_round_trip(run, tmp_path, storage):
    out = tmp_path / "bag"
    write_bag(run, out, storage=storage)
    conns, msgs = _read(out)
    expected = {"/scan": (m.MSGTYPES["scan"], 30), "/camera/depth/image_rect_raw":
                (m.MSGTYPES["image"], 15), "/camera/depth/camera_info": (m.MSGTYPES["camera_info"],
                                                                          15),
                "/odometry/filtered": (m.MSGTYPES["odometry"], 150), "/tf": (m.MSGTYPES["tf"], 150),
                "/tf_static": (m.MSGTYPES["tf"], 1), "/ground_truth/odom":
                (m.MSGTYPES["odometry"], 150), "/wheel/odometry": (m.MSGTYPES["odometry"], 60),
                "/imu/data": (m.MSGTYPES["imu"], 204),
                "/map": ("nav_msgs/msg/OccupancyGrid", 1)}
    assert {t: (c.msgtype, c.msgcount) for t, c in conns.items()} == expected
    q = {t: c.ext.offered_qos_profiles[0] for t, c in conns.items()}
    assert q["/scan"].reliability == QosReliability.BEST_EFFORT
    assert q["/tf_static"].durability == QosDurability.TRANSIENT_LOCAL
    assert q["/map"].durability == QosDurability.TRANSIENT_LOCAL
    assert q["/odometry/filtered"].reliability == QosReliability.RELIABLE
    scans = [m.msg_to_scan(x) for t, _, x in msgs if t == "/scan"]
    assert all(np.array_equal(a.ranges, b.ranges, equal_nan=True) and a.stamp_ns == b.stamp_ns
               for a, b in zip(scans, run.scans, strict=True))
    imgs = [m.msg_to_depth(x) for t, _, x in msgs if t == "/camera/depth/image_rect_raw"]
    assert all(np.array_equal(a.image, b.image) for a, b in zip(imgs, run.depth_frames,
                                                                strict=True))
    gt = [m.odometry_to_pose(x) for t, _, x in msgs if t == "/ground_truth/odom"]
    assert np.allclose([p.x for p in gt], run.ground_truth.x)
    static = m.tfmsg_to_transforms(next(x for t, _, x in msgs if t == "/tf_static"))
    assert {(tr.target, tr.source) for _, tr in static} == {
        (t.target, t.source) for t in run.tf_static}
    # /tf: the localiser's map -> odom beside the EKF's odom -> base_link
    tf = [m.tfmsg_to_transforms(x) for t, _, x in msgs if t == "/tf"]
    assert all({(tr.target, tr.source) for _, tr in x} == {("map", "odom"), ("odom", "base_link")}
               for x in tf)
    # Log-time order equals the in-memory event order (the map first, once).
    assert msgs[0][0] == "/map"
    assert [t for t, _, _ in msgs[1:]] == [t for t, _, _ in run.events()]


def test_provenance_in_custom_data(run, tmp_path):
    out = tmp_path / "bag"
    write_bag(run, out)
    text = (out / "metadata.yaml").read_text()
    for key in ("sentinel_sim.condition: mixed", "sentinel_sim.depth_model: paper",
                "sentinel_sim.scan_qos: best_effort", "sentinel_sim.seed: '1'"):
        assert key in text


def _verdicts(stream, camera, extrinsic):
    eng = Engine(get_profile("paper"), camera, extrinsic)
    out = []
    for stamp, value in stream:
        if isinstance(value, Scan):
            out.extend(eng.feed_scan(value))
        elif isinstance(value, DepthFrame):
            out.extend(eng.pace(stamp))
            eng.feed_depth(value)
        else:
            out.extend(eng.pace(stamp))
    out.extend(eng.finish())
    return [(v.stamp_ns, v.r_geo, v.r_cross, v.r, v.gate, v.kind) for v in out]


def test_memory_and_bag_give_identical_verdicts(run, tmp_path):
    out = tmp_path / "bag"
    write_bag(run, out)
    _, msgs = _read(out)
    conv = []
    for topic, _, msg in msgs:
        stamp = m.stamp_ns(msg.header.stamp) if hasattr(msg, "header") else None
        if topic == "/scan":
            conv.append((stamp, m.msg_to_scan(msg)))
        elif topic == "/camera/depth/image_rect_raw":
            conv.append((stamp, m.msg_to_depth(msg)))
        elif topic in ("/tf", "/tf_static"):
            conv.append((m.tfmsg_to_transforms(msg)[0][0], None))
        else:
            conv.append((stamp, None))
    mem = [(s, v) for _, s, v in run.events()]
    assert _verdicts(mem, run.camera, run.extrinsic) == _verdicts(conv, run.camera, run.extrinsic)


def test_cli_writes_a_bag_and_refuses_bad_input(tmp_path, capsys):
    out = tmp_path / "sim"
    assert main(["simulate", "--condition", "glass", "--duration", "1", "--out", str(out),
                 "--quiet", "--storage", "sqlite3", "--dropout", "0.2:0.3"]) == 0
    conns, _ = _read(out)
    assert conns["/scan"].msgcount == 10 - 3
    assert main(["simulate", "--condition", "glass", "--out", str(out), "--quiet"]) == 2
    assert "exists" in capsys.readouterr().err
    assert main(["simulate", "--condition", "steam", "--out", str(tmp_path / "x"),
                 "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "unknown condition 'steam'" in err[0]
    assert not (tmp_path / "x").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]   # no temp leftovers


def test_scan_metadata_is_what_a_laserscan_carries(run):
    s = run.scans[0]
    back = m.msg_to_scan(m.deserialize(m.serialize(m.scan_to_msg(s)), m.MSGTYPES["scan"]))
    for f in ("angle_min", "angle_max", "angle_increment", "range_min", "range_max",
              "time_increment", "scan_time"):
        assert getattr(back, f) == getattr(s, f), f


def test_memory_and_bag_agree_through_a_dropout(tmp_path):
    from sentinel_slam.sim.world import FaultSpec

    w = builtin_world("arena", "glass").with_duration(6.0)
    run = simulate_run(w.with_faults(FaultSpec(dropouts=((2.0, 2.0),))), 0, 0)
    out = tmp_path / "bag"
    write_bag(run, out)
    _, msgs = _read(out)
    conv = []
    for topic, _, msg in msgs:
        if topic == "/scan":
            conv.append((m.stamp_ns(msg.header.stamp), m.msg_to_scan(msg)))
        elif topic == "/camera/depth/image_rect_raw":
            conv.append((m.stamp_ns(msg.header.stamp), m.msg_to_depth(msg)))
        elif topic in ("/tf", "/tf_static"):
            conv.append((m.tfmsg_to_transforms(msg)[0][0], None))
        else:
            conv.append((m.stamp_ns(msg.header.stamp), None))
    mem = _verdicts([(s, v) for _, s, v in run.events()], run.camera, run.extrinsic)
    assert any(k.name == "WATCHDOG" for *_, k in mem)
    assert mem == _verdicts(conv, run.camera, run.extrinsic)
