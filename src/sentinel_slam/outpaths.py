"""The output-path guard: no command writes to, inside, or over one of its inputs.

A `--force` replaces an existing output by renaming a finished temporary sibling over it; aimed
at an input, that would destroy the recording (or the directory holding it). So before any work,
every output path a command was given is compared with every input path, symlinks and relative
paths resolved first, and these relations are refused, `--force` or not:

- the output *is* an input (the same path, or the same file through a link);
- the output lies *inside* an input bag (its directory, e.g. its own ``.mcap`` data file, or
  ``metadata.yaml``); a storage file of a bag directory given as input stands for that bag;
- the output *contains* an input (a parent directory: replacing it deletes the input).

A directory a command *searches* for bags (``sentinel batch DIR``) may hold the output (the
search skips it), but the output may not be, contain, or lie inside one of the bags under it.

Commands are listed once, in :data:`WRITERS`: which argument names hold outputs, which hold
inputs, and one example command line (the guard's test runs it against every relation).
"""

from __future__ import annotations

import argparse
import glob
import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from .errors import InputError

__all__ = [
    "BAG_SUFFIXES",
    "WRITERS",
    "OutputPathError",
    "Writer",
    "bag_root",
    "check_args",
    "check_paths",
]

BAG_SUFFIXES = (".mcap", ".db3", ".bag")
_METADATA = "metadata.yaml"


class OutputPathError(InputError):
    """An output path is, contains, or lies inside an input."""


@dataclass(frozen=True)
class Writer:
    """How one `sentinel` command names its paths (argparse destination names).

    Attributes:
        outputs: arguments holding a path the command writes (file or directory).
        inputs: arguments holding paths it reads (a bag, a parameter or world file); a list
            value (``nargs='+'``) counts every element; ``COND=PATH`` counts as PATH.
        search: arguments that may name directories (or globs) searched for bags.
        example: a command line that writes ``{out}`` from ``{bag}`` (or from the parameter
            or world file ``{file}`` for commands without a bag input); the guard's test runs it.
    """

    outputs: tuple[str, ...]
    inputs: tuple[str, ...] = ()
    search: tuple[str, ...] = ()
    example: str = ""


# Every command that writes. A new one is one line here (its test follows from it).
WRITERS: dict[str, Writer] = {
    "score": Writer(("out", "csv"), ("bag", "params", "map"),
                    example="score {bag} --out {out}"),
    "calibrate": Writer(("out",), ("bags", "params"), example="calibrate {bag} --out {out}"),
    "report": Writer(("out",), ("bags", "params", "world"),
                     example="report clean={bag} --world arena --out {out}"),
    "batch": Writer(("out",), ("params", "world", "map"), search=("bags",),
                    example="batch {bag} --out {out} --no-progress"),
    "simulate": Writer(("out",), ("world",),
                       example="simulate --world {file} --out {out}"),
    "experiment": Writer(("out",), ("params",), example="experiment --params {file} --out {out}"),
    "evaluate": Writer(("out",), ("params",), example="evaluate --params {file} --out {out}"),
    "live": Writer(("write_dds_config", "write_fastdds_profile"), ("params", "map"),
                   example="live --params {file} --write-dds-config {out}"),
    "map": Writer(("out",), ("bag", "params"), example="map {bag} --out {out}"),
}


def _resolve(p: str | Path) -> Path:
    return Path(os.path.abspath(os.path.expanduser(str(p)))).resolve()


def _is_bag_dir(p: Path) -> bool:
    return p.is_dir() and (p / _METADATA).is_file()


def _is_bag_file(p: Path) -> bool:
    return p.is_file() and p.suffix.lower() in BAG_SUFFIXES


def _holds_bag_files(p: Path) -> bool:
    """A directory with storage files directly in it (a bag whose metadata.yaml is lost)."""
    try:
        return p.is_dir() and any(c.suffix.lower() in (".mcap", ".db3") for c in p.iterdir())
    except OSError:
        return False


def bag_root(path: str | Path) -> Path:
    """The resolved bag `path` stands for: a storage file inside a bag directory is that
    directory (its other files, metadata.yaml included, belong to the same recording)."""
    p = _resolve(path)
    if p.is_file() and _is_bag_dir(p.parent):
        return p.parent
    return p


def _inside(a: Path, b: Path) -> bool:
    """True when `a` lies strictly inside `b` (both resolved)."""
    return b in a.parents


def _same(a: Path, b: Path) -> bool:
    if a == b:
        return True
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b)  # hard links too
    except OSError:
        return False


def _relation(out: Path, inp: Path, searched: bool) -> tuple[str, Path] | None:
    """How `out` collides with input `inp` (relation, the input path to name), or None."""
    if _same(out, inp):
        return "is", inp
    if _inside(inp, out):
        return "contains", inp
    if not _inside(out, inp):
        return None
    if _is_bag_dir(inp):
        return "lies inside", inp
    if not searched:
        # A bag directory whose metadata.yaml is missing still holds the recording; any other
        # directory is not a bag (the command itself says so).
        return ("lies inside", inp) if _holds_bag_files(inp) else None
    # Inside a searched directory: fine, unless it is, or lies inside, a bag found there.
    p = out
    while p != inp:
        if _is_bag_dir(p) or (p == out and _is_bag_file(p)):
            return ("is" if p == out else "lies inside"), p
        p = p.parent
    return None


def _what(inp: Path) -> str:
    if _is_bag_dir(inp) or _is_bag_file(inp):
        return "the input bag"
    return "the input directory" if inp.is_dir() else "the input"


def check_paths(
    inputs: Iterable[str | Path],
    outputs: Iterable[tuple[str, str | Path]],
    searched: Iterable[str | Path] = (),
) -> None:
    """Refuse any output that is, contains, or lies inside an input (see the module docstring).

    Args:
        inputs: paths read (missing ones are skipped: the command reports those itself).
        outputs: (label, path) of each path written; the label names it in the message
            (e.g. ``--out``).
        searched: directories or globs searched for bags.

    Raises:
        OutputPathError: one line naming both paths.
    """
    ins: list[tuple[Path, bool]] = []
    for raw, is_search in [(p, False) for p in inputs] + [(p, True) for p in searched]:
        candidate = _expand(raw, is_search)
        if candidate.exists():
            ins.append((bag_root(candidate), is_search))
    for label, raw_out in outputs:
        out = _resolve(raw_out)
        for inp, is_search in ins:
            hit = _relation(out, inp, is_search)
            if hit is not None:
                rel, target = hit
                raise OutputPathError(
                    f"{label} {raw_out} {rel} {_what(target)} {target}: refused with or without "
                    f"--force (nothing was written); choose an output outside the inputs"
                )


def _expand(raw: str | Path, searched: bool) -> Path:
    """The resolved path an argument names (a glob: its fixed leading part)."""
    text = os.path.expanduser(str(raw))
    if searched and glob.has_magic(text):
        fixed: list[str] = []
        for part in Path(text).parts:
            if glob.has_magic(part):
                break
            fixed.append(part)
        return _resolve(Path(*fixed) if fixed else Path("."))
    if not Path(text).exists() and "=" in text:
        # COND=PATH (sentinel report).
        cond, _, rest = text.partition("=")
        if cond and "/" not in cond:
            text = rest
    return _resolve(text)


def _values(args: argparse.Namespace, names: Iterable[str]) -> list[str]:
    out: list[str] = []
    for name in names:
        v = getattr(args, name, None)
        if v is None:
            continue
        if isinstance(v, (list, tuple)):
            out.extend(str(x) for x in v if x is not None)
        else:
            out.append(str(v))
    return out


def check_args(command: str | None, args: argparse.Namespace) -> None:
    """The guard for one parsed command line (a no-op for commands that do not write)."""
    spec = WRITERS.get(command or "")
    if spec is None:
        return
    outputs = [(f"--{name.replace('_', '-')}", value)
               for name in spec.outputs for value in _values(args, (name,))]
    if not outputs:
        return
    inputs = _values(args, spec.inputs)
    check_paths([*inputs, *_map_images(inputs)], outputs, _values(args, spec.search))


def _map_images(paths: Iterable[str]) -> list[str]:
    """The image files that map_server map files among `paths` name (a map is its YAML and
    its PGM/PNG: overwriting either loses it). Anything unreadable is left to the command."""
    import yaml

    out: list[str] = []
    for raw in paths:
        p = Path(os.path.expanduser(raw))
        if p.suffix.lower() not in (".yaml", ".yml") or not p.is_file():
            continue
        try:
            doc = yaml.safe_load(p.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, yaml.YAMLError):
            continue
        image = doc.get("image") if isinstance(doc, dict) else None
        if isinstance(image, str) and image:
            out.append(str(p.parent / os.path.expanduser(image)))
    return out
