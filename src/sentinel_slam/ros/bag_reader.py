"""Reading recorded bags for offline scoring: open any bag, stream it in time order.

Reading goes through rosbags' AnyReader (ROS 2 sqlite3 / MCAP directories or bare files, ROS 1
``.bag`` files). Every reader failure — a missing path, a truncated file ("File end magic is
invalid", "database disk image is malformed"), an error half-way through the stream — becomes a
one-line :class:`~sentinel_slam.errors.BagError` naming the bag. Messages are yielded in
timestamp order with constant memory (rosbags streams sqlite rows and MCAP chunks; indexed MCAP
files are read zero-copy, see :mod:`.mcap_read`).
"""

from __future__ import annotations

import contextlib
from collections.abc import Collection, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from rosbags.highlevel import AnyReader
from rosbags.interfaces import Connection
from rosbags.typesys import Stores, get_typestore

from ..errors import BagError
from .mcap_read import zero_copy_mcap
from .messages import TYPESTORE
from .qos_yaml import memoize_qos_yaml

__all__ = ["STORAGES", "BagReader", "RawMessage", "bag_storage"]

STORAGES = ("mcap", "sqlite3")
_SUFFIX_STORAGE = {".mcap": "mcap", ".db3": "sqlite3", ".bag": "rosbag1"}
_ROS1_RENAMES = {"tf/msg/tfMessage": "tf2_msgs/msg/TFMessage"}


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
        memoize_qos_yaml()  # each distinct QoS string parsed once (most of the open's time)
        try:
            reader = AnyReader([self._open_path], default_typestore=TYPESTORE)
            reader.open()
            zero_copy_mcap(reader)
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
