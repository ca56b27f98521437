"""Dask distributed clients: a LocalCluster on this machine, or a running scheduler.

With `--scheduler ADDRESS` the same batch runs on any Dask deployment (dask-kubernetes,
dask-jobqueue on SLURM, `dask scheduler` + `dask worker` by hand): the workers must have
sentinel-slam installed and see the bags and the output directory at the same paths.
Dask is imported lazily: only `sentinel batch` needs it (the `fleet` extra).
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Iterator
from typing import Any

from ...errors import ConfigError, TransportError

__all__ = ["CONNECT_TIMEOUT_S", "check_workers", "default_workers", "open_client"]

# How long open_client waits for a scheduler to answer (tests shorten it).
CONNECT_TIMEOUT_S = 20.0
_WAIT_WORKERS_S = 60.0


def _distributed() -> Any:
    try:
        import distributed
    except ImportError:
        raise ConfigError(
            "sentinel batch needs Dask distributed: pip install 'sentinel-slam[fleet]'"
        ) from None
    return distributed


def default_workers() -> int:
    """One single-threaded worker process per CPU this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


@contextlib.contextmanager
def open_client(scheduler: str | None = None, workers: int | None = None) -> Iterator[Any]:
    """A `distributed.Client`: connected to `scheduler`, or to a fresh LocalCluster of
    `workers` processes with one thread each (scoring is CPU-bound numpy; threads would share
    the GIL between the CDR decoding of different bags)."""
    distributed = _distributed()
    if scheduler:
        try:
            client = distributed.Client(scheduler, timeout=CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError, ValueError) as exc:
            raise TransportError(f"cannot reach the Dask scheduler at {scheduler}: "
                                 f"{' '.join(str(exc).split()) or type(exc).__name__}") from None
        try:
            try:
                client.wait_for_workers(1, timeout=_WAIT_WORKERS_S)
            except (TimeoutError, OSError):
                raise TransportError(
                    f"the Dask scheduler at {scheduler} has no workers "
                    f"(waited {_WAIT_WORKERS_S:.0f} s)"
                ) from None
            yield client
        finally:
            client.close()
        return
    n = default_workers() if workers is None else workers
    if n < 1:
        raise ConfigError(f"--workers must be at least 1, got {n}")
    import dask

    local_config = {
        # The workers' statistical profiler samples the scoring thread every 10 ms; nobody
        # reads those profiles here, and scoring is CPU-bound Python.
        "distributed.worker.profile.enabled": False,
        # Dask starts workers with MALLOC_TRIM_THRESHOLD_=65536, which also freezes glibc's
        # mmap threshold at 128 KiB: every depth image (814 KB) and its temporaries is then
        # mmap'ed and unmapped, 5x the page faults of a plain process (measured: +0.5-1 s of
        # system time per minute of 848x480 depth). Scoring streams in ~100 MB, so glibc's
        # default (dynamic) behaviour is what we want; a value set in the environment wins.
        "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
    }
    with dask.config.set(local_config):
        cluster = distributed.LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            # A free port, not 8787: several batches (or other Dask users) may share a machine.
            dashboard_address="127.0.0.1:0",
            # Dask logs its own shutdown races (heartbeats to a closing scheduler) at ERROR;
            # a bag's failures reach the user through its error record instead.
            silence_logs=logging.CRITICAL,
        )
    try:
        client = distributed.Client(cluster)
        try:
            yield client
        finally:
            client.close()
    finally:
        cluster.close()


def _probe(out_dir: str) -> dict[str, Any]:
    """Runs on every worker: can it import the package (and the scorer) and see the output?"""
    import sentinel_slam

    info: dict[str, Any] = {"version": sentinel_slam.__version__, "sees_out": False, "error": ""}
    try:
        from . import jobs

        jobs.load_scorer()  # imports rosbags and the scorer now, not during the first bag
    except Exception as exc:  # reported to the client as one line
        info["error"] = " ".join(str(exc).split()) or type(exc).__name__
    info["sees_out"] = os.path.isdir(out_dir)
    return info


def check_workers(client: Any, out_dir: str) -> int:
    """Warm every worker up and check it can do the job; returns the number of workers."""
    import sentinel_slam

    try:
        infos = client.run(_probe, out_dir)
    except Exception as exc:  # a worker without the package, typically
        raise TransportError(f"Dask workers cannot run sentinel-slam: "
                             f"{' '.join(str(exc).split()) or type(exc).__name__}") from None
    for addr, info in infos.items():
        if info["error"]:
            raise TransportError(f"Dask worker {addr} cannot score bags: {info['error']}")
        if not info["sees_out"]:
            raise TransportError(
                f"Dask worker {addr} cannot see the output directory {out_dir} "
                "(it must be on a filesystem shared at the same path)"
            )
        if info["version"] != sentinel_slam.__version__:
            raise TransportError(
                f"Dask worker {addr} runs sentinel-slam {info['version']}, this client "
                f"{sentinel_slam.__version__}"
            )
    return len(infos)
