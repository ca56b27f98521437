"""Bad input to `sentinel score`: exit code 2, one line naming what and where, no OUT left."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from rosbags.rosbag2 import StoragePlugin, Writer

from sentinel_slam.ros import messages as m

from .conftest import leftovers, make_bag, standard_entries, tree_digest, write_entries


def assert_clean_failure(cli, args, out: Path, *needles: str, csv: Path | None = None):
    code, stdout, err = cli(*args)
    assert code == 2, err
    assert stdout == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("sentinel: error: ")
    assert "Traceback" not in err
    for n in needles:
        assert n in lines[0], lines[0]
    for p in (out, csv):
        if p is not None:
            assert not p.exists()
            assert leftovers(p.parent, p.name) == []
    return lines[0]


@pytest.fixture
def good(tmp_path_factory):
    return make_bag(tmp_path_factory.mktemp("good") / "in", "mcap", n_scans=6)


def test_missing_bag(tmp_path, cli):
    out = tmp_path / "out"
    assert_clean_failure(cli, ["score", tmp_path / "nope", "--out", out], out,
                         "bag not found", str(tmp_path / "nope"))


def test_directory_that_is_not_a_bag(tmp_path, cli):
    (tmp_path / "empty").mkdir()
    out = tmp_path / "out"
    assert_clean_failure(cli, ["score", tmp_path / "empty", "--out", out], out,
                         "not a ROS 2 bag", "empty")


def test_not_a_bag_file(tmp_path, cli):
    (tmp_path / "x.txt").write_text("hello")
    out = tmp_path / "out"
    assert_clean_failure(cli, ["score", tmp_path / "x.txt", "--out", out], out, "not a bag")


@pytest.mark.parametrize(
    ("storage", "suffix", "message"),
    [("mcap", ".mcap", "File end magic is invalid"),
     ("sqlite3", ".db3", "database disk image is malformed")],
)
def test_truncated_bag(tmp_path, cli, storage, suffix, message):
    bag = make_bag(tmp_path / "in", storage, n_scans=40)
    (f,) = bag.path.glob(f"*{suffix}")
    data = f.read_bytes()
    f.write_bytes(data[: len(data) // 2])
    out, csv = tmp_path / "out", tmp_path / "v.csv"
    before = tree_digest(bag.path)
    line = assert_clean_failure(cli, ["score", bag.path, "--out", out, "--csv", csv], out,
                                message, "cannot read bag", str(bag.path), csv=csv)
    assert line.count("\n") == 0
    assert tree_digest(bag.path) == before


def test_bag_without_scan_topic(tmp_path, cli):
    entries = [e for e in standard_entries(5, odometry_hz=10) if e.topic != "/scan"]
    write_entries(tmp_path / "in", entries)
    out = tmp_path / "out"
    assert_clean_failure(cli, ["score", tmp_path / "in", "--out", out], out,
                         "scan topic /scan not found", "no LaserScan topic")


def test_scan_topic_under_another_name_is_suggested(tmp_path, cli):
    entries = standard_entries(5, depth=False)
    for e in entries:
        if e.topic == "/scan":
            e.topic = "/lidar/scan"
    write_entries(tmp_path / "in", entries)
    out = tmp_path / "out"
    assert_clean_failure(cli, ["score", tmp_path / "in", "--out", out], out,
                         "scan topic /scan not found", "/lidar/scan", "topics.scan")


def test_scan_topic_of_wrong_type(tmp_path, cli):
    entries = [e for e in standard_entries(5, odometry_hz=10) if e.topic != "/scan"]
    for e in entries:
        if e.topic == "/odometry/filtered":
            e.topic = "/scan"
    write_entries(tmp_path / "in", entries)
    out = tmp_path / "out"
    assert_clean_failure(cli, ["score", tmp_path / "in", "--out", out], out,
                         "nav_msgs/msg/Odometry", "expected sensor_msgs/msg/LaserScan")


def test_bag_with_no_scans(tmp_path, cli):
    with Writer(tmp_path / "in", version=8, storage_plugin=StoragePlugin.SQLITE3) as w:
        w.add_connection("/scan", m.MSGTYPES["scan"], typestore=m.TYPESTORE)
    out = tmp_path / "out"
    assert_clean_failure(cli, ["score", tmp_path / "in", "--out", out], out,
                         "/scan", "has no messages")


@pytest.mark.parametrize(
    ("text", "needle"),
    [("sentinel: {ros__parameters: {gate: {pass_above: [}}}", "not valid YAML"),
     ("sentinel:\n  ros__parameters:\n    gate:\n      pass_abov: 0.7\n", "gate.pass_abov"),
     ("sentinel:\n  ros__parameters:\n    fusion:\n      beta: 1.5\n", "fusion.beta")],
)
def test_malformed_parameter_file(tmp_path, cli, good, text, needle):
    pf = tmp_path / "p.yaml"
    pf.write_text(text)
    out = tmp_path / "out"
    assert_clean_failure(cli, ["score", good.path, "--out", out, "--params", pf], out, needle,
                         str(pf))


def test_missing_parameter_file(tmp_path, cli, good):
    out = tmp_path / "out"
    assert_clean_failure(cli, ["score", good.path, "--out", out, "--params", tmp_path / "no.yaml"],
                         out, "parameter file not found")


def test_existing_output_refused_then_forced(tmp_path, cli, good):
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    code, _, err = cli("score", good.path, "--out", out)
    assert code == 2
    assert "output exists" in err
    assert "--force" in err
    assert (out / "keep.txt").read_text() == "mine"
    assert leftovers(tmp_path, "out") == []
    code, _, err = cli("score", good.path, "--out", out, "--force")
    assert code == 0, err
    assert not (out / "keep.txt").exists()
    assert (out / "metadata.yaml").exists()


def test_existing_csv_refused(tmp_path, cli, good):
    csv = tmp_path / "v.csv"
    csv.write_text("old")
    out = tmp_path / "out"
    code, _, err = cli("score", good.path, "--out", out, "--csv", csv)
    assert code == 2
    assert "output exists" in err
    assert csv.read_text() == "old"
    assert not out.exists()


@pytest.mark.parametrize("where", ["same", "inside"])
def test_output_over_input_refused_even_with_force(tmp_path, cli, where):
    bag = make_bag(tmp_path / "in", "mcap", n_scans=4)
    before = tree_digest(bag.path)
    out = bag.path if where == "same" else bag.path / "sub"
    code, _, err = cli("score", bag.path, "--out", out, "--force")
    assert code == 2
    assert "the input bag" in err
    assert str(bag.path.resolve()) in err
    assert tree_digest(bag.path) == before


def test_nothing_to_write(cli, good):
    code, _, err = cli("score", good.path)
    assert code == 2
    assert "--out" in err


def test_depth_without_camera_info(tmp_path, cli):
    write_entries(tmp_path / "in", standard_entries(6, camera_info=False))
    out = tmp_path / "out"
    assert_clean_failure(cli, ["score", tmp_path / "in", "--out", out], out,
                         "camera_info topic /camera/depth/camera_info", "--lidar-only")


def test_depth_in_unsupported_encoding(tmp_path, cli):
    entries = standard_entries(6)
    for e in entries:
        if e.topic.endswith("image_rect_raw"):
            e.msg.encoding = "rgb8"
    write_entries(tmp_path / "in", entries)
    out = tmp_path / "out"
    assert_clean_failure(cli, ["score", tmp_path / "in", "--out", out], out,
                         "encoding 'rgb8'", "/camera/depth/image_rect_raw", "--lidar-only")


def test_depth_without_extrinsic(tmp_path, cli):
    write_entries(tmp_path / "in", standard_entries(6, tf_static=False))
    out = tmp_path / "out"
    line = assert_clean_failure(cli, ["score", tmp_path / "in", "--out", out], out,
                                "no transform from laser frame 'laser'",
                                "'camera_depth_optical_frame'", "/tf_static",
                                "fallback_to_parameters")
    assert str(tmp_path / "in") in line
    # --lidar-only needs no extrinsic.
    code, _, err = cli("score", tmp_path / "in", "--out", out, "--lidar-only")
    assert code == 0, err


def test_uncalibrated_camera_info(tmp_path, cli):
    entries = standard_entries(6)
    for e in entries:
        if e.topic.endswith("camera_info"):
            e.msg.k = e.msg.k * 0.0
    write_entries(tmp_path / "in", entries)
    out = tmp_path / "out"
    assert_clean_failure(cli, ["score", tmp_path / "in", "--out", out], out,
                         "bad camera model", "CameraInfo on /camera/depth/camera_info")


def test_input_left_unchanged_after_a_good_run(tmp_path, cli):
    bag = make_bag(tmp_path / "in", "sqlite3", n_scans=10)
    before = tree_digest(bag.path)
    code, _, err = cli("score", bag.path, "--out", tmp_path / "out", "--csv", tmp_path / "v.csv")
    assert code == 0, err
    assert tree_digest(bag.path) == before
    assert leftovers(tmp_path, "out") == []
    assert leftovers(tmp_path, "v.csv") == []


def test_unreadable_bag_permissions(tmp_path, cli):
    import os

    if os.geteuid() == 0:
        pytest.skip("root reads everything")
    bag = make_bag(tmp_path / "in", "mcap", n_scans=4)
    (f,) = bag.path.glob("*.mcap")
    f.chmod(0)
    try:
        out = tmp_path / "out"
        assert_clean_failure(cli, ["score", bag.path, "--out", out], out, "cannot read bag")
    finally:
        f.chmod(0o644)
        shutil.rmtree(tmp_path / "out", ignore_errors=True)
