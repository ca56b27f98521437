"""Optional extras: each command checks the imports it needs before it does any work.

A command that needs an extra which is not installed stops before it starts worker pools or
creates output directories, with one line naming the ``pip install`` to run (exit 2), instead of
a ``ModuleNotFoundError`` traceback from deep inside (or from a worker process).

:data:`NEEDS` lists, per command, the extras it needs for a parsed command line.
"""

from __future__ import annotations

import argparse
import importlib
from collections.abc import Callable
from dataclasses import dataclass

from .errors import SentinelError

__all__ = ["EXTRAS", "NEEDS", "Extra", "MissingExtraError", "check_args", "require"]


class MissingExtraError(SentinelError):
    """An optional dependency a command needs is not installed."""


@dataclass(frozen=True)
class Extra:
    """One optional extra of the package: its pip name, what it is, the modules it provides."""

    name: str
    what: str
    modules: tuple[str, ...]


EXTRAS: dict[str, Extra] = {
    "live": Extra("live", "Cyclone DDS", ("cyclonedds",)),
    "eval": Extra("eval", "small_gicp and evo", ("small_gicp", "evo")),
    "fleet": Extra("fleet", "Dask distributed", ("dask", "distributed")),
}


def _live(args: argparse.Namespace) -> tuple[str, ...]:
    # Writing the XML profile and running on rclpy need no Cyclone DDS Python binding.
    if (getattr(args, "write_dds_config", None) or getattr(args, "write_fastdds_profile", None)
            or getattr(args, "rclpy", False)):
        return ()
    return ("live",)


# command -> extras it needs for this command line.
NEEDS: dict[str, Callable[[argparse.Namespace], tuple[str, ...]]] = {
    "live": _live,
    "replay": lambda args: ("live",),
    "evaluate": lambda args: ("eval",),
    "experiment": lambda args: ("eval",) if getattr(args, "evaluate", False) else (),
    "batch": lambda args: ("fleet",),
}


def require(command: str, extra: str) -> None:
    """Raise MissingExtraError unless every module of `extra` imports."""
    e = EXTRAS[extra]
    for module in e.modules:
        try:
            importlib.import_module(module)
        except ImportError as exc:
            missing = getattr(exc, "name", None) or module
            raise MissingExtraError(
                f"sentinel {command} needs {e.what} ({missing} is not installed): "
                f"pip install 'sentinel-slam[{e.name}]'"
            ) from None


def check_args(command: str | None, args: argparse.Namespace) -> None:
    """Check the extras `command` needs for the parsed `args` (a no-op for the others)."""
    needs = NEEDS.get(command or "")
    if needs is None:
        return
    for extra in needs(args):
        require(str(command), extra)
