"""The `sentinel` command: parse, call the library, map errors to exit codes.

Each subcommand lives in `sentinel_slam.commands.<name>` and provides
``register(subparsers) -> argparse.ArgumentParser`` and ``run(args) -> int``.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import signal
import sys
from collections.abc import Sequence

from . import __version__, extras, interrupts, outpaths
from .errors import SentinelError

__all__ = ["main"]

# Order is the order of `sentinel --help`.
COMMANDS = (
    "experiment",
    "simulate",
    "score",
    "report",
    "evaluate",
    "calibrate",
    "batch",
    "live",
    "replay",
    "map",
    "params",
)

EXIT_USAGE = 2


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        # One line, exit 2, like every other bad-input path.
        self.exit(EXIT_USAGE, f"sentinel: error: {message}\n")


def build_parser(only: str | None = None, listing: bool = False) -> argparse.ArgumentParser:
    """The `sentinel` parser with every subcommand, or with just `only` when it names one.

    Registering a command imports its module, and some import heavy libraries (the paper's
    experiment for its condition names): a robot running `sentinel live` builds only `live`.
    `listing`: no command is named (`sentinel --help`), so the commands that say their one line
    (a module-level HELP) are listed with it and not registered.
    """
    parser = _Parser(
        prog="sentinel",
        description="SENTINEL reliability scoring and gating for range-only 2D LiDAR.",
    )
    parser.add_argument("--version", action="version", version=f"sentinel-slam {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMANDS:
        if only in COMMANDS and name != only:
            continue
        modname = f"sentinel_slam.commands.{name}"
        if importlib.util.find_spec(modname) is None:
            continue  # command not built yet
        mod = importlib.import_module(modname)
        summary = getattr(mod, "HELP", None)
        if listing and summary is not None:
            # no command named: nothing parses a subcommand's arguments, the listing needs
            # its one line only (registering some imports the paper's experiment, numpy)
            sub.add_parser(name, help=summary)
            continue
        p = mod.register(sub)
        p.set_defaults(_run=mod.run)
    return parser


_PROCESS = False


def is_process() -> bool:
    """True when the command is this process (the console script, ``python -m``), not a
    call of :func:`main` from Python code that goes on after it."""
    return _PROCESS


def main(argv: Sequence[str] | None = None) -> int:
    global _PROCESS  # noqa: PLW0603
    _PROCESS = argv is None
    # First: SIGTERM / SIGHUP from here on unwind like Ctrl-C (temporaries removed, 143 / 129).
    with interrupts.installed():
        return _main(argv)


def _main(argv: Sequence[str] | None) -> int:
    words = list(sys.argv[1:] if argv is None else argv)
    # the first word that is no option names the command (the top level has only -h, --version)
    named = next((w for w in words if not w.startswith("-")), None)
    parser = build_parser(only=named, listing=named is None)
    args = parser.parse_args(words)
    if not getattr(args, "_run", None):
        parser.print_help(sys.stderr)
        return EXIT_USAGE
    try:
        # Before any work: refuse outputs over inputs, and say which extra is missing.
        outpaths.check_args(args.command, args)
        extras.check_args(args.command, args)
        return int(args._run(args) or 0)
    except SentinelError as exc:
        print(f"sentinel: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt as exc:
        signum = getattr(exc, "signum", signal.SIGINT)
        print(f"sentinel: interrupted ({signal.Signals(signum).name})", file=sys.stderr)
        return 128 + signum
    except BrokenPipeError:
        # `sentinel params --dump | head`: not an error worth a traceback.
        return 0


if __name__ == "__main__":
    sys.exit(main())
