"""An MCAP input's chunks are copied into OUT as they are (ros/mcap_copy.py): every input
message byte for byte, the added topics equal to the message-by-message path's, and a file
that rosbags and Foxglove's `mcap` readers (summary, index and a linear read with CRCs) accept.
Inputs that cannot be copied whole fall back to that path and give the same bag."""

from __future__ import annotations

import collections
import errno
import os
import threading
from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.highlevel import AnyReader
from rosbags.rosbag2.metadata import dump_qos_v8

from real_recordings import real_data_dir
from sentinel_slam.apps.scoring import score_bag
from sentinel_slam.errors import BagError
from sentinel_slam.ros import mcap_copy
from sentinel_slam.ros import messages as m
from sentinel_slam.ros.bag import BagReader, BagWriter
from sentinel_slam.types import DepthFrame

from .conftest import QOS, Entry, make_bag, standard_entries, write_entries
from .test_score_roundtrip import ADDED, read_all

REAL = real_data_dir()


def _entries(n_scans: int = 60) -> list[Entry]:
    """Scans, depth, odometry and three 800 kB images: several chunks, some holding one
    message, equal timestamps across topics."""
    entries = standard_entries(n_scans, odometry_hz=30, gap=(30, 1.5))
    big = np.arange(480 * 848, dtype=np.uint32).astype(np.uint16).reshape(480, 848)
    for k in range(3):
        t = entries[15 * k + 4].bag_ns
        entries.append(Entry("/big", m.MSGTYPES["image"], t,
                             m.depth_to_msg(DepthFrame(big + k, "16UC1", t))))
    entries.sort(key=lambda e: e.bag_ns)
    return entries


def _per_topic(path: Path, topics: set[str]) -> dict[str, list[tuple[int, bytes]]]:
    out: dict[str, list[tuple[int, bytes]]] = collections.defaultdict(list)
    with AnyReader([path], default_typestore=m.TYPESTORE) as r:
        for c, t, d in r.messages([c for c in r.connections if c.topic in topics]):
            out[c.topic].append((t, bytes(d)))
    return dict(out)


def _topics_meta(path: Path) -> dict[tuple[str, str], dict]:
    info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    out = {}
    for t in info["topics_with_message_count"]:
        md = t["topic_metadata"]
        out[(md["name"], md["type"])] = {**md, "message_count": t["message_count"]}
    return out


def _info(path: Path) -> dict:
    info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    return {k: info[k] for k in ("version", "storage_identifier", "duration", "starting_time",
                                 "message_count")}


def _old_path(monkeypatch, *args, **kw):
    """score_bag with the message-by-message copy (the reference)."""
    with monkeypatch.context() as mp:
        mp.setattr(BagWriter, "copy_whole", lambda self, bag: False)
        return score_bag(*args, **kw)


def _copies_whole(src: Path, tmp_path: Path) -> bool:
    with BagReader(src) as b, BagWriter(tmp_path / "probe", "mcap") as w:
        return w.copy_whole(b)


def _check_against_old_path(monkeypatch, tmp_path: Path, src: Path, **kw) -> None:
    assert _copies_whole(src, tmp_path)
    new = score_bag(src, tmp_path / "new", csv_path=tmp_path / "new.csv", **kw)
    old = _old_path(monkeypatch, src, tmp_path / "old", csv_path=tmp_path / "old.csv", **kw)
    assert (tmp_path / "new.csv").read_bytes() == (tmp_path / "old.csv").read_bytes()
    assert new.messages_in == old.messages_in
    assert new.messages_out == old.messages_out
    same = {"out": None, "csv": None, "wall_s": 0}
    assert new.as_dict() | same == old.as_dict() | same
    # every input message, byte for byte, in the same order, with its connection's metadata
    msgs_in, meta_in, defs_in = read_all(src)
    msgs_new, meta_new, defs_new = read_all(tmp_path / "new", skip=ADDED)
    assert len(msgs_in) == new.messages_in
    assert msgs_new == msgs_in
    assert meta_new == meta_in
    # the definitions as stored; a type hash where the reference path adds one (a bare file)
    assert {t: d for t, (d, _) in defs_new.items()} == {t: d for t, (d, _) in defs_in.items()}
    assert defs_new == read_all(tmp_path / "old", skip=ADDED)[2]
    # the added topics as the reference path wrote them
    added_new = _per_topic(tmp_path / "new", ADDED)
    assert set(added_new) == ADDED
    assert added_new == _per_topic(tmp_path / "old", ADDED)
    # what `ros2 bag info` reads
    assert _topics_meta(tmp_path / "new") == _topics_meta(tmp_path / "old")
    assert _info(tmp_path / "new") == _info(tmp_path / "old")
    _foxglove_reads(tmp_path / "new", new.messages_out)


def _foxglove_reads(bag: Path, n_messages: int) -> None:
    """Foxglove's reader: the summary, every chunk at its indexed offset, a linear read of
    every record with the chunk CRCs checked, and every message decoded."""
    reader_mod = pytest.importorskip("mcap.reader")
    stream_mod = pytest.importorskip("mcap.stream_reader")
    records = pytest.importorskip("mcap.records")
    decoder = pytest.importorskip("mcap_ros2.decoder")
    (path,) = bag.glob("*.mcap")
    with open(path, "rb") as f:
        reader = reader_mod.make_reader(f, decoder_factories=[decoder.DecoderFactory()])
        summary = reader.get_summary()
        stats = summary.statistics
        assert stats.message_count == n_messages
        assert sum(stats.channel_message_counts.values()) == n_messages
        assert stats.channel_count == len(summary.channels)
        assert stats.schema_count == len(summary.schemas)
        assert stats.chunk_count == len(summary.chunk_indexes)
        for ch in summary.channels.values():
            assert ch.schema_id in summary.schemas
        per_channel: collections.Counter[int] = collections.Counter()
        times = []
        for _schema, channel, message, _msg in reader.iter_decoded_messages():
            per_channel[channel.id] += 1
            times.append(message.log_time)
        assert times == sorted(times)
        assert dict(per_channel) == {k: v for k, v in stats.channel_message_counts.items() if v}
        for idx in summary.chunk_indexes:  # the index points at the chunk and its indexes
            f.seek(idx.chunk_start_offset)
            chunk = next(iter(stream_mod.StreamReader(f, skip_magic=True,
                                                      emit_chunks=True).records))
            assert isinstance(chunk, records.Chunk)
            assert (chunk.message_start_time, chunk.message_end_time) == \
                (idx.message_start_time, idx.message_end_time)
            assert chunk.compression == idx.compression
            assert len(chunk.data) == idx.compressed_size
            for offset in idx.message_index_offsets.values():
                f.seek(offset)
                mi = next(iter(stream_mod.StreamReader(f, skip_magic=True).records))
                assert isinstance(mi, records.MessageIndex)
        f.seek(0)
        kinds = collections.Counter(
            type(r).__name__ for r in stream_mod.StreamReader(f, validate_crcs=True).records)
    assert kinds["Message"] == n_messages
    assert kinds["Footer"] == 1


@pytest.mark.parametrize("lidar_only", [False, True])
def test_chunk_copy_equals_the_message_by_message_path(monkeypatch, tmp_path, lidar_only):
    src = write_entries(tmp_path / "in", _entries(), "mcap")
    _check_against_old_path(monkeypatch, tmp_path, src, lidar_only=lidar_only)


def test_storage_compressed_input_copies_its_zstd_chunks(monkeypatch, tmp_path):
    src = write_entries(tmp_path / "in", _entries(40), "mcap", zstd=True)
    _check_against_old_path(monkeypatch, tmp_path, src)
    (mcap,) = (tmp_path / "new").glob("*.mcap")
    with open(mcap, "rb") as f:
        from mcap.reader import make_reader

        compressions = {c.compression for c in make_reader(f).get_summary().chunk_indexes}
    assert compressions == {"zstd", ""}  # the input's chunks as they were, ours uncompressed


def _foxglove_bag(path: Path, entries: list[Entry], **writer_kw) -> Path:
    """A bare .mcap written by Foxglove's writer (zstd chunks with CRCs, schemas and channels
    inside the chunks, publish times and sequence numbers of its own)."""
    from mcap.writer import Writer as McapWriter

    schemas: dict[str, int] = {}
    channels: dict[str, int] = {}
    with open(path, "wb") as f:
        w = McapWriter(f, **writer_kw)
        w.start(profile="ros2", library="test")
        for seq, e in enumerate(entries):
            if e.msgtype not in schemas:
                text, _ = m.TYPESTORE.generate_msgdef(e.msgtype, ros_version=2)
                schemas[e.msgtype] = w.register_schema(e.msgtype, "ros2msg", text.encode())
            if e.topic not in channels:
                qos = dump_qos_v8([QOS.get(e.topic, m.qos_reliable())])
                channels[e.topic] = w.register_channel(
                    e.topic, "cdr", schemas[e.msgtype], {"offered_qos_profiles": qos})
            data = bytes(m.TYPESTORE.serialize_cdr(e.msg, e.msgtype))
            w.add_message(channels[e.topic], e.bag_ns, data, e.bag_ns - 1000 - seq,
                          sequence=seq)
        w.finish()
    return path


def test_foxglove_written_input_keeps_its_records(monkeypatch, tmp_path):
    pytest.importorskip("mcap.writer")
    entries = _entries(40)
    src = _foxglove_bag(tmp_path / "in.mcap", entries)
    _check_against_old_path(monkeypatch, tmp_path, src)
    # Message records are the input's to the byte: publish time and sequence included.
    from mcap.reader import make_reader

    def records(path: Path, topics: set[str]) -> list[tuple]:
        with open(path, "rb") as f:
            return [(c.topic, msg.log_time, msg.publish_time, msg.sequence, msg.data)
                    for _, c, msg in make_reader(f).iter_messages() if c.topic in topics]

    topics = {e.topic for e in entries}
    (out,) = (tmp_path / "new").glob("*.mcap")
    assert records(out, topics) == records(src, topics)
    assert any(r[3] for r in records(out, topics))  # the sequence numbers survived


def test_unchunked_input_falls_back_to_the_message_by_message_copy(monkeypatch, tmp_path):
    pytest.importorskip("mcap.writer")
    src = _foxglove_bag(tmp_path / "in.mcap", _entries(20), use_chunking=False)
    with BagReader(src) as b, BagWriter(tmp_path / "probe", "mcap") as w:
        assert not w.copy_whole(b)
        assert w.copy_note == "not an indexed MCAP file"
    res = score_bag(src, tmp_path / "out")
    msgs_in, _, _ = read_all(src)
    msgs_out, _, _ = read_all(tmp_path / "out", skip=ADDED)
    assert msgs_out == msgs_in
    assert res.messages_out > res.messages_in


def test_sqlite_input_and_output_are_copied_message_by_message(tmp_path):
    bag = make_bag(tmp_path / "in", "sqlite3", n_scans=6)
    assert not _copies_whole(bag.path, tmp_path)
    mcap_bag = make_bag(tmp_path / "in2", "mcap", n_scans=6)
    with BagReader(mcap_bag.path) as b, BagWriter(tmp_path / "p2", "sqlite3") as w:
        assert not w.copy_whole(b)


def test_a_failed_run_stops_the_copy_and_leaves_nothing(tmp_path):
    """A bag that is already scored fails after the copy has started: the copy thread stops
    and no output appears."""
    src = make_bag(tmp_path / "in", "mcap", n_scans=8).path
    score_bag(src, tmp_path / "scored")
    with pytest.raises(BagError, match="already contains"):
        score_bag(tmp_path / "scored", tmp_path / "again")
    assert not (tmp_path / "again").exists()
    assert not [t for t in threading.enumerate() if t.name == "mcap-chunk-copy"]


@pytest.mark.parametrize("kernel", [True, False])
def test_copier_copies_the_byte_range(tmp_path, monkeypatch, kernel):
    data = np.random.default_rng(0).integers(0, 256, 3 * 2**20 + 17, dtype=np.uint8).tobytes()
    src = tmp_path / "src"
    src.write_bytes(data)
    if not kernel:  # a file system without in-kernel copies: pread / pwrite
        def refuse(*_a, **_k):
            raise OSError(errno.EXDEV, "cross-device")
        monkeypatch.setattr(os, "copy_file_range", refuse, raising=False)
    dst = tmp_path / "dst"
    with open(dst, "wb") as f:
        f.write(b"head")
        f.flush()
        mcap_copy.Copier(src, 100, len(data) - 5, f.fileno(), 4, piece_bytes=2**20).finish()
    assert dst.read_bytes() == b"head" + data[100:-5]


def test_copier_reports_a_short_input(tmp_path):
    src = tmp_path / "src"
    src.write_bytes(b"x" * 1000)
    with open(tmp_path / "dst", "wb") as f, pytest.raises(OSError, match="before its last"):
        mcap_copy.Copier(src, 0, 5000, f.fileno(), 0).finish()


def test_plan_refuses_records_outside_chunks(tmp_path):
    """An attachment between the chunks is not one of the records the copy may carry."""
    pytest.importorskip("mcap.writer")
    from mcap.writer import Writer as McapWriter

    entries = _entries(10)
    path = tmp_path / "att.mcap"
    with open(path, "wb") as f:
        w = McapWriter(f, chunk_size=1000)
        w.start(profile="ros2", library="test")
        text, _ = m.TYPESTORE.generate_msgdef(m.MSGTYPES["scan"], ros_version=2)
        sid = w.register_schema(m.MSGTYPES["scan"], "ros2msg", text.encode())
        cid = w.register_channel("/scan", "cdr", sid, {"offered_qos_profiles": ""})
        scans = [e for e in entries if e.topic == "/scan"]
        for i, e in enumerate(scans):
            w.add_message(cid, e.bag_ns, bytes(m.TYPESTORE.serialize_cdr(e.msg, e.msgtype)),
                          e.bag_ns)
            if i == 3:
                w.flush()
                w.add_attachment(e.bag_ns, e.bag_ns, "note.txt", "text/plain", b"hello")
        w.finish()
    with BagReader(path) as b, BagWriter(tmp_path / "probe", "mcap") as w:
        assert not w.copy_whole(b)
        assert "record 0x09 outside the chunks" in w.copy_note
    score_bag(path, tmp_path / "out", lidar_only=True)  # copied message by message
    assert read_all(tmp_path / "out", skip=ADDED)[0] == read_all(path)[0]


@pytest.mark.skipif(not REAL.is_dir(), reason="the real recordings are not on this machine")
@pytest.mark.parametrize("name", ["aces3", "intel-lab"])
def test_real_recording_copied_whole(monkeypatch, tmp_path, name):
    _check_against_old_path(monkeypatch, tmp_path, REAL / name, lidar_only=True)


def test_channel_ids_with_gaps_and_topics_without_messages(monkeypatch, tmp_path):
    """A recorder writes channels only for topics it saw messages on (ids then have gaps) and
    lists every topic in metadata.yaml: new channels take ids after the largest, and a topic
    without a channel is added as the message-by-message copy adds it."""
    pytest.importorskip("mcap.writer")
    from mcap.writer import Writer as McapWriter

    entries = _entries(20)
    d = tmp_path / "in"
    d.mkdir()
    path = d / "in_0.mcap"
    ids: dict[str, int] = {}
    with open(path, "wb") as f:
        w = McapWriter(f)
        w.start(profile="ros2", library="test")
        schemas: dict[str, int] = {}
        for e in entries:
            if e.topic in ids:
                continue
            if e.msgtype not in schemas:
                text, _ = m.TYPESTORE.generate_msgdef(e.msgtype, ros_version=2)
                schemas[e.msgtype] = w.register_schema(e.msgtype, "ros2msg", text.encode())
            ids[e.topic] = w.register_channel(e.topic, "cdr", schemas[e.msgtype], {
                "offered_qos_profiles": dump_qos_v8([QOS.get(e.topic, m.qos_reliable())])})
            # a channel the summary will not list: the ids the file lists have a gap
            w.register_channel(f"{e.topic}/unused", "cdr", schemas[e.msgtype], {})
        for e in entries:
            w.add_message(ids[e.topic], e.bag_ns,
                          bytes(m.TYPESTORE.serialize_cdr(e.msg, e.msgtype)), e.bag_ns)
        channels = w._Writer__channels  # Foxglove's writer keeps them by id
        for cid in [k for k, c in channels.items() if c.topic.endswith("/unused")]:
            del channels[cid]
        w.finish()
    # metadata.yaml as a recorder writes it, with one more topic that got no message
    with BagReader(path) as b:
        conns = b.connections
    topics = [{"topic_metadata": {"name": c.topic, "type": c.msgtype,
                                  "serialization_format": "cdr",
                                  "offered_qos_profiles": dump_qos_v8(c.ext.offered_qos_profiles),
                                  "type_description_hash": ""},
               "message_count": c.msgcount} for c in conns]
    topics.append({"topic_metadata": {"name": "/quiet", "type": m.MSGTYPES["odometry"],
                                      "serialization_format": "cdr", "offered_qos_profiles": "",
                                      "type_description_hash": ""}, "message_count": 0})
    n = sum(c.msgcount for c in conns)
    t0, t1 = min(e.bag_ns for e in entries), max(e.bag_ns for e in entries)
    info = {"version": 8, "storage_identifier": "mcap", "relative_file_paths": [path.name],
            "duration": {"nanoseconds": t1 - t0},
            "starting_time": {"nanoseconds_since_epoch": t0}, "message_count": n,
            "topics_with_message_count": topics, "compression_format": "",
            "compression_mode": "", "files": [], "custom_data": None, "ros_distro": "humble"}
    (d / "metadata.yaml").write_text(yaml.safe_dump({"rosbag2_bagfile_information": info}))
    with open(path, "rb") as f:
        from mcap.reader import make_reader

        listed = sorted(make_reader(f).get_summary().channels)
    assert listed != list(range(1, len(listed) + 1))  # the gaps are there
    _check_against_old_path(monkeypatch, tmp_path, d)
    assert ("/quiet", m.MSGTYPES["odometry"]) in _topics_meta(tmp_path / "new")


def test_a_corrupt_compressed_chunk_is_a_bag_error(tmp_path):
    """Compressed chunks are read ahead on a thread: what goes wrong there (here a CRC
    mismatch) still ends the run with one BagError naming the bag, and nothing is written."""
    pytest.importorskip("mcap.writer")
    from mcap.reader import make_reader

    src = _foxglove_bag(tmp_path / "in.mcap", _entries(30))
    with open(src, "rb") as f:
        idx = make_reader(f).get_summary().chunk_indexes[-1]
    data = bytearray(src.read_bytes())
    at = idx.chunk_start_offset + idx.chunk_length // 2
    data[at] ^= 0xFF
    src.write_bytes(bytes(data))
    with pytest.raises(BagError, match=f"cannot read bag {src}"):
        score_bag(src, tmp_path / "out", csv_path=tmp_path / "s.csv")
    assert not (tmp_path / "out").exists()
    assert not (tmp_path / "s.csv").exists()
