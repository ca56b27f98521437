"""Writing the output bag: raw copies of every input message plus the topics scoring adds.

Writing copies every input connection unchanged (topic, type, serialisation format, offered QoS
profiles, and the message definition / RIHS01 hash when the input has them), so raw message bytes
can be written back as they were read; see ``notes/rosbags-and-dds.md`` for the recipe. An
indexed MCAP input into an MCAP output is copied chunk by chunk (:mod:`.mcap_copy`); a
sqlite3 output is written without waiting for the disk (:mod:`.sqlite_write`).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from rosbags.interfaces import (
    Connection,
    ConnectionExtRosbag2,
    MessageDefinition,
    MessageDefinitionFormat,
)
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.metadata import dump_qos_v8
from rosbags.typesys import Stores, get_typestore

from ..errors import BagError
from .bag_reader import STORAGES, BagReader, RawMessage
from .mcap_write import fast_mcap_writer
from .messages import TYPESTORE, qos_reliable
from .qos_yaml import memoize_qos_yaml
from .sqlite_write import fast_sqlite_writer

__all__ = ["BagWriter"]

_BAG_VERSION = 8  # Humble's rosbag2 reads version 8 (QoS as a YAML string with integer enums)

_STANDARD_STORES = (
    Stores.ROS2_HUMBLE,
    Stores.ROS2_JAZZY,
    Stores.ROS2_IRON,
    Stores.ROS2_KILTED,
    Stores.ROS2_FOXY,
)


def _store_with(msgtype: str) -> Any | None:
    """A rosbags type store that defines `msgtype` (Humble first), or None."""
    for name in _STANDARD_STORES:
        store = TYPESTORE if name is Stores.ROS2_HUMBLE else get_typestore(name)
        if msgtype in store.fielddefs:
            return store
    return None


def _bag_digest(conn: Connection, bag: BagReader) -> str:
    """The connection's type hash; for a Humble MCAP (a schema but no hash) the hash of the
    bag's own definition; '' when there is none."""
    if conn.digest or conn.msgdef.format is MessageDefinitionFormat.NONE \
            or not conn.msgdef.data:
        return conn.digest
    try:
        return str(bag.reader.typestore.hash_rihs01(conn.msgtype))
    except Exception:
        return ""


def _single_mcap(bag: BagReader) -> Any | None:
    """rosbags' storage object of `bag` when it is one uncompressed-mode MCAP file."""
    from rosbags.rosbag2.storage_mcap import McapReader

    readers = getattr(bag.reader, "readers", ())
    if not bag.is_ros2 or len(readers) != 1:
        return None
    storage = getattr(readers[0], "storage", None)
    if type(storage) is not McapReader:
        if getattr(getattr(storage, "metadata", None), "compression_mode", None):
            return None  # whole-file or per-message zstd: the stored bytes are not the file's
        storages = getattr(storage, "storages", ())
        storage = storages[0] if len(storages) == 1 else None
    return storage if type(storage) is McapReader else None


def _channel_ext(channel: Any) -> ConnectionExtRosbag2:
    from rosbags.rosbag2.storage_mcap import get_qos

    return ConnectionExtRosbag2(channel.message_encoding, get_qos(channel.metadata))


class BagWriter:
    """A ROS 2 bag (version 8) that holds raw copies of input messages plus new topics.

    Use as a context manager; an exception inside aborts the writer (the caller writes to a
    temporary path, see `sentinel_slam.atomic`).
    """

    def __init__(self, path: str | Path, storage: str) -> None:
        if storage not in STORAGES:
            raise BagError(f"unknown output storage '{storage}' (use one of {', '.join(STORAGES)})")
        self.path = Path(path)
        self.storage = storage
        memoize_qos_yaml()  # each distinct QoS profile list dumped once
        self._writer = Writer(
            self.path,
            version=_BAG_VERSION,
            storage_plugin=StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3,
        )
        plugins = dict(Writer.STORAGE_PLUGINS)
        if storage == "mcap":
            plugins[StoragePlugin.MCAP] = fast_mcap_writer()
        else:
            plugins[StoragePlugin.SQLITE3] = fast_sqlite_writer()
        self._writer.STORAGE_PLUGINS = plugins  # this instance only
        self._copied: dict[tuple[int, int], Connection] = {}
        self._convert: Callable[[RawMessage], bytes | memoryview] | None = None
        self.messages_written = 0
        self.copy_note = ""  # why copy_whole() declined, when it did

    def __enter__(self) -> BagWriter:
        self._writer.open()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, *rest: object) -> None:
        self._writer.__exit__(exc_type, *rest)  # close on success, abort on error

    # ------------------------------------------------------------------ connections

    def _find(self, topic: str, msgtype: str, ext: ConnectionExtRosbag2) -> Connection | None:
        for c in self._writer.connections:
            if c.topic == topic and c.msgtype == msgtype and c.ext == ext:
                return c
        return None

    def copy_connections(self, bag: BagReader) -> None:
        """Add every connection of `bag` so `write_raw` can copy its messages unchanged."""
        if not bag.is_ros2:
            self._copy_ros1_connections(bag)
            return
        for conn in bag.connections:
            ext = conn.ext
            assert isinstance(ext, ConnectionExtRosbag2)
            out = self._find(conn.topic, conn.msgtype, ext)
            if out is None:
                out = self._add_copy(conn, ext, bag)
            self._copied[(id(conn.owner), conn.id)] = out

    def copy_whole(self, bag: BagReader) -> bool:
        """Copy every message of `bag` as stored, chunk by chunk (see `mcap_copy`), when `bag`
        is one indexed MCAP file and this writer writes MCAP; call it first, before any
        connection is added. False: nothing was done, copy message by message instead
        (`copy_connections` and `write_raw`); `copy_note` says why."""
        from . import mcap_copy

        storage = _single_mcap(bag) if self.storage == "mcap" else None
        w = self._writer
        if storage is None or w.connections or self.messages_written:
            self.copy_note = "not one ROS 2 MCAP file into an MCAP bag"
            return False
        plan = mcap_copy.plan(storage)
        if isinstance(plan, str):
            self.copy_note = plan
            return False
        # the bag's connections (with the bag's type hashes) for the file's channels, 1 to 1;
        # a topic the recorder saw no message on may have no channel in the file
        by_channel: dict[int, Connection] = {}
        empty: list[Connection] = []
        for conn in bag.connections:
            found = [c for c in plan.channels if c.topic == conn.topic
                     and c.schema == conn.msgtype and _channel_ext(c) == conn.ext]
            if not found and not conn.msgcount:
                empty.append(conn)
                continue
            if len(found) != 1 or found[0].id in by_channel:
                self.copy_note = f"connection {conn.topic} does not match one channel"
                return False
            by_channel[found[0].id] = conn
        if len(by_channel) != len(plan.channels):
            self.copy_note = "a channel without a connection"
            return False
        for i, ch in enumerate(plan.channels, 1):  # writer ids 1..n, as add_connection counts
            conn = by_channel[ch.id]
            digest = _bag_digest(conn, bag)
            if not digest and (store := _store_with(conn.msgtype)) is not None:
                digest = store.hash_rihs01(conn.msgtype)
            w.connections.append(Connection(
                id=i, topic=conn.topic, msgtype=conn.msgtype, msgdef=conn.msgdef,
                digest=digest, msgcount=0, ext=conn.ext, owner=w,
            ))
            w.counts[i] = plan.counts[ch.id]
        w.added_types.update(s.name for s in plan.schemas)
        if plan.message_count:
            w.min_timestamp = min(w.min_timestamp, plan.start_ns)
            w.max_timestamp = max(w.max_timestamp, plan.end_ns)
        w.storage.adopt(plan)  # type: ignore[union-attr]
        self.messages_written += plan.message_count
        for conn in empty:  # as the message-by-message copy adds them: a channel, 0 messages
            assert isinstance(conn.ext, ConnectionExtRosbag2)
            if self._find(conn.topic, conn.msgtype, conn.ext) is None:
                self._add_copy(conn, conn.ext, bag)
        return True

    def _add_copy(self, conn: Connection, ext: ConnectionExtRosbag2, bag: BagReader) -> Connection:
        w = self._writer
        kw: dict[str, Any] = {
            "serialization_format": ext.serialization_format,
            "offered_qos_profiles": list(ext.offered_qos_profiles),
        }
        if conn.msgdef.format is not MessageDefinitionFormat.NONE and conn.msgdef.data:
            digest = _bag_digest(conn, bag)
            if digest:
                return w.add_connection(
                    conn.topic, conn.msgtype, msgdef=conn.msgdef.data, rihs01=digest, **kw
                )
        store = _store_with(conn.msgtype)
        if store is not None:
            return w.add_connection(conn.topic, conn.msgtype, typestore=store, **kw)
        # No definition anywhere (a custom type in a Humble sqlite bag): copy it as Humble
        # recorded it, without a definition. Touches Writer internals (rosbags pinned < 0.12).
        return self._add_without_definition(conn, ext)

    def _add_without_definition(self, conn: Connection, ext: ConnectionExtRosbag2) -> Connection:
        w = self._writer
        out = Connection(
            id=len(w.connections) + 1,
            topic=conn.topic,
            msgtype=conn.msgtype,
            msgdef=MessageDefinition(MessageDefinitionFormat.NONE, ""),
            digest="",
            msgcount=0,
            ext=ConnectionExtRosbag2(ext.serialization_format, list(ext.offered_qos_profiles)),
            owner=w,
        )
        storage = w.storage
        assert storage is not None
        if self.storage == "mcap" and conn.msgtype not in w.added_types:
            # MCAP channels need a schema record; an empty encoding says "no definition".
            from rosbags.rosbag2.storage_mcap import Schema, write_schema

            schemas = storage.schemas  # type: ignore[attr-defined]
            schemas.append(Schema(len(schemas) + 1, conn.msgtype, "", ""))
            write_schema(storage.chunk.bio, schemas[-1])  # type: ignore[attr-defined]
            w.added_types.add(conn.msgtype)
        qos = dump_qos_v8(list(ext.offered_qos_profiles))
        storage.add_connection(out, qos if isinstance(qos, str) else "")
        w.connections.append(out)
        w.counts[out.id] = 0
        return out

    def _copy_ros1_connections(self, bag: BagReader) -> None:
        # ROS 1 bytes are not CDR: each message is converted (same content, new wire format).
        # This is the only case where copied bytes differ from the input.
        from rosbags.convert.converter import LATCH

        store = bag.ros1_cdr_store()
        for conn in bag.connections:
            msgtype = bag.cdr_msgtype(conn)
            latched = bool(getattr(conn.ext, "latching", 0))
            ext = ConnectionExtRosbag2("cdr", list(LATCH) if latched else [])
            out = self._find(conn.topic, msgtype, ext)
            if out is None:
                out = self._writer.add_connection(
                    conn.topic, msgtype, typestore=store,
                    offered_qos_profiles=ext.offered_qos_profiles,
                )
            self._copied[(id(conn.owner), conn.id)] = out
        self._convert = bag.cdr

    def add_topic(self, topic: str, msgtype: str, qos: Any | None = None) -> Connection:
        """An output topic (Humble definition; reliable QoS unless given). A copied input
        connection with the same topic, type and QoS is shared rather than duplicated."""
        profiles = [qos if qos is not None else qos_reliable()]
        found = self._find(topic, msgtype, ConnectionExtRosbag2("cdr", profiles))
        if found is not None:
            return found
        return self._writer.add_connection(
            topic, msgtype, typestore=TYPESTORE, offered_qos_profiles=profiles
        )

    # ------------------------------------------------------------------ writing

    def write_raw(self, raw: RawMessage) -> None:
        """Copy an input message unchanged (same connection metadata, timestamp and bytes)."""
        key = (id(raw.connection.owner), raw.connection.id)
        out = self._copied[key]
        data = raw.data if self._convert is None else self._convert(raw)
        self._writer.write(out, raw.timestamp_ns, data)
        self.messages_written += 1

    def write(self, conn: Connection, timestamp_ns: int, data: bytes | memoryview) -> None:
        """Write a message on a connection this writer returned (`add_topic`)."""
        # rosbags' Writer.write without its search of the connection list on every message
        # (several per scan); this writer never compresses per message.
        w = self._writer
        w.storage.write(conn, timestamp_ns, data)  # type: ignore[union-attr]
        w.counts[conn.id] += 1
        w.min_timestamp = min(w.min_timestamp, timestamp_ns)
        w.max_timestamp = max(w.max_timestamp, timestamp_ns)
        self.messages_written += 1
