"""The batch itself: discover, skip what is complete, score the rest on Dask, summarise.

`run_batch` reads like the command: plan the jobs, score the ones still to do as Dask tasks
(largest bags first, so the last task to finish is a short one), follow them as they complete
with one progress bar for the whole batch, then write the fleet summary.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import socket
import sys
import time
import uuid
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ...atomic import atomic_file, remove_path, sweep_stale
from ...errors import InputError
from ...outpaths import check_paths
from ...params import Params, dump_params
from ...progress import format_eta
from .cluster import check_workers, open_client
from .discover import BagRef, discover_bags
from .jobs import (
    ERROR,
    FORMAT,
    KIND_CRASH,
    BagJob,
    JobResult,
    config_hash,
    fingerprint,
    job_state,
    one_line,
    run_job,
    write_json_atomic,
)
from .summary import write_summary

__all__ = ["BAGS_DIR", "BatchRun", "plan_jobs", "run_batch"]

BAGS_DIR = "bags"
LOCK = ".sentinel-batch.lock"


@dataclass
class BatchRun:
    """What a batch run did: per-bag outcome counts, the failures, throughput, the summary.

    Not a verdict table: each bag's verdicts are in its per-scan CSV (`records`)."""

    total: int
    skipped: int  # complete from an earlier run
    skipped_failed: int  # recorded input failure from an earlier run, unchanged
    scored: int
    failed: list[tuple[str, str]] = field(default_factory=list)  # (bag, one-line error) this run
    workers: int = 0
    scans: int = 0  # scans scored by this run
    seconds: float = 0.0  # wall time of the scoring phase (cluster start-up excluded)
    worker_seconds: float = 0.0  # sum over bags of the worker's time for the whole job
    score_seconds: float = 0.0  # sum over bags of the time inside score_bag
    summary: dict[str, Any] = field(default_factory=dict)

    @property
    def all_failed(self) -> list[tuple[str, str]]:
        """Every bag without a good output: failures of this run and recorded ones."""
        return [(x["bag"], x["error"]) for x in self.summary.get("failed", [])] or self.failed


def plan_jobs(
    bags: Sequence[BagRef],
    out_dir: Path,
    params: Params,
    storage: str | None = None,
    adapted: bool = True,
    lidar_only: bool = False,
    map_spec: str | None = None,
) -> list[BagJob]:
    # a reference map (a map file or a topic in each bag) changes every bag's outputs
    options = {"map_spec": map_spec} if map_spec else {}
    chash = config_hash(params, storage, lidar_only, extra=_map_identity(map_spec))
    return [
        BagJob(
            name=b.name,
            source=str(b.path),
            out_dir=str(out_dir / BAGS_DIR / b.name),
            params=params,
            config_hash=chash,
            robot=b.robot,
            storage=storage,
            adapted=adapted,
            lidar_only=lidar_only,
            score_options=dict(options),
        )
        for b in bags
    ]


def _map_identity(map_spec: str | None) -> dict[str, str] | None:
    """What of the map enters the configuration hash: the topic, or the file's path and the
    digest of its YAML and image (an edited map scores again)."""
    if not map_spec:
        return None
    from ...ros.maps import is_map_topic, load_map_file

    if is_map_topic(map_spec):
        return {"map_topic": map_spec}
    grid = load_map_file(map_spec)   # bad map: one line before any work
    digest = hashlib.sha256(grid.data.tobytes() + repr((grid.resolution_m, grid.origin))
                            .encode()).hexdigest()[:16]
    return {"map_file": str(Path(map_spec).resolve()), "map_digest": digest}


@contextlib.contextmanager
def _batch_lock(out: Path) -> Iterator[None]:
    """One batch at a time per output directory (two would score the same bags twice and
    race on their outputs). A lock left by a killed batch on this host is taken over."""
    lock = out / LOCK
    me = {"pid": os.getpid(), "host": socket.gethostname(), "started": time.time()}
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            try:
                other = json.loads(lock.read_text(encoding="utf-8"))
            except (OSError, ValueError):
                other = {}
            if other.get("host") == me["host"] and not _alive(int(other.get("pid", -1))):
                with contextlib.suppress(FileNotFoundError):
                    lock.unlink()
                continue
            raise InputError(
                f"another sentinel batch (pid {other.get('pid', '?')} on "
                f"{other.get('host', '?')}) is writing {out}; if it is dead, remove {lock}"
            ) from None
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            json.dump(me, fh)
        break
    try:
        yield
    finally:
        with contextlib.suppress(FileNotFoundError):
            lock.unlink()


def _alive(pid: int) -> bool:
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _size(job: BagJob) -> int:
    try:
        return int(fingerprint(job.source)["size"])
    except OSError:
        return 0


class _Progress:
    """One report for the whole batch on stderr: bags done / total, scans per second.

    A tqdm bar on a terminal; in a log (stderr not a terminal: cron, SLURM) one plain line
    every `LOG_EVERY_S` seconds and at the end.
    """

    LOG_EVERY_S = 10.0

    def __init__(self, total: int, enabled: bool, desc: str = "sentinel batch",
                 rate: bool = True) -> None:
        self.total = total
        self.show_rate = rate
        self.enabled = enabled
        self.t0 = time.perf_counter()
        self.last_log = self.t0
        self.done = 0
        self.scans = 0
        self.failed = 0
        self.bar = None
        if enabled and sys.stderr.isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=total, unit="bag", desc=desc, file=sys.stderr,
                            dynamic_ncols=True, leave=True)

    def _rate(self) -> float:
        return self.scans / max(time.perf_counter() - self.t0, 1e-9)

    def line(self) -> str:
        rate = f", {self._rate():,.0f} scans/s" if self.show_rate else ""
        elapsed = time.perf_counter() - self.t0
        eta = (f", ETA {format_eta(elapsed / self.done * (self.total - self.done))}"
               if 0 < self.done < self.total else "")
        return f"{self.done}/{self.total} bags, {self.failed} failed{rate}{eta}"

    def update(self, res: JobResult) -> None:
        self.done += 1
        self.scans += res.scans
        self.failed += res.status != "ok"
        if not self.enabled:
            return
        if self.bar is not None:
            rate = f"{self._rate():,.0f} scans/s, " if self.show_rate else ""
            self.bar.set_postfix_str(f"{rate}{self.failed} failed", refresh=False)
            self.bar.update(1)
            if res.status != "ok":
                self.bar.write(f"sentinel batch: {res.name}: {res.error}", file=sys.stderr)
            return
        if res.status != "ok":
            _note(f"{res.name}: {res.error}")
        now = time.perf_counter()
        if now - self.last_log >= self.LOG_EVERY_S or self.done == self.total:
            self.last_log = now
            _note(self.line())

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _note(msg: str) -> None:
    print(f"sentinel batch: {msg}", file=sys.stderr)


class _Cluster:
    """Opens the Dask client on first use only (a batch with nothing to do starts nothing)."""

    def __init__(self, client: Any, scheduler: str | None, workers: int | None,
                 out_dir: Path) -> None:
        self._given = client
        self._args = (scheduler, workers)
        self._out = out_dir
        self._stack = contextlib.ExitStack()
        self.client: Any = None
        self.workers = 0

    def get(self) -> Any:
        if self.client is None:
            if self._given is not None:
                self.client = self._given
            else:
                self.client = self._stack.enter_context(open_client(*self._args))
            self.workers = check_workers(self.client, str(self._out))
        return self.client

    def __enter__(self) -> _Cluster:
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        self._stack.close()
        own = self._given is None and self._args[0] is None
        if own and isinstance(exc_type, type) and issubclass(exc_type, (KeyboardInterrupt,
                                                                         SystemExit)):
            # Interrupted: our workers went with the cluster, some killed inside a bag, so
            # nothing of theirs still writes and their half-written staging can go now.
            _sweep_staging(self._out)


def _sweep_staging(out_dir: Path) -> None:
    for bag_dir in (out_dir / BAGS_DIR).glob("*"):
        for stale in bag_dir.glob(".staging-*"):
            remove_path(stale)
        sweep_stale(bag_dir)
    sweep_stale(out_dir)


def run_batch(
    specs: Sequence[str],
    out: str | Path,
    params: Params,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    storage: str | None = None,
    adapted: bool = True,
    lidar_only: bool = False,
    robot_pattern: str | None = None,
    retry_failed: bool = False,
    progress: bool = True,
    figures: bool = True,
    world: str | None = None,
    pose_topic: str | None = None,
    client: Any = None,
    map_spec: str | None = None,
) -> BatchRun:
    """Score every bag `specs` names into `out` (see the module and `jobs` docstrings).

    `world`: a world file (or built-in world name) for the spatial map, with poses from
    `pose_topic`. `client`: an existing `distributed.Client` to use (left open); otherwise one
    is opened on `scheduler`, or on a LocalCluster of `workers` processes, when there is work.
    """
    out_dir = Path(os.path.abspath(out))
    # Before discovery (which skips out_dir): `--out DIR` for `batch DIR` is refused as such.
    check_paths([], [("--out", out)], specs)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(f"--out is not a directory: {out}")
    bags = discover_bags(specs, exclude=out_dir, robot_pattern=robot_pattern)
    spec = None
    if world is not None:
        from .spatial import resolve_world

        spec = resolve_world(world, pose_topic)
    out_dir.mkdir(parents=True, exist_ok=True)
    with _batch_lock(out_dir), _Cluster(client, scheduler, workers, out_dir) as cluster:
        jobs = plan_jobs(bags, out_dir, params, storage, adapted, lidar_only,
                         str(Path(map_spec).resolve()) if map_spec and not map_spec.startswith("/")
                         else map_spec)
        states = {j.name: job_state(j, retry_failed) for j in jobs}
        todo = sorted((j for j in jobs if states[j.name] == "todo"), key=_size, reverse=True)
        result = BatchRun(
            total=len(jobs),
            skipped=sum(s == "complete" for s in states.values()),
            skipped_failed=sum(s == "failed" for s in states.values()),
            scored=0,
        )
        # The resolved configuration next to the results (what every manifest's hash names).
        with atomic_file(out_dir / "params.yaml", force=True) as fh:
            fh.write(dump_params(params))
        parts = [f"{result.total} bags"]
        if result.skipped:
            parts.append(f"{result.skipped} already complete")
        if result.skipped_failed:
            parts.append(f"{result.skipped_failed} failed before and unchanged")
        if todo:
            cluster.get()
            result.workers = cluster.workers
            parts.append(f"{len(todo)} to score on {result.workers} worker"
                         f"{'s' if result.workers != 1 else ''}")
            _note(", ".join(parts))
            t0 = time.perf_counter()
            try:
                for res in _run_tasks(cluster.client, run_job, todo, (), progress,
                                      "sentinel batch"):
                    if res.status == "ok":
                        result.scored += 1
                        result.scans += res.scans
                        result.worker_seconds += res.seconds
                        result.score_seconds += res.score_seconds
                    else:
                        result.failed.append((res.name, res.error))
            except (KeyboardInterrupt, SystemExit):
                _note(f"stopped after {result.scored + len(result.failed)} of {len(todo)} bags; "
                      "the scored ones are kept: run the same command again to finish")
                raise
            result.seconds = time.perf_counter() - t0
        else:
            _note(", ".join(parts) + "; nothing to score")
        spatial = None
        if spec is not None:
            spatial = _map(cluster, jobs, spec, progress)
        meta = {
            "out": out_dir.as_posix(),
            "profile": params.profile_label,
            "config_hash": jobs[0].config_hash if jobs else None,
            "run": {
                "workers": result.workers,
                "scheduler": scheduler or "local",
                "scored": result.scored,
                "skipped": result.skipped,
                "skipped_failed": result.skipped_failed,
                "failed": len(result.failed),
                "scans": result.scans,
                "seconds": result.seconds,
                "scans_per_s": result.scans / result.seconds if result.seconds else None,
            },
        }
        result.summary = write_summary(out_dir, jobs, meta, spatial, figures=figures)
    return result


def _map(cluster: _Cluster, jobs: list[BagJob], spec: Any, progress: bool) -> dict[str, Any]:
    """Locate the scored bags not yet located for this world, then sum them into the map."""
    from .spatial import run_spatial, spatial_state, spatial_summary

    by_name = {j.name: j for j in jobs}
    todo = [j for j in jobs if job_state(j) == "complete" and not spatial_state(j, spec)]
    crashed = []
    if todo:
        _note(f"placing {len(todo)} bag{'s' if len(todo) != 1 else ''} on {spec.world}")
        for res in _run_tasks(cluster.get(), run_spatial, todo, (spec,), progress,
                              "sentinel batch map"):
            if res.status != "ok" and not spatial_state(by_name[res.name], spec):
                crashed.append({"bag": res.name, "error": res.error})
    doc = spatial_summary(jobs, spec)
    doc["failed"] = doc["failed"] + crashed
    return doc


def _run_tasks(
    client: Any,
    fn: Any,
    jobs: list[BagJob],
    extra: tuple[Any, ...],
    progress: bool,
    desc: str,
) -> Iterator[JobResult]:
    """Submit `fn(job, *extra)` for every job (in order: Dask's priority order) and yield
    the results as they complete, with one progress report for all of them."""
    from distributed import as_completed

    run_id = uuid.uuid4().hex[:8]
    by_key = {}
    futures = []
    for job in jobs:
        fut = client.submit(fn, job, *extra, key=f"{fn.__name__}-{job.name}-{run_id}",
                            pure=False)
        by_key[fut.key] = job
        futures.append(fut)
    bar = _Progress(len(jobs), progress, desc, rate=fn is run_job)
    try:
        for fut in as_completed(futures):
            job = by_key[fut.key]
            try:
                res = fut.result()
            except Exception as exc:  # a lost worker, a crash inside Dask
                res = _record_crash(job, exc) if fn is run_job else JobResult(
                    job.name, "failed", error=one_line(exc), kind=KIND_CRASH)
            fut.release()
            bar.update(res)
            yield res
    finally:
        bar.close()
        for fut in futures:  # interrupted: do not leave work queued on a shared scheduler
            fut.cancel()


def _record_crash(job: BagJob, exc: BaseException) -> JobResult:
    """A task that died with its worker (killed, out of memory) or failed inside Dask: the
    bag has no manifest, so a re-run retries it; say why here."""
    message = one_line(exc)
    with contextlib.suppress(OSError):
        Path(job.out_dir).mkdir(parents=True, exist_ok=True)
        write_json_atomic(Path(job.out_dir) / ERROR, {
            "format": FORMAT, "name": job.name, "source": job.source, "robot": job.robot,
            "error": message, "kind": KIND_CRASH, "input": {}, "config_hash": job.config_hash,
            "host": socket.gethostname(), "finished_at": time.time(),
        })
    return JobResult(job.name, "failed", error=message, kind=KIND_CRASH)
