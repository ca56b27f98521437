"""OUT holds every message of IN unchanged (topic, type, bytes, timestamp, QoS, definition),
plus the added topics; over both storages and across them. IN is never modified."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.highlevel import AnyReader
from rosbags.interfaces import MessageDefinitionFormat
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from sentinel_slam.apps.scoring import score_bag
from sentinel_slam.ros import messages as m
from sentinel_slam.ros.bag import BagReader, bag_storage

from .conftest import (
    Entry,
    make_bag,
    standard_entries,
    strip_definitions,
    tree_digest,
    write_entries,
)

ADDED = {"/scan_adapted", "/sentinel/r_geo", "/sentinel/r_cross", "/sentinel/reliability",
         "/diagnostics", "/sentinel/beams"}


def read_all(path: Path, skip: set[str] = frozenset()):
    """[(topic, msgtype, timestamp, bytes)] in bag order and {topic: connection metadata}."""
    with AnyReader([path], default_typestore=m.TYPESTORE) as r:
        conns = {c.topic: c for c in r.connections if c.topic not in skip}
        msgs = [
            (c.topic, c.msgtype, t, bytes(d))
            for c, t, d in r.messages([c for c in r.connections if c.topic not in skip])
        ]
        meta = {
            t: (c.msgtype, c.ext.serialization_format, list(c.ext.offered_qos_profiles))
            for t, c in conns.items()
        }
        defs = {t: (c.msgdef, c.digest) for t, c in conns.items()}
    return msgs, meta, defs


STORAGE_PAIRS = list(itertools.product(("mcap", "sqlite3"), ("mcap", "sqlite3")))


@pytest.mark.parametrize(("src", "dst"), STORAGE_PAIRS)
def test_messages_in_equal_messages_out_minus_added(tmp_path, src, dst):
    bag = make_bag(tmp_path / "in", src, n_scans=30, odometry_hz=20, gap=(15, 1.5))
    before = tree_digest(bag.path)
    res = score_bag(bag.path, tmp_path / "out", storage=dst)
    assert tree_digest(bag.path) == before  # IN untouched, mtimes included
    assert bag_storage(tmp_path / "out") == dst

    msgs_in, meta_in, defs_in = read_all(bag.path)
    msgs_out, meta_out, defs_out = read_all(tmp_path / "out", skip=ADDED)
    assert msgs_out == msgs_in  # same order, topic, type, timestamp and bytes
    assert meta_out == meta_in  # type, serialisation format, QoS profiles
    assert defs_out == defs_in  # message definition and RIHS01 passthrough

    n_added = res.messages_out - res.messages_in
    assert res.messages_in == len(msgs_in)
    # 4 Float32/diagnostic topics per verdict, one /scan_adapted and one /sentinel/beams per
    # scan verdict.
    assert n_added == 4 * res.verdicts + 2 * res.scans
    with AnyReader([tmp_path / "out"], default_typestore=m.TYPESTORE) as r:
        added = {c.topic: c for c in r.connections if c.topic in ADDED}
        assert set(added) == ADDED
        for c in added.values():
            assert c.ext.offered_qos_profiles == [m.qos_reliable()]
        assert added["/scan_adapted"].msgtype == "sensor_msgs/msg/LaserScan"
        assert added["/diagnostics"].msgtype == "diagnostic_msgs/msg/DiagnosticArray"
        assert added["/sentinel/reliability"].msgtype == "std_msgs/msg/Float32"


def test_output_is_a_version_8_bag_humble_can_read(tmp_path):
    bag = make_bag(tmp_path / "in", "sqlite3", n_scans=5)
    score_bag(bag.path, tmp_path / "out")
    info = yaml.safe_load((tmp_path / "out" / "metadata.yaml").read_text())
    info = info["rosbag2_bagfile_information"]
    assert info["version"] == 8
    assert info["storage_identifier"] == "sqlite3"
    for t in info["topics_with_message_count"]:
        # Humble parses QoS as a YAML string with integer enums.
        qos = t["topic_metadata"]["offered_qos_profiles"]
        assert isinstance(qos, str)
        assert isinstance(yaml.safe_load(qos)[0]["reliability"], int)


def test_humble_sqlite_bag_without_definitions_and_a_custom_type(tmp_path):
    """A Humble sqlite3 bag carries no definitions; a custom type (realsense metadata, say) is
    in no type store. Both storages must still copy every message byte for byte."""
    store = get_typestore(Stores.ROS2_HUMBLE)
    store.register(get_types_from_msg("uint32 seq\nstring note\n", "acme_msgs/msg/Note"))
    note = store.types["acme_msgs/msg/Note"]
    entries = standard_entries(n_scans=12)
    entries += [Entry("/acme/note", "acme_msgs/msg/Note", e.bag_ns + 7, note(seq=i, note=f"n{i}"))
                for i, e in enumerate(entries[:5])]
    entries.sort(key=lambda e: e.bag_ns)
    src = write_entries(tmp_path / "in", entries, "sqlite3", typestore=store)
    strip_definitions(src)
    with BagReader(src) as b:
        assert all(c.msgdef.format is MessageDefinitionFormat.NONE for c in b.connections)
    msgs_in, meta_in, _ = read_all(src)
    for dst in ("sqlite3", "mcap"):
        out = tmp_path / f"out_{dst}"
        res = score_bag(src, out, storage=dst)
        assert res.scans == 12
        msgs_out, meta_out, defs_out = read_all(out, skip=ADDED)
        assert msgs_out == msgs_in
        assert meta_out == meta_in
        # Standard types gained a definition; the custom one is copied without.
        assert defs_out["/scan"][0].format is MessageDefinitionFormat.MSG
        assert defs_out["/acme/note"][0].data == ""


def test_bare_mcap_file_input_and_lost_metadata(tmp_path):
    bag = make_bag(tmp_path / "in", "mcap", n_scans=8)
    (mcap,) = bag.path.glob("*.mcap")
    res = score_bag(mcap, tmp_path / "out1")
    assert res.scans == 8
    assert res.storage == "mcap"
    # A recorder killed before writing metadata.yaml: the directory's single file is read.
    (bag.path / "metadata.yaml").unlink()
    res = score_bag(bag.path, tmp_path / "out2")
    assert res.scans == 8


def test_existing_diagnostics_topic_is_kept_and_joined(tmp_path):
    """Robots publish /diagnostics already: those messages stay, ours are added."""
    entries = standard_entries(n_scans=10, depth=False)
    other = m.TYPESTORE.types["diagnostic_msgs/msg/DiagnosticStatus"](
        level=0, name="battery", message="ok", hardware_id="bms", values=[])
    arr = m.TYPESTORE.types["diagnostic_msgs/msg/DiagnosticArray"](
        header=m.header_msg(0, ""), status=[other])
    entries += [Entry("/diagnostics", m.MSGTYPES["diagnostics"], entries[0].bag_ns + 5, arr)]
    entries.sort(key=lambda e: e.bag_ns)
    src = write_entries(tmp_path / "in", entries, "mcap")
    res = score_bag(src, tmp_path / "out")
    with AnyReader([tmp_path / "out"], default_typestore=m.TYPESTORE) as r:
        diag = [r.deserialize(d, c.msgtype) for c, _, d in r.messages()
                if c.topic == "/diagnostics"]
    names = [s.name for a in diag for s in a.status]
    assert names.count("battery") == 1
    assert names.count("sentinel") == res.verdicts


def test_added_topics_line_up_with_scans(tmp_path):
    bag = make_bag(tmp_path / "in", "mcap", n_scans=20, gap=(10, 2.0))
    score_bag(bag.path, tmp_path / "out")
    scan_t = {e.bag_ns for e in bag.entries if e.topic == "/scan"}
    with AnyReader([tmp_path / "out"], default_typestore=m.TYPESTORE) as r:
        by_topic: dict[str, list] = {}
        for c, t, d in r.messages():
            by_topic.setdefault(c.topic, []).append((t, r.deserialize(d, c.msgtype)))
    adapted = by_topic["/scan_adapted"]
    assert [t for t, _ in adapted] == sorted(scan_t)
    for t, msg in adapted:  # header = the scan's header, bag time = the scan's bag time
        assert m.stamp_ns(msg.header.stamp) == t
        assert msg.ranges.size == 360
    diag_t = [t for t, _ in by_topic["/diagnostics"]]
    assert set(scan_t) <= set(diag_t)
    stale = [(t, a) for t, a in by_topic["/diagnostics"] if a.status[0].level == 3]
    assert len(stale) == 10
    for t, a in stale:  # watchdog verdicts at their tick time, inside the gap
        assert m.stamp_ns(a.header.stamp) == t
    for topic in ("/sentinel/r_geo", "/sentinel/r_cross", "/sentinel/reliability"):
        assert [t for t, _ in by_topic[topic]] == diag_t
    r_vals = np.array([x.data for _, x in by_topic["/sentinel/reliability"]])
    assert np.all((r_vals >= 0) & (r_vals <= 1))


@pytest.mark.parametrize("x", [0.0, 1.0, 0.1, 0.6823084033749784, 1e-45, float("nan")])
def test_float32_fast_path_equals_serializer(x):
    assert m.float32_cdr(x) == m.serialize(m.float32_msg(x))


def test_fast_mcap_writer_is_byte_identical_to_rosbags(tmp_path):
    """BagWriter's MCAP path (its own chunk writer, one copy per message) writes the bytes
    rosbags' stock writer writes for the same connections and messages."""
    from sentinel_slam.ros.bag import BagWriter
    from sentinel_slam.types import DepthFrame

    from .conftest import QOS

    entries = standard_entries(40, odometry_hz=30)
    big = np.arange(480 * 848, dtype=np.uint32).astype(np.uint16).reshape(480, 848)
    for k in range(3):  # > 1 MiB of chunk data: several chunk boundaries, one message per chunk
        t = entries[10 * k].bag_ns + 3
        entries.append(Entry("/big", m.MSGTYPES["image"], t,
                             m.depth_to_msg(DepthFrame(big, "16UC1", t))))
    entries.sort(key=lambda e: e.bag_ns)
    # Same bag name: the file name is part of the metadata record.
    (tmp_path / "stock").mkdir()
    (tmp_path / "fast").mkdir()
    write_entries(tmp_path / "stock" / "bag", entries, "mcap")
    with BagWriter(tmp_path / "fast" / "bag", "mcap") as w:
        conns = {}
        for e in entries:  # connections in first-use order, as write_entries adds them
            key = (e.topic, e.msgtype)
            if key not in conns:
                conns[key] = w.add_topic(e.topic, e.msgtype, QOS.get(e.topic, m.qos_reliable()))
            w.write(conns[key], e.bag_ns, bytes(m.TYPESTORE.serialize_cdr(e.msg, e.msgtype)))
    stock = (tmp_path / "stock" / "bag" / "bag.mcap").read_bytes()
    fast = (tmp_path / "fast" / "bag" / "bag.mcap").read_bytes()
    assert len(stock) > 2 * 2**20
    assert fast == stock
    assert read_all(tmp_path / "fast" / "bag") == read_all(tmp_path / "stock" / "bag")


def test_sqlite_writer_writes_the_rows_rosbags_writes(tmp_path):
    """BagWriter's sqlite3 path (no journal on disk, no fsync) leaves the database rosbags'
    stock writer leaves: the same tables, rows, ids and metadata.yaml."""
    import sqlite3

    from sentinel_slam.ros.bag import BagWriter

    from .conftest import QOS

    entries = standard_entries(40, odometry_hz=30)
    (tmp_path / "stock").mkdir()
    (tmp_path / "fast").mkdir()
    write_entries(tmp_path / "stock" / "bag", entries, "sqlite3")
    with BagWriter(tmp_path / "fast" / "bag", "sqlite3") as w:
        conns = {}
        for e in entries:
            key = (e.topic, e.msgtype)
            if key not in conns:
                conns[key] = w.add_topic(e.topic, e.msgtype, QOS.get(e.topic, m.qos_reliable()))
            w.write(conns[key], e.bag_ns, bytes(m.TYPESTORE.serialize_cdr(e.msg, e.msgtype)))

    def rows(bag):
        db = sqlite3.connect(bag / "bag.db3")
        try:
            tables = [r[0] for r in db.execute(
                "SELECT name FROM sqlite_master WHERE type = 'table' ORDER BY name")]
            return {t: db.execute(f"SELECT * FROM {t} ORDER BY 1").fetchall() for t in tables}
        finally:
            db.close()

    stock, fast = rows(tmp_path / "stock" / "bag"), rows(tmp_path / "fast" / "bag")
    assert len(stock["messages"]) == len(entries)
    assert fast == stock
    assert (tmp_path / "fast" / "bag" / "metadata.yaml").read_text() == \
        (tmp_path / "stock" / "bag" / "metadata.yaml").read_text()
    assert read_all(tmp_path / "fast" / "bag") == read_all(tmp_path / "stock" / "bag")


@pytest.mark.parametrize("compression", ["none", "zstd"])
def test_zero_copy_mcap_reader_yields_what_rosbags_yields(tmp_path, compression):
    """BagReader's MCAP path (messages as slices of their chunk) against rosbags' own reader:
    same messages, order, connections and bytes, over chunk boundaries, overlapping chunks and
    a time window."""

    from sentinel_slam.types import DepthFrame

    entries = standard_entries(60, odometry_hz=30)
    big = np.arange(480 * 848, dtype=np.uint32).astype(np.uint16).reshape(480, 848)
    for k in range(4):
        t = entries[12 * k].bag_ns  # equal timestamps across topics and chunks
        entries.append(Entry("/big", m.MSGTYPES["image"], t,
                             m.depth_to_msg(DepthFrame(big + k, "16UC1", t))))
    entries.sort(key=lambda e: e.bag_ns)
    path = write_entries(tmp_path / "bag", entries, "mcap", zstd=compression == "zstd")
    with AnyReader([path], default_typestore=m.TYPESTORE) as r:
        stock = [(c.topic, t, bytes(d)) for c, t, d in r.messages()]
        t0, t1 = r.start_time + 10**8, r.start_time + 10**9
        stock_window = [(c.topic, t, bytes(d)) for c, t, d in r.messages(start=t0, stop=t1)]
    with BagReader(path) as b:
        fast = [(x.topic, x.timestamp_ns, bytes(x.data)) for x in b.messages()]
        window = [(c.topic, t, bytes(d)) for c, t, d in b.reader.messages(start=t0, stop=t1)]
        some = b.connections_for({"/big", "/scan"})
        only = [(x.topic, x.timestamp_ns) for x in b.messages(some)]
        if compression == "none":
            assert any(isinstance(x.data, memoryview) for x in b.messages())
    assert len(stock) > 100
    assert fast == stock
    assert window == stock_window
    assert 0 < len(window) < len(stock)
    assert only == [(t, ts) for t, ts, _ in stock if t in {"/big", "/scan"}]
