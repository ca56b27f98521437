"""Atomic outputs: write to a temporary sibling, rename into place only when complete.

A crash or an error leaves no partial OUT behind (the temporary sibling is removed), and an
existing OUT is refused unless `force` is set.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
import uuid
from collections.abc import Iterator
from pathlib import Path

from .errors import InputError

__all__ = ["atomic_dir", "atomic_file", "atomic_path", "check_output", "remove_path", "swap_into"]


def check_output(path: str | Path, force: bool) -> Path:
    """Refuse an existing output unless forced; the parent directory must exist."""
    path = Path(path)
    if path.exists() and not force:
        raise InputError(f"output exists: {path} (use --force to replace it)")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise InputError(f"output directory does not exist: {parent}")
    return path


def remove_path(p: Path) -> None:
    """Remove a file, link or directory tree; a missing path is fine."""
    if p.is_dir() and not p.is_symlink():
        shutil.rmtree(p, ignore_errors=True)
    else:
        with contextlib.suppress(FileNotFoundError):
            p.unlink()


def _replace(tmp: Path, final: Path, force: bool) -> None:
    if final.exists() and not force:
        raise InputError(f"output exists: {final} (use --force to replace it)")
    swap_into(tmp, final)


def swap_into(src: Path, dst: Path) -> None:
    """Move `src` to `dst`, replacing an existing `dst`. The old one is moved aside first so
    the swap is as close to atomic as a directory allows."""
    if dst.exists() or dst.is_symlink():
        old = dst.with_name(f".{dst.name}.old-{uuid.uuid4().hex[:8]}")
        os.replace(dst, old)
        os.replace(src, dst)
        remove_path(old)
    else:
        os.replace(src, dst)


@contextlib.contextmanager
def atomic_path(final: str | Path, force: bool = False) -> Iterator[Path]:
    """Yield a temporary path (that does not exist yet) beside `final`; on success rename it
    to `final`. Suits writers that refuse existing paths (rosbags' Writer)."""
    final = check_output(final, force)
    parent = final.parent if str(final.parent) else Path(".")
    tmpdir = Path(tempfile.mkdtemp(prefix=f".{final.name}.", suffix=".tmp", dir=parent))
    tmp = tmpdir / final.name
    try:
        yield tmp
        if not tmp.exists():
            raise InputError(f"nothing was written for {final}")
        _replace(tmp, final, force)
    finally:
        shutil.rmtree(tmpdir, ignore_errors=True)


@contextlib.contextmanager
def atomic_dir(final: str | Path, force: bool = False) -> Iterator[Path]:
    """Yield an existing empty temporary directory that becomes `final` on success."""
    with atomic_path(final, force) as tmp:
        tmp.mkdir()
        yield tmp


@contextlib.contextmanager
def atomic_file(final: str | Path, force: bool = False, mode: str = "w") -> Iterator:
    """Open a temporary file for writing that becomes `final` on success."""
    with (
        atomic_path(final, force) as tmp,
        open(
            tmp,
            mode,
            encoding=None if "b" in mode else "utf-8",
            newline="" if "b" not in mode else None,
        ) as fh,
    ):
        yield fh
