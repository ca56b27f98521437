"""SIGTERM and SIGHUP end a command as Ctrl-C does.

`timeout`, systemd, a CI cancel and a closed terminal send SIGTERM or SIGHUP, whose default
action kills Python on the spot: no ``finally`` runs, so temporaries stay behind. :func:`installed`
turns both (and SIGINT) into :class:`Interrupted`, a KeyboardInterrupt, so the same unwinding
removes them and the command exits 128 + the signal's number.

Two refinements keep that unwinding whole:

- a signal inside :func:`deferred` (the rename pair that swaps a finished output in) waits until
  the block is done, so an output is either the old one or the new one;
- once one signal is being handled, later ones are ignored: a second Ctrl-C or a `timeout` that
  also signals the process group must not stop the clean-up halfway (SIGKILL still ends the
  process, and the next run removes what it left; see :mod:`sentinel_slam.atomic`).
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator

__all__ = ["SIGNALS", "Interrupted", "deferred", "installed"]

SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))


class Interrupted(KeyboardInterrupt):
    """A signal asked the command to stop; `signum` is which."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


_state = {"depth": 0, "held": 0, "unwinding": False}
_lock = threading.Lock()


def _handler(signum: int, frame: object) -> None:
    if _state["unwinding"]:
        return
    if _state["depth"]:
        _state["held"] = _state["held"] or signum
        return
    _state["unwinding"] = True
    raise Interrupted(signum)


@contextlib.contextmanager
def installed() -> Iterator[None]:
    """Route SIGINT, SIGTERM and SIGHUP through :class:`Interrupted` inside the block (main
    thread only; the previous handlers come back after it, for callers such as a test run)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _state.update(depth=0, held=0, unwinding=False)
    previous = {sig: signal.signal(sig, _handler) for sig in SIGNALS}
    try:
        yield
    finally:
        for sig, h in previous.items():
            signal.signal(sig, h)
        _state["unwinding"] = False


@contextlib.contextmanager
def deferred() -> Iterator[None]:
    """Hold a signal that arrives inside the block until its end (then raise it)."""
    with _lock:
        _state["depth"] += 1
    try:
        yield
    finally:
        with _lock:
            _state["depth"] -= 1
            held = _state["held"] if _state["depth"] == 0 else 0
            if held:
                _state["held"] = 0
        if held and not _state["unwinding"]:
            _state["unwinding"] = True
            raise Interrupted(held)
