"""Find the bags a batch names: paths, globs and directories of recordings.

A ROS 2 bag is either a directory holding `metadata.yaml` (what `ros2 bag record` writes) or a
single `.mcap` / `.db3` file (rosbags reads those without metadata); a ROS 1 `.bag` file is
recognised too and left to the scorer. A directory that is not a bag is searched recursively;
a storage file inside a bag directory stands for that bag.

Each bag gets a stable output name: its path relative to the root the user named (the directory
searched, or the fixed prefix of a glob), with separators replaced by `__`, so that
`fleet/robot1/run3` scored from `fleet` is `robot1__run3` on every re-run however the fleet grows.
"""

from __future__ import annotations

import glob
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import yaml

from ...errors import InputError

__all__ = ["BAG_SUFFIXES", "BagRef", "discover_bags", "robot_from_metadata", "robot_of"]

BAG_SUFFIXES = (".mcap", ".db3", ".bag")
_METADATA = "metadata.yaml"
# Keys a recorder may put in metadata.yaml `custom_data` to name the robot.
_ROBOT_KEYS = ("robot", "robot_name", "robot_id", "robot_namespace")
_UNSAFE = re.compile(r"[^A-Za-z0-9._+=@-]+")


@dataclass(frozen=True)
class BagRef:
    """One input bag: absolute `path` (directory or file) and its output `name`."""

    path: Path
    name: str
    robot: str = "unknown"

    @property
    def is_dir(self) -> bool:
        return self.path.is_dir()


def _is_bag_dir(p: Path) -> bool:
    return p.is_dir() and (p / _METADATA).is_file()


def _is_bag_file(p: Path) -> bool:
    return p.is_file() and p.suffix.lower() in BAG_SUFFIXES


def _owning_bag_dir(p: Path) -> Path | None:
    """The bag directory a storage file belongs to (split bags have several files)."""
    parent = p.parent
    return parent if _is_bag_dir(parent) else None


def _walk_bags(root: Path, exclude: Path | None) -> list[Path]:
    """Bags under `root` sorted by path, never descending into a bag, into `exclude` or into
    hidden directories (staging areas)."""
    found = []
    for dirpath, dirnames, filenames in os.walk(root, followlinks=False):
        d = Path(dirpath)
        if exclude is not None and _within(d, exclude):
            dirnames[:] = []
            continue
        if _METADATA in filenames:
            dirnames[:] = []
            found.append(d)
            continue
        dirnames[:] = [n for n in dirnames if not n.startswith(".")]
        found.extend(d / f for f in filenames
                     if Path(f).suffix.lower() in BAG_SUFFIXES and not f.startswith("."))
    return sorted(found, key=lambda p: p.as_posix())


def _within(p: Path, root: Path) -> bool:
    try:
        p.relative_to(root)
    except ValueError:
        return False
    return True


def _glob_root(pattern: str) -> Path:
    """The longest leading part of a glob without wildcards (what the names are relative to)."""
    parts = Path(pattern).parts
    fixed = []
    for part in parts:
        if glob.has_magic(part):
            break
        fixed.append(part)
    return Path(*fixed) if fixed else Path(".")


def _stem(p: Path) -> str:
    return p.stem if p.suffix.lower() in BAG_SUFFIXES else p.name


def _name(bag: Path, root: Path | None) -> str:
    if root is not None and bag != root and _within(bag, root):
        rel = bag.relative_to(root)
        parts = [*rel.parts[:-1], _stem(rel)]
    else:
        parts = [_stem(bag)]
    name = "__".join(_UNSAFE.sub("_", part) for part in parts if part)
    return name.strip(".") or "bag"


def _expand(spec: str, exclude: Path | None) -> list[tuple[Path, Path | None]]:
    """(bag, naming root) pairs for one command-line argument."""
    expanded = os.path.expanduser(spec)
    if glob.has_magic(expanded):
        root = Path(os.path.abspath(_glob_root(expanded)))
        found: list[tuple[Path, Path | None]] = []
        for m in sorted(glob.glob(expanded, recursive=True)):
            p = Path(os.path.abspath(m))
            if exclude is not None and _within(p, exclude):
                continue
            if _is_bag_dir(p) or (_is_bag_file(p) and _owning_bag_dir(p) is None):
                found.append((p, root))
            elif _is_bag_file(p):
                found.append((_owning_bag_dir(p), root))  # type: ignore[arg-type]
            elif p.is_dir():
                found.extend((b, root) for b in _walk_bags(p, exclude))
            # Other matches (notes, CSVs next to the bags) are not bags: a glob may catch them.
        if not found:
            raise InputError(f"no bags match {spec}")
        return found
    p = Path(os.path.abspath(expanded))
    if not p.exists():
        raise InputError(f"bag not found: {spec}")
    if _is_bag_dir(p):
        return [(p, None)]
    if p.is_file():
        if not _is_bag_file(p):
            raise InputError(f"not a bag (expected a directory with metadata.yaml, or a "
                             f"{'/'.join(BAG_SUFFIXES)} file): {spec}")
        owner = _owning_bag_dir(p)
        return [(owner, None)] if owner is not None else [(p, None)]
    bags = [(b, p) for b in _walk_bags(p, exclude)]
    if not bags:
        raise InputError(f"no bags under {spec}")
    return bags


def discover_bags(
    specs: Sequence[str],
    exclude: str | Path | None = None,
    robot_pattern: str | None = None,
) -> list[BagRef]:
    """Expand BAGS_OR_GLOB arguments into unique bags with stable, unique output names.

    `exclude` (the batch's output directory) is never searched, so adapted bags written by an
    earlier run are not scored again. Raises InputError for a path that does not exist, a file
    that is not a bag, or an argument that yields no bag.
    """
    if not specs:
        raise InputError("no bags given")
    pattern = _compile_robot_pattern(robot_pattern)
    ex = Path(os.path.abspath(exclude)) if exclude is not None else None
    seen: set[Path] = set()
    used: set[str] = set()
    out: list[BagRef] = []
    for spec in specs:
        for bag, root in _expand(spec, ex):
            if bag in seen:
                continue
            seen.add(bag)
            base = _name(bag, root)
            name, k = base, 2
            while name.lower() in used:  # case-insensitive: output dirs may be on such a disk
                name = f"{base}~{k}"
                k += 1
            used.add(name.lower())
            out.append(BagRef(path=bag, name=name, robot=robot_of(bag, pattern)))
    return out


def _compile_robot_pattern(pattern: str | None) -> re.Pattern[str] | None:
    if pattern is None:
        return None
    try:
        return re.compile(pattern)
    except re.error as exc:
        raise InputError(f"invalid --robot-pattern {pattern!r}: {exc}") from None


def robot_from_metadata(bag: Path) -> str | None:
    """The robot named in a bag's metadata.yaml `custom_data` (robot / robot_name / robot_id /
    robot_namespace), or None."""
    meta = bag / _METADATA if bag.is_dir() else None
    if meta is None or not meta.is_file():
        return None
    try:
        doc = yaml.safe_load(meta.read_text(encoding="utf-8"))
        custom = doc["rosbag2_bagfile_information"].get("custom_data") or {}
    except (OSError, UnicodeDecodeError, yaml.YAMLError, KeyError, TypeError, AttributeError):
        return None  # the scorer reports an unreadable bag; the robot is just unknown
    if not isinstance(custom, dict):
        return None
    for key in _ROBOT_KEYS:
        value = custom.get(key)
        if value not in (None, ""):
            return str(value)
    return None


def robot_of(bag: Path, pattern: re.Pattern[str] | None) -> str:
    """The robot a bag belongs to: the naming rule first (group `robot`, else group 1, else
    the whole match, searched in the bag's absolute path), then the bag's metadata."""
    if pattern is not None:
        m = pattern.search(bag.as_posix())
        if m is not None:
            if "robot" in m.groupdict():
                value = m.group("robot")
            elif m.groups():
                value = m.group(1)
            else:
                value = m.group(0)
            if value:
                return value
    return robot_from_metadata(bag) or "unknown"
