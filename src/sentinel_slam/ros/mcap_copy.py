"""Copy an indexed MCAP file's chunks into a new MCAP file as they are, without their messages.

`sentinel score` writes every input message plus the topics it adds. For an indexed MCAP
input the data section is copied byte for byte: chunks (compressed or not, with their CRCs) and
the message index records after each, in one in-kernel copy (``os.copy_file_range``) on a
background thread while the scorer reads the messages it needs. The added topics go into chunks
of their own after the copy. MCAP allows chunks whose time ranges overlap; readers that use the
index merge them by time. The new file's summary lists the input's schemas and channels with
their ids (the copied message records refer to them), the copied chunks at their new offsets
and the new chunks, and statistics over both; the input's own metadata records are not copied
(the writer writes its own).

`plan` says when this is possible: one indexed file, unique schema names, and a data section
of nothing but chunks, their message indexes and schema / channel records. The new topics take
channel and schema ids after the file's largest. Anything else is copied message by
message instead (see `BagWriter`).
"""

from __future__ import annotations

import errno
import io
import os
import struct
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = ["PIECE_BYTES", "ChunkCopy", "Copier", "chunk_index_records", "plan"]

_HEAD = struct.Struct("<BQ")  # record opcode, length
_BETWEEN_CHUNKS = {0x03, 0x04}  # schema, channel: copied with the chunks around them
_AFTER_CHUNKS = {0x03, 0x04, 0x0C, 0x0F}  # + metadata (the writer writes its own), data end
PIECE_BYTES = 1 << 26  # bytes per copy call: the copy can be stopped between pieces


@dataclass(frozen=True)
class ChunkCopy:
    """What to copy from an indexed MCAP file: bytes [start, end) of it, and the index."""

    path: Path
    start: int  # first byte after the header record
    end: int  # one past the last chunk's message indexes
    chunks: tuple[Any, ...]  # rosbags' ChunkInfo of every chunk, in file order
    schemas: tuple[Any, ...]  # rosbags' Schema, by id
    channels: tuple[Any, ...]  # rosbags' Channel, by id
    counts: dict[int, int]  # messages per channel id
    start_ns: int
    end_ns: int

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())


def _walk(fd: int, pos: int, stop: int, allowed: set[int]) -> str:
    """'' if the records from `pos` end exactly at `stop` and are all of `allowed` types."""
    while pos < stop:
        head = os.pread(fd, _HEAD.size, pos)
        if len(head) != _HEAD.size:
            return f"truncated record at offset {pos}"
        op, size = _HEAD.unpack(head)
        if op not in allowed:
            return f"record 0x{op:02x} outside the chunks at offset {pos}"
        pos += _HEAD.size + size
    return "" if pos == stop else f"records overrun offset {stop}"


def plan(storage: Any) -> ChunkCopy | str:
    """The copy of rosbags' opened `McapReader` storage, or why it cannot be copied whole."""
    chunks = sorted(getattr(storage, "chunks", ()), key=lambda c: c.chunk_start_offset)
    if not chunks:
        return "not an indexed MCAP file"
    schemas = [storage.schemas[k] for k in sorted(storage.schemas)]
    channels = [storage.channels[k] for k in sorted(storage.channels)]
    names = {s.name for s in schemas}
    if len(names) != len(schemas) or any(c.schema not in names for c in channels):
        return "schema names are not unique, or a channel has no schema"
    counts = {c.id: 0 for c in channels}
    for chunk in chunks:
        for cid, n in chunk.channel_count.items():
            if cid not in counts:
                return f"a chunk refers to unknown channel {cid}"
            counts[cid] += n
    stats = storage.statistics
    if stats is None or stats.message_count != sum(counts.values()):
        return "messages outside chunks"
    fd = os.open(storage.path, os.O_RDONLY)
    try:
        pos = storage.data_start
        for chunk in chunks:
            why = _walk(fd, pos, chunk.chunk_start_offset, _BETWEEN_CHUNKS)
            if why:
                return why
            pos = chunk.chunk_start_offset + chunk.chunk_length + chunk.message_index_length
        end = pos
        why = _walk(fd, pos, storage.data_end, _AFTER_CHUNKS)
        if why:
            return why
    finally:
        os.close(fd)
    return ChunkCopy(
        path=Path(storage.path), start=storage.data_start, end=end, chunks=tuple(chunks),
        schemas=tuple(schemas), channels=tuple(channels), counts=counts,
        start_ns=min(c.message_start_time for c in chunks),
        end_ns=max(c.message_end_time for c in chunks),
    )


def chunk_index_records(chunks: Sequence[Any], delta: int) -> list[io.BytesIO]:
    """Chunk index record bodies (as rosbags' writer keeps them) of `chunks` moved by `delta`
    bytes in the file; the message index offsets inside a chunk do not change."""
    out = []
    for c in chunks:
        rec = io.BytesIO()
        rec.write(struct.pack("<QQQQI", c.message_start_time, c.message_end_time,
                              c.chunk_start_offset + delta, c.chunk_length,
                              10 * len(c.message_index_offsets)))
        for cid, offset in c.message_index_offsets.items():
            rec.write(struct.pack("<HQ", cid, offset + delta))
        compression = c.compression.encode()
        rec.write(struct.pack("<QI", c.message_index_length, len(compression)))
        rec.write(compression)
        rec.write(struct.pack("<QQ", c.compressed_size, c.uncompressed_size))
        out.append(rec)
    return out


class Copier:
    """Copies bytes [start, end) of the file at `src` to `dst_fd` at `dst_offset` on a
    thread of its own; the kernel moves the bytes (no copy through this process) where the
    file systems allow, otherwise pread / pwrite in large pieces. `finish` waits and raises
    what the copy raised; `cancel` stops it at the next piece."""

    def __init__(self, src: Path, start: int, end: int, dst_fd: int, dst_offset: int,
                 piece_bytes: int = PIECE_BYTES) -> None:
        self._src, self._start, self._end = src, start, end
        self._piece = piece_bytes
        self._dst, self._dst_offset = dst_fd, dst_offset
        self._stop = threading.Event()
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="mcap-chunk-copy", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        try:
            fd = os.open(self._src, os.O_RDONLY)
            try:
                self._copy(fd)
            finally:
                os.close(fd)
        except BaseException as exc:  # handed to the writer's thread by finish()
            self._error = exc

    def _copy(self, fd: int) -> None:
        pos, kernel = self._start, hasattr(os, "copy_file_range")
        while pos < self._end and not self._stop.is_set():
            n = min(self._piece, self._end - pos)
            dst = self._dst_offset + pos - self._start
            done = 0
            if kernel:
                try:
                    done = os.copy_file_range(fd, self._dst, n, pos, dst)
                except OSError as exc:
                    if exc.errno not in (errno.EXDEV, errno.ENOSYS, errno.EINVAL,
                                         errno.EOPNOTSUPP, errno.EPERM):
                        raise
                    kernel = False
                    continue
            else:
                data = os.pread(fd, n, pos)
                while done < len(data):
                    done += os.pwrite(self._dst, memoryview(data)[done:], dst + done)
            if done == 0:
                raise OSError(f"{self._src} ended at byte {pos}, before its last chunk")
            pos += done

    def finish(self) -> None:
        self._thread.join()
        if self._error is not None:
            raise self._error

    def cancel(self) -> None:
        self._stop.set()
        self._thread.join()
