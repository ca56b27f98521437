"""rosbags' MCAP writer with the same output bytes and fewer copies of each message, and the
chunk copy of an indexed MCAP input (:mod:`.mcap_copy`) at the start of its file."""

from __future__ import annotations

import functools
import io
import struct
from pathlib import Path
from typing import Any

from rosbags.interfaces import Connection, MessageDefinitionFormat

__all__ = ["fast_mcap_writer"]


@functools.lru_cache(maxsize=1)
def fast_mcap_writer() -> type:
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
