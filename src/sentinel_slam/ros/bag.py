"""Robust bag I/O for offline scoring: open any recorded bag, stream it in time order, copy it.

Reading goes through rosbags' AnyReader (ROS 2 sqlite3 / MCAP directories or bare files, ROS 1
``.bag`` files). Every reader failure — a missing path, a truncated file ("File end magic is
invalid", "database disk image is malformed"), an error half-way through the stream — becomes a
one-line :class:`~sentinel_slam.errors.BagError` naming the bag. Messages are yielded in
timestamp order with constant memory (rosbags streams sqlite rows and MCAP chunks).

Writing copies every input connection unchanged (topic, type, serialisation format, offered QoS
profiles, and the message definition / RIHS01 hash when the input has them), so raw message bytes
can be written back as they were read; see ``notes/rosbags-and-dds.md`` for the recipe.
"""

from __future__ import annotations

import contextlib
import functools
import io
import mmap
import os
import struct
import zlib
from collections.abc import Callable, Collection, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from rosbags.highlevel import AnyReader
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
from .messages import TYPESTORE, qos_reliable

__all__ = [
    "STORAGES",
    "BagReader",
    "BagWriter",
    "RawMessage",
    "bag_storage",
]

STORAGES = ("mcap", "sqlite3")
_SUFFIX_STORAGE = {".mcap": "mcap", ".db3": "sqlite3", ".bag": "rosbag1"}
_ROS1_RENAMES = {"tf/msg/tfMessage": "tf2_msgs/msg/TFMessage"}
_BAG_VERSION = 8  # Humble's rosbag2 reads version 8 (QoS as a YAML string with integer enums)


@dataclass(frozen=True)
class RawMessage:
    """One message as stored: its connection, bag timestamp (ns, receive time) and CDR bytes."""

    connection: Connection
    timestamp_ns: int
    data: bytes | memoryview

    @property
    def topic(self) -> str:
        return self.connection.topic

    @property
    def msgtype(self) -> str:
        return self.connection.msgtype


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text.rstrip(".")


def bag_storage(path: str | Path) -> str:
    """Storage of a bag path: ``mcap``, ``sqlite3`` or ``rosbag1`` (unknown -> ``mcap``)."""
    path = Path(path)
    if path.is_file():
        return _SUFFIX_STORAGE.get(path.suffix, "mcap")
    meta = path / "metadata.yaml"
    with contextlib.suppress(OSError, yaml.YAMLError, AttributeError, TypeError):
        info = yaml.safe_load(meta.read_text(encoding="utf-8"))["rosbag2_bagfile_information"]
        ident = str(info["storage_identifier"])
        if ident in STORAGES:
            return ident
    for suffix, storage in _SUFFIX_STORAGE.items():
        if any(path.glob(f"*{suffix}")):
            return storage
    return "mcap"


def _resolve_input(path: Path) -> Path:
    """The path AnyReader should open: the bag itself, or the single storage file of a bag
    directory that lost its metadata.yaml (a recorder killed before closing)."""
    if not path.exists():
        raise BagError(f"bag not found: {path}")
    if path.is_dir() and not (path / "metadata.yaml").exists():
        files = [p for s in (".mcap", ".db3") for p in sorted(path.glob(f"*{s}"))]
        if len(files) == 1:
            return files[0]
        raise BagError(f"not a ROS 2 bag (no metadata.yaml): {path}")
    if path.is_file() and path.suffix not in _SUFFIX_STORAGE:
        raise BagError(f"not a bag (expected a directory, .mcap, .db3 or .bag): {path}")
    return path


class BagReader:
    """Read-only access to one recorded bag. Use as a context manager.

    Raises BagError (one line, naming the bag) for anything the reader cannot handle, at open
    time or in the middle of the stream.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._open_path = _resolve_input(self.path)
        self.storage = bag_storage(self._open_path)
        self._reader: AnyReader | None = None
        self._ros1_store: Any | None = None

    # ------------------------------------------------------------------ lifecycle

    def __enter__(self) -> BagReader:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def open(self) -> None:
        try:
            reader = AnyReader([self._open_path], default_typestore=TYPESTORE)
            reader.open()
            _zero_copy_mcap(reader)
        except PermissionError as exc:
            raise BagError(f"cannot read bag {self.path}: permission denied ({exc.filename})") \
                from None
        except Exception as exc:  # rosbags raises several unrelated types for bad files
            raise BagError(f"cannot read bag {self.path}: {_one_line(exc)}") from None
        self._reader = reader

    def close(self) -> None:
        if self._reader is not None:
            with contextlib.suppress(Exception):
                self._reader.close()
            self._reader = None

    @property
    def reader(self) -> AnyReader:
        if self._reader is None:
            raise RuntimeError("BagReader is not open")
        return self._reader

    # ------------------------------------------------------------------ metadata

    @property
    def is_ros2(self) -> bool:
        return bool(self.reader.is2)

    @property
    def connections(self) -> list[Connection]:
        return list(self.reader.connections)

    def topics(self) -> dict[str, str]:
        """Topic -> message type (the first connection's type when a topic has several)."""
        out: dict[str, str] = {}
        for c in self.reader.connections:
            out.setdefault(c.topic, self.cdr_msgtype(c))
        return out

    def message_counts(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for c in self.reader.connections:
            out[c.topic] = out.get(c.topic, 0) + int(c.msgcount)
        return out

    @property
    def message_count(self) -> int:
        return int(self.reader.message_count)

    @property
    def start_ns(self) -> int:
        return int(self.reader.start_time) if self.message_count else 0

    @property
    def end_ns(self) -> int:
        """Timestamp of the last message (inclusive; rosbags' end_time is one past it)."""
        return int(self.reader.end_time) - 1 if self.message_count else 0

    @property
    def duration_s(self) -> float:
        return max(0, self.end_ns - self.start_ns) * 1e-9

    def connections_for(self, topics: Collection[str]) -> list[Connection]:
        return [c for c in self.reader.connections if c.topic in topics]

    # ------------------------------------------------------------------ streaming

    def messages(self, connections: Sequence[Connection] | None = None) -> Iterator[RawMessage]:
        """Messages in bag-timestamp order; all connections when `connections` is None.

        An empty list yields nothing (rosbags would read everything)."""
        if connections is not None and not connections:
            return
        it = self.reader.messages(connections=connections or ())
        while True:
            try:
                conn, ts, data = next(it)
            except StopIteration:
                return
            except Exception as exc:
                raise BagError(f"cannot read bag {self.path}: {_one_line(exc)}") from None
            yield RawMessage(conn, ts, data)

    def deserialize(self, raw: RawMessage) -> Any:
        """The message object (ROS 2 field names, also for ROS 1 bags); raises whatever the
        deserialiser raises on malformed bytes."""
        reader = self.reader
        if not reader.is2:
            msgtype = self.cdr_msgtype(raw.connection)
            data = memoryview(self.cdr(raw))
            if msgtype in TYPESTORE.fielddefs:
                return TYPESTORE.deserialize_cdr(data, msgtype)
            return self.ros1_cdr_store().deserialize_cdr(data, msgtype)
        msgtype = raw.connection.msgtype
        # A memoryview keeps array fields zero-copy (slicing bytes would copy an 800 kB image).
        data = memoryview(raw.data)
        if msgtype in reader.typestore.fielddefs:
            return reader.typestore.deserialize_cdr(data, msgtype)
        # A bag with definitions for some types only: standard types from the Humble store.
        return TYPESTORE.deserialize_cdr(data, msgtype)

    # ------------------------------------------------------------------ ROS 1

    def cdr_msgtype(self, conn: Connection) -> str:
        """The ROS 2 name of a connection's type (old ROS 1 tf/tfMessage -> tf2_msgs)."""
        return _ROS1_RENAMES.get(conn.msgtype, conn.msgtype)

    def ros1_cdr_store(self) -> Any:
        """The bag's ROS 1 types with a ROS 2 Header: converts ROS 1 bytes to CDR (the recipe
        of `rosbags-convert`)."""
        if self._ros1_store is None:
            header = get_typestore(Stores.ROS2_FOXY).fielddefs["std_msgs/msg/Header"]
            store = get_typestore(Stores.EMPTY)
            defs = dict(self.reader.typestore.fielddefs)
            for old, new in _ROS1_RENAMES.items():
                if old in defs:
                    defs[new] = defs.pop(old)
            defs["std_msgs/msg/Header"] = header
            store.register(defs)
            self._ros1_store = store
        return self._ros1_store

    def cdr(self, raw: RawMessage) -> bytes | memoryview:
        """The message's CDR bytes: the stored bytes for ROS 2, converted for ROS 1."""
        if self.reader.is2:
            return raw.data
        return self.ros1_cdr_store().ros1_to_cdr(raw.data, self.cdr_msgtype(raw.connection))


# ---------------------------------------------------------------------- zero-copy MCAP reading


def _zero_copy_mcap(reader: AnyReader) -> None:
    """Make rosbags' MCAP storages of `reader` yield messages as memoryviews of their chunk.

    rosbags copies every message three times on the way out of an uncompressed chunk (the
    record, a BytesIO over it, the payload); here each chunk is mapped into memory (nothing is
    copied, and only the pages a reader touches are read) and its messages are slices of it.
    Compressed chunks are read and decompressed a few ahead on a thread of their own. Order,
    filtering and checks are rosbags' (same merge of the per-chunk, time-sorted lists);
    unindexed files keep rosbags' own path. Touches the storage objects of rosbags < 0.12
    (pinned); anything unexpected leaves them as they are.
    """
    from rosbags.rosbag2.storage_mcap import McapReader

    for bag in getattr(reader, "readers", ()):
        for storage in getattr(getattr(bag, "storage", None), "storages", ()):
            if type(storage) is McapReader and getattr(storage, "chunks", None):
                storage.messages = functools.partial(_mcap_messages, storage)


def _mcap_messages(
    storage: Any, connections: Collection[Connection], start: int | None = None,
    stop: int | None = None,
) -> Iterator[tuple[Connection, int, memoryview | bytes]]:
    """rosbags' `McapReader.messages` for an indexed file, zero-copy for uncompressed chunks."""
    import heapq

    channel_map = {conn.id: conn for conn in connections}
    selected = [
        x for x in storage.chunks
        if (start is None or start < x.message_end_time + 1)
        and (stop is None or x.message_start_time < stop)
        and any(x.channel_count.get(cid, 0) for cid in channel_map)
    ]
    ahead = _Prefetch(storage.bio.fileno(), [x for x in selected if x.compression])
    chunks = [
        _chunk_messages(storage, x, channel_map,
                        x.message_start_time if start is None else start,
                        x.message_end_time + 1 if stop is None else stop, ahead)
        for x in selected
    ]
    try:
        # (timestamp, chunk offset) decides every comparison rosbags' tuple merge makes: two
        # heads never come from the same chunk, and different chunks have different offsets.
        for timestamp, offset, connection, data in heapq.merge(*chunks, key=lambda m: m[:2]):
            if offset:
                yield connection, timestamp, data
    finally:
        ahead.close()


class _Prefetch:
    """Reads and decompresses the next few compressed chunks on a thread of its own while the
    caller works on the current one (file reads, zstd and lz4 run without the GIL). Chunks
    are taken in the order the merge opens them (by first timestamp); at most `depth` wait,
    so memory stays bounded."""

    def __init__(self, fd: int, chunks: Sequence[Any], depth: int = 3) -> None:
        self._fd = fd
        self._order = sorted(chunks, key=lambda c: c.message_start_time)  # stable, as the merge
        self._next = 0
        self._depth = depth
        self._pending: dict[int, Any] = {}
        self._pool: Any = None
        if self._order:
            from concurrent.futures import ThreadPoolExecutor

            self._pool = ThreadPoolExecutor(1, thread_name_prefix="mcap-read")

    def records(self, chunk: Any) -> bytes:
        """The chunk's decompressed, checked records."""
        self._fill()
        future = self._pending.pop(chunk.chunk_start_offset, None)
        raw = future.result() if future is not None else _decompressed(self._fd, chunk)
        self._fill()
        return raw

    def _fill(self) -> None:
        while len(self._pending) < self._depth and self._next < len(self._order):
            c = self._order[self._next]
            self._next += 1
            self._pending[c.chunk_start_offset] = self._pool.submit(_decompressed, self._fd, c)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)


def _decompressed(fd: int, chunk: Any) -> bytes:
    """A compressed chunk's records, checked as rosbags checks them (size, CRC)."""
    from rosbags.rosbag2 import storage_mcap as sm

    base = chunk.chunk_start_offset + 9  # after the record's opcode and length
    head = os.pread(fd, 4, base + 24)
    at = base + 40 + len(chunk.compression.encode())
    data = os.pread(fd, chunk.compressed_size, at)
    if len(head) != 4 or len(data) != chunk.compressed_size:
        raise sm.ReaderError(f"Truncated record at offset {at}: expected "
                             f"{chunk.compressed_size} bytes, got {len(data)}.")
    crc = sm.deserialize_uint32(head)[0]
    return sm.decompress(data, chunk.compression, chunk.uncompressed_size, crc)


_MSG_RECORD = struct.Struct("<HIQQ")  # channel, sequence, log time, publish time
_RECORD_HEAD = struct.Struct("<BQ")  # opcode, length


def _mapped(bio: Any, offset: int, size: int) -> memoryview:
    """Bytes [offset, offset + size) of the open file `bio`, mapped rather than read: only
    the pages a message's reader touches are brought in (a depth image's few rows the scorer
    samples, not its 800 kB). Unmapped when the last view of it goes."""
    if offset + size > os.fstat(bio.fileno()).st_size:
        raise BagError(f"truncated record at offset {offset}: the file ends before its chunk")
    if size == 0:
        return memoryview(b"")
    base = offset - offset % mmap.ALLOCATIONGRANULARITY
    mapped = mmap.mmap(bio.fileno(), offset + size - base, access=mmap.ACCESS_READ,
                       offset=base)
    return memoryview(mapped)[offset - base:]


def _chunk_messages(
    storage: Any, chunk: Any, channel_map: dict[int, Connection], start: int, stop: int,
    ahead: _Prefetch,
) -> Iterator[tuple[int, int, Connection | None, memoryview | bytes | None]]:
    from rosbags.rosbag2 import storage_mcap as sm

    # the chunk is read only when the merge reaches its first timestamp
    yield (chunk.message_start_time, 0, None, None)
    if chunk.compression:
        raw = ahead.records(chunk)
        view = memoryview(raw)
    else:
        bio = storage.bio
        bio.seek(chunk.chunk_start_offset + 9 + 24)
        crc = sm.deserialize_uint32(sm.read_exact(bio, 4))[0]
        if chunk.compressed_size != chunk.uncompressed_size:
            raise sm.ReaderError("Chunk size mismatch.")
        raw = view = _mapped(bio, chunk.chunk_start_offset + 9 + 40, chunk.uncompressed_size)
        if crc and zlib.crc32(raw) != crc:
            raise sm.ReaderError("Chunk checksum mismatch.")
    offset = chunk.chunk_start_offset
    messages = []
    pos, end = 0, len(raw)
    while pos < end:
        op, size = _RECORD_HEAD.unpack_from(raw, pos)
        body = pos + 9
        if op == 0x05:
            if size < 22:
                raise sm.ReaderError(f"Invalid message record length {size}.")
            channel_id, _, log_time, _ = _MSG_RECORD.unpack_from(raw, body)
            if start <= log_time < stop and channel_id in channel_map:
                messages.append((log_time, offset, channel_map[channel_id],
                                 view[body + 22:body + size]))
        pos = body + size
    if pos != end:
        raise sm.ReaderError("Chunk record exceeds its chunk.")
    messages.sort(key=lambda m: m[0])
    yield from messages


# ---------------------------------------------------------------------- writing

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


@functools.lru_cache(maxsize=1)
def _fast_mcap_writer() -> type:
    """rosbags' McapWriter with the same output bytes and fewer copies of each message.

    The stock writer copies a message into a record buffer, the record into the chunk buffer,
    the chunk into a bytes object and that into a chunk record before it reaches the file
    (~5 copies of every 800 kB depth image). This subclass writes the record header and the
    data straight into the chunk and, for uncompressed chunks, the chunk straight into the
    file: a placeholder chunk header goes first and is filled in when the chunk closes (its
    size is fixed), so every message is copied once, from its buffer to the operating system.
    tests/apps/test_score_roundtrip.py checks the files are byte-identical to rosbags' own.
    """
    from collections import defaultdict

    from rosbags.rosbag2 import storage_mcap as sm

    msg_header = struct.Struct("<BQHIQQ")  # opcode, record length, channel, sequence, times
    # opcode, length, start, end, uncompressed size, crc, compression "" (length 0), size
    chunk_header = struct.Struct("<BQQQQIIQ")

    class FileChunk:
        """An uncompressed chunk's records written straight into the file, after room for
        the chunk header; `tell` counts from the first record, as rosbags' buffer does."""

        def __init__(self, f: Any) -> None:
            self.f = f
            self.start = -1  # file offset of the chunk record; -1 until the first write
            self.size = 0

        def write(self, data: bytes | memoryview) -> int:
            if self.start < 0:
                self.start = self.f.tell()
                self.f.write(bytes(chunk_header.size))
            n = self.f.write(data)
            self.size += n
            return n

        def tell(self) -> int:
            return self.size

    class FastMcapWriter(sm.McapWriter):  # type: ignore[misc]
        def __init__(self, path: Path, compression: Any) -> None:
            super().__init__(path, compression)
            self.copier: Any = None
            self.channel_offset = 0  # storage channel id - writer connection id (new ones)
            if not self.compression:
                self.chunk = self._new_chunk()

        def _new_chunk(self) -> Any:
            # While a copy fills the file, each chunk goes out in one write: many small writes
            # would each wait for the file the copy is writing to.
            bio = FileChunk(self.bio) if self.copier is None else io.BytesIO()
            return sm.PendingChunk(2**63 - 1, 0, bio, defaultdict(list))

        def adopt(self, copy: Any) -> None:
            """Start the file with the data section `copy` names (a ChunkCopy) and its index;
            the bytes are copied in the background, new messages go after them."""
            if self.schemas or self.channels or self.chunks or self.compression:
                raise RuntimeError("adopt() must come first, on an uncompressed writer")
            from .mcap_copy import Copier, chunk_index_records

            self.bio.flush()
            here = self.bio.tell()
            self.schemas.extend(copy.schemas)
            self.channels.extend(copy.channels)
            self.channel_stats.update(copy.counts)
            self.chunks.extend(chunk_index_records(copy.chunks, here - copy.start))
            self.message_start_time = min(self.message_start_time, copy.start_ns)
            self.message_end_time = max(self.message_end_time, copy.end_ns)
            self.bio.seek(here + copy.end - copy.start)
            self.copier = Copier(copy.path, copy.start, copy.end, self.bio.fileno(), here)
            self.chunk = self._new_chunk()
            # The writer numbers connections 1, 2, ... after the copied ones; their channels
            # take the ids after the file's largest (a recorder leaves gaps for topics
            # without messages).
            self.channel_offset = max((c.id for c in copy.channels), default=0) \
                - len(copy.channels)

        def add_msgtype(self, connection: Connection) -> None:
            # rosbags numbers schemas 1..n by count; after copied ones the next free id
            self.schemas.append(sm.Schema(
                max((x.id for x in self.schemas), default=0) + 1, connection.msgtype,
                "ros2msg" if connection.msgdef.format == MessageDefinitionFormat.MSG
                else "ros2idl", connection.msgdef.data))
            sm.write_schema(self.chunk.bio, self.schemas[-1])

        def add_connection(self, connection: Connection, offered_qos_profiles: str) -> None:
            super().add_connection(connection._replace(id=connection.id + self.channel_offset),
                                   offered_qos_profiles)

        def close(self, version: int, metadata: str) -> None:
            if self.copier is not None:
                self.copier.finish()
            super().close(version, metadata)

        def abort(self) -> None:
            if self.copier is not None:
                self.copier.cancel()
            super().abort()

        def write(self, connection: Connection, timestamp: int, data: bytes | memoryview) -> None:
            cid = connection.id + self.channel_offset
            self.message_start_time = min(timestamp, self.message_start_time)
            self.message_end_time = max(timestamp, self.message_end_time)
            self.channel_stats[cid] += 1
            chunk = self.chunk
            chunk.message_start_time = min(timestamp, chunk.message_start_time)
            chunk.message_end_time = max(timestamp, chunk.message_end_time)
            chunk.msgs[cid].append((timestamp, chunk.bio.tell()))
            n = len(data) if not isinstance(data, memoryview) else data.nbytes
            chunk.bio.write(msg_header.pack(0x05, 22 + n, cid, 0, timestamp, timestamp))
            chunk.bio.write(data)
            if chunk.bio.tell() > 2**20:
                self.close_chunk()

        def close_chunk(self) -> None:
            if self.compression or not isinstance(self.chunk.bio, FileChunk):
                super().close_chunk()
                return
            chunk = self.chunk
            size = chunk.bio.tell()
            chunk_start = chunk.bio.start
            chunk_end = self.bio.tell()
            # Chunk record: start, end, uncompressed size, crc 0, compression "", size, records.
            self.bio.seek(chunk_start)
            self.bio.write(chunk_header.pack(0x06, 8 + 8 + 8 + 4 + 4 + 8 + size,
                                             chunk.message_start_time, chunk.message_end_time,
                                             size, 0, 0, size))
            self.bio.seek(chunk_end)

            offsets: list[tuple[int, int]] = []
            for cid, msgs in chunk.msgs.items():
                offsets.append((cid, self.bio.tell()))
                rec = io.BytesIO()
                sm.write_uint16(rec, cid)
                sm.write_uint32(rec, len(msgs) * 16)
                for ts, offset in msgs:
                    sm.write_uint64(rec, ts)
                    sm.write_uint64(rec, offset)
                sm.write_record(self.bio, 0x07, rec)

            rec = io.BytesIO()
            sm.write_uint64(rec, chunk.message_start_time)
            sm.write_uint64(rec, chunk.message_end_time)
            sm.write_uint64(rec, chunk_start)
            sm.write_uint64(rec, chunk_end - chunk_start)
            sm.write_uint32(rec, len(offsets) * 10)
            for cid, offset in offsets:
                sm.write_uint16(rec, cid)
                sm.write_uint64(rec, offset)
            sm.write_uint64(rec, self.bio.tell() - chunk_end)
            sm.write_string(rec, self.compression)
            sm.write_uint64(rec, size)
            sm.write_uint64(rec, size)
            self.chunks.append(rec)
            self.chunk = self._new_chunk()

    return FastMcapWriter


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
        self._writer = Writer(
            self.path,
            version=_BAG_VERSION,
            storage_plugin=StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3,
        )
        if storage == "mcap":
            plugins = dict(Writer.STORAGE_PLUGINS)
            plugins[StoragePlugin.MCAP] = _fast_mcap_writer()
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
