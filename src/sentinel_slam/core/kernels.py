"""Which implementation the per-scan hot paths use: compiled kernels or numpy.

The compiled kernels (:mod:`.kernels_numba`) replace the per-call interpreter and numpy overhead
of R_geo, R_cross's projection and window median and the sector score's local median; the
results are bit-identical to the numpy path (same operations, same order; tested). numba is
a dependency wherever it publishes wheels; where it cannot be installed, or with
``SENTINEL_KERNELS=numpy`` in the environment, the numpy path runs instead and gives the same
numbers.

numba is imported on the first scan, never at package import, so ``sentinel --help`` does not
pay for it; each kernel is compiled once per machine and cached on disk (numba's
``cache=True``: next to the package when writable, else in the user's cache directory), and
loaded from there on its first call, so a run loads only the kernels it uses. Loading numba and
the cached kernels still costs ~1 CPU-s and ~120 MB once per process, so commands whose
per-scan work is small next to their I/O keep the numpy path (:func:`set_default`). A process
that must answer its first scan at once loads them in a background thread
(:func:`load_in_background`, which :mod:`.warmup` drives): the numpy path serves until then
(the live node always; `sentinel score` where the bag is long enough for them to pay back).
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from types import ModuleType
from typing import TypeVar

__all__ = ["BACKENDS", "backend", "compiled", "load_in_background", "loading", "on_both",
           "requested", "set_default", "use"]

T = TypeVar("T")

BACKENDS = ("auto", "numba", "numpy")
_ENV = "SENTINEL_KERNELS"

_UNSET = object()
_PENDING = object()       # loading in a background thread: the numpy path serves meanwhile
_module: object = _UNSET  # the kernels module, None (numpy path), _UNSET (undecided), _PENDING
_loaded: ModuleType | None = None   # what the background loader finished with
_this_thread = threading.local()    # the background loader sees the module while it warms
_forced: str | None = None  # set by use()
_default = "auto"  # what "auto" means in this process (set_default)


def _choice() -> str:
    choice = requested()
    return _default if choice == "auto" else choice


def requested() -> str:
    """What the process was asked for: "numba" or "numpy" by ``SENTINEL_KERNELS`` (or
    :func:`use`), else "auto" (a command's policy decides, :func:`set_default`)."""
    if _forced is not None:
        return _forced
    choice = os.environ.get(_ENV, "auto").strip().lower() or "auto"
    return choice if choice in BACKENDS else "auto"


def set_default(choice: str) -> None:
    """What "auto" (no ``SENTINEL_KERNELS`` in the environment) means from now on; call it
    before the first scan. A command whose per-scan work is small next to its I/O (bag
    scoring without the map-less detectors: ~0.2 CPU-s per minute of bag saved against ~1
    CPU-s and ~120 MB of numba start-up) sets "numpy"; the environment variable still
    overrides it (:func:`requested`)."""
    global _default, _module  # noqa: PLW0603 (process-wide policy, like the cache above)
    if choice not in BACKENDS:
        raise ValueError(f"unknown kernel backend {choice!r}; expected one of {BACKENDS}")
    _default = choice
    _module = _UNSET


def compiled() -> ModuleType | None:
    """The compiled kernels module, or None when the numpy path is to be used (cheap: called
    on every scan)."""
    module = _module
    if module is _UNSET:
        module = _load()
    elif module is _PENDING:
        return _pending()
    return module  # type: ignore[return-value]


def _pending() -> ModuleType | None:
    global _module  # noqa: PLW0603 (the module-level cache above)
    mine = getattr(_this_thread, "module", None)
    if mine is not None:
        return mine
    if _loaded is None:
        return None
    _module = _loaded
    return _loaded


def loading() -> bool:
    """True while the background loader has not finished (the numpy path serves)."""
    return _module is _PENDING and _loaded is None


def load_in_background(warm: Callable[[], object] | None = None) -> threading.Thread | None:
    """Import the compiled kernels and run `warm` (loading the kernels it calls from the disk
    cache, compiling them on a machine's first run) in a daemon thread; until it is done,
    :func:`compiled` answers None everywhere else and the numpy path, which gives the same
    results, serves. Returns the thread, or None when the numpy path was chosen or the
    kernels are already decided. For long-lived processes (the live node): a short command
    would end while the thread still works."""
    global _module  # noqa: PLW0603
    if _module is not _UNSET or _choice() == "numpy":
        return None
    _module = _PENDING

    def run() -> None:
        global _loaded, _module  # noqa: PLW0603
        try:
            from . import kernels_numba as module
        except ImportError:
            if _module is _PENDING:
                _module = None
            return
        _this_thread.module = module
        try:
            if warm is not None:
                warm()
        finally:
            _this_thread.module = None
            _loaded = module

    global _thread  # noqa: PLW0603
    _stop.clear()
    thread = _thread = threading.Thread(target=run, name="sentinel-kernels", daemon=True)
    thread.start()
    return thread


_stop = threading.Event()
_thread: threading.Thread | None = None


def stopping() -> bool:
    """True once :func:`finish_background` was called: a warm-up returns at its next step."""
    return _stop.is_set()


def finish_background(timeout_s: float = 30.0) -> bool:
    """Stop the background loader at its next step and wait for it (at most `timeout_s`):
    a process that exits while numba's compiler runs in a daemon thread is aborted inside LLVM
    (SIGABRT, not its exit code). True when no loader is left running."""
    _stop.set()
    thread = _thread
    if thread is None or not thread.is_alive():
        return True
    thread.join(timeout_s)
    return not thread.is_alive()


def _load() -> ModuleType | None:
    global _module  # noqa: PLW0603 (a module-level cache read on every scan)
    module = None
    choice = _choice()
    if choice != "numpy":
        try:
            from . import kernels_numba as module  # lazy: numba takes ~0.3 s to import
        except ImportError:
            if choice == "numba":
                raise
            module = None
    _module = module
    return module


def backend() -> str:
    """"numba" or "numpy": what the hot paths run on in this process."""
    return "numba" if compiled() is not None else "numpy"


@contextmanager
def use(choice: str) -> Iterator[None]:
    """Run a block with the given backend ("numba", "numpy" or "auto"); for tests and
    benchmarks that compare the two paths in one process."""
    if choice not in BACKENDS:
        raise ValueError(f"unknown kernel backend {choice!r}; expected one of {BACKENDS}")
    global _forced, _module
    saved = (_forced, _module)
    _forced, _module = choice, _UNSET
    try:
        yield
    finally:
        _forced, _module = saved


def on_both(fn: Callable[[], T]) -> tuple[T, T]:
    """(fn() on the compiled kernels, fn() on the numpy path): to check on a machine that the
    two give the same results (tests, benchmarks). Needs numba."""
    with use("numba"):
        fast = fn()
    with use("numpy"):
        slow = fn()
    return fast, slow
