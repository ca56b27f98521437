"""Zero-copy reading of indexed MCAP files, under rosbags' reader.

rosbags copies every message three times on the way out of an uncompressed chunk (the record, a
BytesIO over it, the payload). :func:`zero_copy_mcap` replaces the message iterator of an opened
AnyReader's MCAP storages: each chunk is mapped into memory (nothing is copied, and only the
pages a reader touches are read) and its messages are slices of it; compressed chunks are read
and decompressed a few ahead on a thread of their own.
"""

from __future__ import annotations

import functools
import mmap
import os
import struct
import zlib
from collections.abc import Collection, Iterator, Sequence
from typing import Any

from rosbags.interfaces import Connection

from ..errors import BagError

__all__ = ["zero_copy_mcap"]


def zero_copy_mcap(reader: Any) -> None:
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
