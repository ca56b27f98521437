"""Copy a ROS 2 sqlite3 bag's messages into the output bag inside SQLite, in reading order.

`sentinel score IN --out OUT` writes every input message plus the topics it adds. Message by
message that is a Python round trip per row: rosbags reads the blob into a bytes object, the
writer binds it into an INSERT. Here the output database attaches the input read-only and
copies ranges of its ``messages`` rows with one ``INSERT ... SELECT`` each, so the blobs stay
inside SQLite; the scorer reads only the topics it scores.

The rows come out exactly as the message-by-message copy writes them. rosbags reads a bag's
messages ``ORDER BY timestamp``; when its plan walks the timestamp index (what every recorder's
``timestamp_idx`` gives), rows with equal timestamps come in rowid order, so reading order is
(timestamp, rowid). :func:`track_positions` makes the reader yield in that order explicitly and
remember the (timestamp, rowid) of the message it yielded last. Each message the scorer adds
is written where the message-by-message copy writes it: after every input row up to the input
message being scored, which is copied first (:class:`RangeCopy`). The output's message ids,
topics and counts are therefore the same as that copy's.

Not taken (message by message instead, see ``BagWriter.copy_whole``): several storage files,
per-message or per-file compression (rosbags decompresses those bytes), a plan that sorts
(no timestamp index: the order of equal timestamps is then SQLite's), or messages the reader
would not yield (a topic id without its ``topics`` row is skipped the same way here).
"""

from __future__ import annotations

import functools
import urllib.parse
from collections.abc import Collection, Iterator, Mapping
from pathlib import Path
from typing import Any

from rosbags.interfaces import Connection

__all__ = ["END", "START", "Positions", "RangeCopy", "single_sqlite", "track_positions"]

START = (-(2**63), -1)  # before every message
END = (2**63 - 1, 2**63 - 1)  # after every message


def _rosbags_query(ids: Collection[int]) -> str:
    """rosbags' message query for these topic ids (its `Sqlite3Reader.messages`)."""
    marks = ",".join("?" for _ in ids)
    return ("SELECT topics.id,messages.timestamp,messages.data FROM messages JOIN topics ON "
            f"messages.topic_id=topics.id WHERE topics.id IN ({marks}) ORDER BY timestamp")


def _walks_the_index(dbconn: Any, ids: Collection[int]) -> bool:
    """Whether rosbags' query reads rows through an index on timestamp, with no sort."""
    try:
        plan = [str(row[-1]) for row in dbconn.execute(
            "EXPLAIN QUERY PLAN " + _rosbags_query(ids), tuple(ids))]
        cols = {str(row[1]): row for row in dbconn.execute("PRAGMA table_info(messages)")}
    except Exception:
        return False
    rowid = cols.get("id")  # `id INTEGER PRIMARY KEY` is the rowid, the index's tie order
    return ({"id", "topic_id", "timestamp", "data"} <= set(cols)
            and rowid is not None and str(rowid[2]).upper() == "INTEGER" and rowid[5] == 1
            and any(p.startswith("SCAN messages USING INDEX") for p in plan)
            and not any("TEMP B-TREE" in p for p in plan))


class Positions:
    """The (timestamp, rowid) of the message an sqlite3 storage yielded last; START before
    its first, END once it has yielded its last."""

    def __init__(self, storage: Any) -> None:
        self.storage = storage
        self.path = Path(storage.path)
        self.position = START

    def messages(self, connections: Collection[Connection], start: int | None = None,
                 stop: int | None = None) -> Iterator[tuple[Connection, int, Any]]:
        """rosbags' `Sqlite3Reader.messages`, in (timestamp, rowid) order, tracked."""
        ids = tuple({x.id for x in connections})
        query = [_rosbags_query(ids).replace(
            "SELECT topics.id,messages.timestamp,", "SELECT topics.id,messages.id,"
            "messages.timestamp,").removesuffix(" ORDER BY timestamp")]
        args: list[Any] = list(ids)
        if start is not None:
            query.append("AND messages.timestamp >= ?")
            args.append(start)
        if stop is not None:
            query.append("AND messages.timestamp < ?")
            args.append(stop)
        query.append("ORDER BY messages.timestamp, messages.id")
        connmap = {x.id: x for x in self.storage.connections}
        self.position = START
        for cid, rowid, timestamp, data in self.storage.dbconn.execute(" ".join(query), args):
            self.position = (timestamp, rowid)
            yield connmap[cid], timestamp, data
        self.position = END


def single_sqlite(reader: Any) -> tuple[Any, bool] | None:
    """(rosbags' storage, whether it is a bare file) when the opened AnyReader `reader` reads
    one uncompressed ROS 2 sqlite3 file, else None."""
    from rosbags.rosbag2.storage_sqlite3 import Sqlite3Reader

    readers = getattr(reader, "readers", ())
    if not getattr(reader, "is2", False) or len(readers) != 1:
        return None
    storage = getattr(readers[0], "storage", None)
    if type(storage) is Sqlite3Reader:
        return storage, True
    if getattr(getattr(storage, "metadata", None), "compression_mode", None):
        return None
    storages = getattr(storage, "storages", ())
    if len(storages) == 1 and type(storages[0]) is Sqlite3Reader:
        return storages[0], False
    return None


def track_positions(reader: Any) -> Positions | None:
    """Make the sqlite3 storage of the opened AnyReader `reader` yield in (timestamp, rowid)
    order and remember its position, when that is the order rosbags reads it in; None
    (rosbags left as it is) otherwise."""
    found = single_sqlite(reader)
    if found is None:
        return None
    storage = found[0]
    ids = [c.id for c in storage.connections]
    if not ids or getattr(storage, "dbconn", None) is None \
            or not _walks_the_index(storage.dbconn, ids):
        return None
    positions = Positions(storage)
    storage.messages = positions.messages
    return positions


class RangeCopy:
    """Copies the input's rows into the output database (`conn`, rosbags' writer's sqlite3
    connection) up to a position, in reading order, each topic under its output id.

    `topic_ids`: input topic id -> output topic id; rows of other topics are not copied."""

    SCHEMA = "sentinel_input"

    def __init__(self, conn: Any, source: Path, topic_ids: Mapping[int, int]) -> None:
        self._conn = conn
        self._done = START
        uri = "file:" + urllib.parse.quote(str(Path(source).resolve())) + "?mode=ro&immutable=1"
        conn.commit()  # SQLite attaches outside a transaction only
        conn.execute(f"ATTACH DATABASE ? AS {self.SCHEMA}", (uri,))
        ids = sorted(topic_ids)
        cases = " ".join(f"WHEN {int(a)} THEN {int(topic_ids[a])}" for a in ids)
        marks = ",".join(str(int(a)) for a in ids)
        self._insert = (
            f"INSERT INTO main.messages (topic_id, timestamp, data) SELECT CASE topic_id {cases} "
            f"END, timestamp, data FROM {self.SCHEMA}.messages WHERE topic_id IN ({marks}) "
            "AND timestamp >= ? AND timestamp <= ? AND (timestamp, id) > (?, ?) "
            "AND (timestamp, id) <= (?, ?) ORDER BY timestamp, id")
        rows = conn.execute(
            f"SELECT topic_id, count(*), min(timestamp), max(timestamp) FROM {self.SCHEMA}."
            f"messages WHERE topic_id IN ({marks}) GROUP BY topic_id").fetchall()
        self.counts = {int(topic_ids[t]): 0 for t in ids}
        for t, n, _, _ in rows:
            self.counts[int(topic_ids[t])] += int(n)
        self.start_ns = min((r[2] for r in rows), default=None)
        self.end_ns = max((r[3] for r in rows), default=None)

    @functools.cached_property
    def message_count(self) -> int:
        return sum(self.counts.values())

    def up_to(self, position: tuple[int, int]) -> None:
        """Copy every row after the last copied one up to `position` (inclusive)."""
        if position <= self._done:
            return
        (t0, r0), (t1, r1) = self._done, position
        self._conn.execute(self._insert, (t0, t1, t0, r0, t1, r1))
        self._done = position

    def finish(self) -> None:
        """Copy the rows after the last copied one and detach the input (rosbags' writer
        optimises every attached database when it closes, and the input is read-only)."""
        self.up_to(END)
        self._conn.commit()  # SQLite detaches outside a transaction only
        self._conn.execute(f"DETACH DATABASE {self.SCHEMA}")
