"""An sqlite3 input scored into an sqlite3 bag is copied inside SQLite (ros/sqlite_copy.py): the
output database holds the same rows, ids included, as the message-by-message copy writes, with
equal timestamps across topics, watchdog ticks and the map-less detectors' TF reading; inputs
the copy cannot take fall back to that path and give the same bag."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest

from sentinel_slam.apps.scoring import score_bag
from sentinel_slam.ros import messages as m
from sentinel_slam.ros.bag import BagReader, BagWriter
from sentinel_slam.ros.sqlite_copy import END, START

from .conftest import Entry, standard_entries, write_entries


def _entries(n_scans: int = 60) -> list[Entry]:
    """Scans, depth, odometry, a watchdog gap, and a message on another topic at every tenth
    scan's bag time, recorded after the scan (a tie the outputs must be placed inside)."""
    entries = standard_entries(n_scans, odometry_hz=30, gap=(30, 1.5))
    scans = [e for e in entries if e.topic == "/scan"]
    for k, e in enumerate(scans[::10]):
        entries.append(Entry("/chatter", "std_msgs/msg/String", e.bag_ns,
                             m.TYPESTORE.types["std_msgs/msg/String"](data=f"tie {k}")))
    entries.sort(key=lambda e: e.bag_ns)  # stable: each tie stays after its scan
    return entries


def _rows(bag: Path) -> dict[str, list[tuple]]:
    (db,) = bag.glob("*.db3")
    con = sqlite3.connect(db)
    try:
        return {t: con.execute(f"SELECT * FROM {t} ORDER BY 1").fetchall()
                for t in ("messages", "topics", "message_definitions", "metadata")}
    finally:
        con.close()


def _score(src: Path, where: Path, monkeypatch, old: bool, **kw) -> Path:
    """Score `src` into `where`/out (the same name both ways: metadata.yaml names the file)."""
    where.mkdir()
    with monkeypatch.context() as mp:
        if old:
            mp.setattr(BagWriter, "copy_whole", lambda self, bag: False)
        score_bag(src, where / "out", csv_path=where / "s.csv", **kw)
    return where / "out"


def _copies_whole(src: Path, tmp_path: Path) -> bool:
    with BagReader(src) as b, BagWriter(tmp_path / "probe", "sqlite3") as w:
        return w.copy_whole(b)


def _same_both_ways(src: Path, tmp_path: Path, monkeypatch, **kw) -> dict[str, list[tuple]]:
    old = _score(src, tmp_path / "old", monkeypatch, True, **kw)
    new = _score(src, tmp_path / "new", monkeypatch, False, **kw)
    rows_old, rows_new = _rows(old), _rows(new)
    assert rows_new == rows_old
    assert (new / "metadata.yaml").read_text() == (old / "metadata.yaml").read_text()
    assert (new.parent / "s.csv").read_bytes() == (old.parent / "s.csv").read_bytes()
    return rows_new


def test_rows_equal_the_message_by_message_copy(tmp_path, monkeypatch):
    src = write_entries(tmp_path / "in", _entries(), "sqlite3")
    assert _copies_whole(src, tmp_path)
    rows = _same_both_ways(src, tmp_path, monkeypatch)
    ids = [r[0] for r in rows["messages"]]
    assert ids == list(range(1, len(ids) + 1))
    topics = {r[0]: r[1] for r in rows["topics"]}
    by_topic = [topics[r[1]] for r in rows["messages"]]
    assert by_topic.count("/chatter") == 6
    assert "/sentinel/reliability" in by_topic
    # a tie: the scan, then what scoring added at its time, then the other topic's message
    k = by_topic.index("/chatter")
    t = rows["messages"][k][2]
    same = [topics[r[1]] for r in rows["messages"] if r[2] == t]
    assert same[0] == "/scan"
    assert same[-1] == "/chatter"
    assert len(same) > 3


def test_with_the_mapless_detectors_reading_tf(tmp_path, monkeypatch):
    from sentinel_slam.params import get_profile

    src = write_entries(tmp_path / "in", _entries(40), "sqlite3")
    _same_both_ways(src, tmp_path, monkeypatch, params=get_profile("deployment"),
                    lidar_only=True)


def test_reading_order_and_positions(tmp_path):
    src = write_entries(tmp_path / "in", _entries(20), "sqlite3")
    with BagReader(src) as bag:
        assert bag.positions is not None
        assert bag.positions.position == START
        seen = []
        for raw in bag.messages():
            seen.append((raw.timestamp_ns, bag.positions.position))
        assert bag.positions.position == END
    assert [p[0] for _, p in seen] == [t for t, _ in seen]
    assert [p for _, p in seen] == sorted(p for _, p in seen)
    rowids = [p[1] for _, p in seen]
    assert sorted(rowids) == list(range(1, len(rowids) + 1))


def test_a_bare_db3_file(tmp_path, monkeypatch):
    src = write_entries(tmp_path / "in", _entries(20), "sqlite3")
    (db,) = src.glob("*.db3")
    assert _copies_whole(db, tmp_path)
    _same_both_ways(db, tmp_path, monkeypatch)


@pytest.mark.parametrize("damage", ["no index", "orphan rows"])
def test_inputs_it_cannot_copy_fall_back_to_the_same_bag(tmp_path, monkeypatch, damage):
    src = write_entries(tmp_path / "in", _entries(20), "sqlite3")
    (db,) = src.glob("*.db3")
    con = sqlite3.connect(db)
    with con:
        if damage == "no index":  # SQLite then sorts: ties in its own order
            con.execute("DROP INDEX timestamp_idx")
        else:  # rows of a topic id without a topics row: rosbags skips them, so does the copy
            con.execute("INSERT INTO messages (topic_id, timestamp, data) "
                        "SELECT 99, timestamp, data FROM messages WHERE topic_id = 2")
    con.close()
    assert _copies_whole(src, tmp_path) == (damage == "orphan rows")
    rows = _same_both_ways(src, tmp_path, monkeypatch)
    assert all(r[1] != 99 for r in rows["messages"])


def test_an_mcap_output_is_still_written_message_by_message(tmp_path):
    src = write_entries(tmp_path / "in", _entries(20), "sqlite3")
    with BagReader(src) as b, BagWriter(tmp_path / "probe", "mcap") as w:
        assert not w.copy_whole(b)
