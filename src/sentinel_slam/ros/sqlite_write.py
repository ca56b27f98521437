"""rosbags' sqlite3 bag writer with the same database content and no waits for the disk.

The stock writer opens its database with SQLite's defaults: a rollback journal and
``synchronous=FULL``, so creating the schema and the final commit each wait until the disk has
the bytes (an fsync of the whole file: a 240 MB bag per minute of 848x480 depth). The output
bag is written at a temporary path and renamed into place when complete (see
:mod:`sentinel_slam.atomic`), so an interrupted run never leaves a half-written bag where the
output belongs, and nothing reads the database before it is closed; the MCAP writer never
waits for the disk either. This writer keeps the journal in memory and leaves writing back
to the operating system, as every other file the scorer writes: same tables, rows and ids.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

__all__ = ["fast_sqlite_writer"]


@functools.lru_cache(maxsize=1)
def fast_sqlite_writer() -> type:
    """rosbags' Sqlite3Writer whose connection neither journals to disk nor syncs."""
    import sqlite3

    from rosbags.rosbag2 import storage_sqlite3 as ss

    class FastSqlite3Writer(ss.Sqlite3Writer):  # type: ignore[misc]
        def __init__(self, path: Path, compression: Any) -> None:
            if compression == ss.CompressionMode.STORAGE:
                raise ss.WriterError("SQLITE3 writer does not support storage-side compression.")
            self.path = path / f"{path.name}.db3"
            self.conn = sqlite3.connect(f"file:{self.path}", uri=True)
            self.conn.execute("PRAGMA journal_mode=MEMORY")
            self.conn.execute("PRAGMA synchronous=OFF")
            self.conn.executescript(self.SQLITE_SCHEMA)
            self.cursor = self.conn.cursor()

    return FastSqlite3Writer
