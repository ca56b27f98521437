"""Atomic outputs: write to a temporary sibling, rename into place only when complete.

A crash, an error or a signal (the CLI turns SIGTERM and SIGHUP into the same unwinding as
Ctrl-C) leaves no partial OUT behind (the temporary sibling is removed), and an existing OUT is
refused unless `force` is set.

A process killed outright (SIGKILL, the out-of-memory killer, power loss) cannot clean up, so
every temporary is named after its owner: ``.OUT.sentinel-PID-RANDOM.tmp`` (and
``.OUT.sentinel-PID-RANDOM.old`` for an output being replaced). The next write of OUT removes
the ones whose process is gone (:func:`sweep_stale`); a live writer's are left alone.
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import uuid
from collections.abc import Iterator
from pathlib import Path

from .errors import InputError
from .interrupts import deferred

__all__ = [
    "atomic_dir",
    "atomic_file",
    "atomic_path",
    "check_output",
    "remove_path",
    "swap_into",
    "sweep_stale",
    "temp_sibling",
]

_TAG = "sentinel"
# .NAME.sentinel-PID-RANDOM.tmp / .old (NAME itself may hold dots)
_OWNED = re.compile(rf"^\.(?P<name>.+)\.{_TAG}-(?P<pid>\d+)-[0-9a-f]+\.(?:tmp|old)$")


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


def temp_sibling(final: str | Path, kind: str = "tmp") -> Path:
    """A fresh path beside `final` that names this process (see the module docstring)."""
    final = Path(final)
    return final.with_name(f".{final.name}.{_TAG}-{os.getpid()}-{uuid.uuid4().hex[:8]}.{kind}")


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True  # someone else's process (or not a pid we can ask about): leave it
    return True


def sweep_stale(directory: str | Path, name: str | None = None) -> list[Path]:
    """Remove the temporaries that dead processes left in `directory` (for output `name`, or
    for every output when None); returns what was removed. Nothing unreadable is an error."""
    removed = []
    try:
        entries = list(Path(directory).iterdir())
    except OSError:
        return removed
    for p in entries:
        m = _OWNED.match(p.name)
        if m is None or (name is not None and m["name"] != name) or _alive(int(m["pid"])):
            continue
        remove_path(p)
        removed.append(p)
    return removed


def _replace(tmp: Path, final: Path, force: bool) -> None:
    if final.exists() and not force:
        raise InputError(f"output exists: {final} (use --force to replace it)")
    swap_into(tmp, final)


def swap_into(src: Path, dst: Path) -> None:
    """Move `src` to `dst`, replacing an existing `dst`. The old one is moved aside first so
    the swap is as close to atomic as a directory allows."""
    if dst.exists() or dst.is_symlink():
        old = temp_sibling(dst, "old")
        with deferred():  # a signal between the two renames would leave no `dst` at all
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
    sweep_stale(final.parent, final.name)
    tmpdir = temp_sibling(final)
    tmpdir.mkdir(mode=0o700)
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
