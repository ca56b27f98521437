"""`sentinel simulate` -> `sentinel score --map /map`: the path a localised robot takes, equal to
the in-memory path bit for bit; map files, bad maps, /sentinel/beams, Foxglove's readers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sentinel_slam.apps.scoring import score_bag
from sentinel_slam.cli import main
from sentinel_slam.core import Engine
from sentinel_slam.params import BEAM_SUITE, DEFAULT_PROFILE, get_profile
from sentinel_slam.ros import messages as m
from sentinel_slam.ros.map_aware import MapAware
from sentinel_slam.ros.maps import write_map_file
from sentinel_slam.sim import builtin_world, simulate_run, write_bag
from sentinel_slam.sim.localisation import map_to_odom, rasterised_map
from sentinel_slam.types import CameraModel, DepthFrame, Scan, VerdictKind

PARAMS = get_profile("paper").with_detectors(*BEAM_SUITE)


@pytest.fixture(scope="module")
def glass(tmp_path_factory):
    run = simulate_run(builtin_world("arena", "glass").with_duration(4.0), trial=0, seed=2)
    path = tmp_path_factory.mktemp("sim") / "glass"
    write_bag(run, path)
    return run, path


def _memory_masks(run):
    """The in-memory path: the same rasterised map, the same TF the bag carries (EKF odom ->
    base_link, the localiser's map -> odom, the static mounts), fed in the same order."""
    eng = Engine(PARAMS, run.camera, run.extrinsic)
    aware = MapAware(eng, grid=rasterised_map(run.world, stamp_ns=run.start_ns))
    localiser = map_to_odom(run)
    out = []
    for topic, stamp, value in run.events():
        if topic == "/tf_static":
            aware.on_tf([(stamp, t) for t in value], static=True)
        elif topic == "/tf":
            extra = [localiser[stamp]] if stamp in localiser else []
            aware.on_tf([(stamp, t) for t in [*extra, *value]])
        elif isinstance(value, CameraModel):
            eng.set_camera(value, run.extrinsic)
        elif isinstance(value, DepthFrame):
            eng.feed_depth(value)
        elif isinstance(value, Scan):
            note = aware.before_scan(value)
            v = eng.feed_scan(value)[-1]
            out.append((v.mask, v.detection, note))
    return out


def test_bag_path_masks_equal_the_in_memory_path(glass):
    run, path = glass
    got = []

    def on(v):
        if v.kind is VerdictKind.SCAN:
            got.append((v.mask, v.detection, v.reason))

    res = score_bag(path, None, PARAMS, on_verdict=on, map_spec="/map")
    mem = _memory_masks(run)
    assert len(got) == len(mem) == len(run.scans)
    for (mb, db, _), (mm, dm, _) in zip(got, mem, strict=True):
        assert np.array_equal(mb, mm)
        assert set(db) == set(dm)
        for name in db:
            assert db[name].n_flagged == dm[name].n_flagged
            assert np.array_equal([db[name].score], [dm[name].score], equal_nan=True)
    # the map did work: the glass obstacle's see-through returns are masked
    assert res.beams_masked > 0.05 * res.beams_valid
    assert res.map_counts["scans_with_map"] >= len(run.scans) - 1


def test_cli_score_with_the_bag_map_a_map_file_and_sentinel_map(glass, tmp_path, capsys):
    _, path = glass
    assert main(["score", str(path), "--map", "/map", "--csv", str(tmp_path / "a.csv"),
                 "--out", str(tmp_path / "out"), "--no-progress"]) == 0
    err = capsys.readouterr().err
    assert "map      topic /map" in err
    assert "masked" in err
    assert "profile" in err
    # the same map as a file
    from sentinel_slam.ros.maps import grid_from_msg

    with m_reader(path) as msgs:
        grid = grid_from_msg(next(x for t, x in msgs if t == "/map"))
    yaml_path = write_map_file(grid, tmp_path / "mapdir")
    assert main(["score", str(path), "--map", str(yaml_path), "--csv", str(tmp_path / "b.csv"),
                 "--quiet", "--no-progress"]) == 0
    a = (tmp_path / "a.csv").read_text()
    b = (tmp_path / "b.csv").read_text()
    assert a == b
    # sentinel map builds a loadable map from the bag's scans and TF
    assert main(["map", str(path), "--out", str(tmp_path / "built"), "--until", "2"]) == 0
    assert "occupied" in capsys.readouterr().err
    assert main(["score", str(path), "--map", str(tmp_path / "built" / "map.yaml"), "--csv",
                 str(tmp_path / "c.csv"), "--quiet", "--no-progress"]) == 0


class m_reader:  # a tiny context manager over a bag's decoded messages
    def __init__(self, path):
        self.path = Path(path)

    def __enter__(self):
        from rosbags.highlevel import AnyReader

        self.r = AnyReader([self.path], default_typestore=m.TYPESTORE)
        self.r.open()
        return ((c.topic, self.r.deserialize(raw, c.msgtype)) for c, _, raw in self.r.messages())

    def __exit__(self, *exc):
        self.r.close()


@pytest.mark.parametrize(("args", "words"), [
    (["--map", "/nomap"], "map topic /nomap not found"),
    (["--map", "/scan"], "has type sensor_msgs/msg/LaserScan"),
    (["--map", "missing.yaml"], "cannot read map file"),
    # an absolute path to a missing file is a missing file, not a topic (as in sentinel live)
    (["--map", "/no/such/map.yaml"], "cannot read map file /no/such/map.yaml"),
    (["--map", "/map", "--pose-topic", "/nope"], "pose topic /nope not found"),
    (["--pose-topic", "/amcl_pose"], "--pose-topic needs --map"),
])
def test_bad_map_input_is_one_line_exit_2(glass, tmp_path, capsys, args, words):
    _, path = glass
    out = tmp_path / "o.csv"
    assert main(["score", str(path), "--csv", str(out), "--quiet", *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert words in err[0]
    assert not out.exists()


def test_beams_topic_and_foxglove_readers_decode_every_message(glass, tmp_path):
    mcap_reader = pytest.importorskip("mcap.reader")
    decoder = pytest.importorskip("mcap_ros2.decoder")
    _, path = glass
    out = tmp_path / "out"
    masks = []
    score_bag(path, out, PARAMS, map_spec="/map",
              on_verdict=lambda v: masks.append(v.mask) if v.kind is VerdictKind.SCAN else None)
    files = sorted(out.glob("*.mcap"))
    assert files
    n = 0
    beams = []
    with open(files[0], "rb") as f:
        reader = mcap_reader.make_reader(f, decoder_factories=[decoder.DecoderFactory()])
        for _schema, channel, _message, ros_msg in reader.iter_decoded_messages():
            n += 1
            if channel.topic == "/sentinel/beams":
                beams.append(ros_msg)
    assert n == sum(1 for _ in m_reader(out).__enter__())
    assert len(beams) == len(masks)
    for msg, mask in zip(beams, masks, strict=True):
        rel = np.asarray(msg.intensities)
        r = np.asarray(msg.ranges)
        assert rel.shape == r.shape
        assert set(np.unique(rel)) <= {0.0, 1.0}
        valid = np.isfinite(r) & (r > msg.range_min) & (r < msg.range_max)
        assert np.all(rel[~valid] == 0.0)
        assert np.array_equal(rel[valid] == 0.0, mask[valid])


def test_foxglove_layout_names_the_topics():
    import json

    layout = json.loads((Path(__file__).parents[2] / "docs" / "foxglove-layout.json").read_text())
    text = json.dumps(layout)
    for topic in ("/scan", "/sentinel/beams", "/diagnostics", "/sentinel/reliability", "/map"):
        assert topic in text


def test_batch_with_the_bags_map_reports_mask_totals(glass, tmp_path, capsys):
    pytest.importorskip("distributed")
    _, path = glass
    bags = tmp_path / "bags"
    bags.mkdir()
    import shutil

    shutil.copytree(path, bags / "glass")
    assert main(["batch", str(bags), "--out", str(tmp_path / "fleet"), "--map", "/map",
                 "--workers", "1", "--no-progress", "--csv-only"]) == 0
    err = capsys.readouterr().err
    assert "valid beams masked" in err
    single = score_bag(path, None, get_profile(DEFAULT_PROFILE), map_spec="/map")
    assert f"{single.beams_masked} of {single.beams_valid} valid beams masked" in err


def test_summary_says_where_masked_beams_go_in_each_gate_mode(glass):
    """In the default gate mode the masked beams are flags (beams topic, CSV) and
    /scan_adapted keeps them; the summary says so, and says nothing of it in mask mode."""
    _, path = glass
    p = get_profile(DEFAULT_PROFILE)
    flags = score_bag(path, None, p, map_spec="/map")
    removed = score_bag(path, None, p.with_values({"gate.mode": "mask"}), map_spec="/map")
    assert flags.beams_masked > 0
    assert removed.beams_masked > 0
    line = next(x for x in flags.summary().splitlines() if x.startswith("mask "))
    assert "/scan_adapted keeps them" in line
    line = next(x for x in removed.summary().splitlines() if x.startswith("mask "))
    assert "/scan_adapted" not in line


def test_when_map_detectors_get_the_odom_pose_through_sentinel_score(glass, tmp_path):
    """`when_map: true` runs a map-less detector beside the map test: with `--map` it still
    reads the odom pose from the bag's TF (it used to say "no odom pose" on every scan)."""
    import csv

    import yaml

    _, path = glass
    doc = yaml.safe_load(_dump_params("paper"))
    det = doc["sentinel"]["ros__parameters"]["detection"]
    for name in ("evidence", "mirror", "flicker"):
        det[name].update(enabled=True, when_map=True)
    pfile = tmp_path / "when_map.yaml"
    pfile.write_text(yaml.safe_dump(doc))
    out = tmp_path / "w.csv"
    assert main(["score", str(path), "--map", "/map", "--params", str(pfile), "--csv", str(out),
                 "--quiet", "--no-progress"]) == 0
    rows = [r for r in csv.DictReader(out.open()) if r["reason"] != "timeout"]
    assert rows
    # only a scan before any transform (no map pose either) lacks the odom pose; the CSV's
    # reason names the detectors that could not run on it
    assert not any("no odom pose" in r["reason"] for r in rows if "no map pose" not in r["reason"])
    assert sum("no odom pose" in r["reason"] for r in rows) <= 1
    # the detectors ran on the scans after their warm-up: a finite score beside the map test's
    late = rows[len(rows) // 2:]
    for col in ("evidence", "mirror", "flicker", "map"):
        assert all(r[col] not in ("", "nan") for r in late), col


def _dump_params(profile: str) -> str:
    import io
    from contextlib import redirect_stdout

    buf = io.StringIO()
    with redirect_stdout(buf):
        assert main(["params", "--dump", "--profile", profile]) == 0
    return buf.getvalue()
