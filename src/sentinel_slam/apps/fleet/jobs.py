"""One bag of a batch: decide whether it needs scoring, and score it (on a Dask worker).

Layout under the batch directory, per bag `DIR/bags/<name>/`:
- `adapted/`      the adapted bag (what `sentinel score IN --out adapted` writes)
- `scans.csv`     the per-scan CSV (what `sentinel score --csv` writes)
- `manifest.json` written last, atomically: the commit point of a scored bag
- `error.json`    instead of a manifest when the bag failed: one line saying why

A bag is *complete* when its manifest exists, was made with the same configuration hash
(parameters, storage, package version), from the same input path, whose fingerprint (relative
path, size and mtime of every file of the bag) is unchanged, and every output it lists exists
with the recorded size. Anything else is scored again, so deleting one output re-scores that bag
only, and a batch killed at any point loses at most the bags that were in flight.

A failure caused by the input (a `SentinelError`: truncated bag, missing topic...) is
deterministic: it is recorded and skipped on a re-run until the input or the configuration
changes (or `--retry-failed`). Any other failure (a crash, a lost worker) is retried on a re-run.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import socket
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ... import __version__
from ...atomic import remove_path, swap_into, temp_sibling
from ...errors import BagError, SentinelError
from ...params import Params, params_to_dict
from .stats import bag_stats_from_csv

__all__ = [
    "ADAPTED",
    "CSV",
    "ERROR",
    "MANIFEST",
    "BagJob",
    "JobResult",
    "config_hash",
    "fingerprint",
    "job_state",
    "one_line",
    "read_json",
    "run_job",
    "write_json_atomic",
]

ADAPTED = "adapted"
CSV = "scans.csv"
MANIFEST = "manifest.json"
ERROR = "error.json"
FORMAT = 2  # of manifests and statistics: a change re-scores old outputs
_MAX_ERROR_CHARS = 400

# Failure kinds recorded in error.json.
KIND_INPUT = "input"  # the bag itself is bad: skipped on re-run while it is unchanged
KIND_CRASH = "crash"  # anything else: retried on re-run


@dataclass(frozen=True)
class BagJob:
    """Everything a worker needs to score one bag (small: pickled to the worker)."""

    name: str
    source: str  # absolute path of the input bag (directory or file)
    out_dir: str  # absolute DIR/bags/<name>
    params: Params
    config_hash: str
    robot: str = "unknown"
    storage: str | None = None  # None: the input's storage
    adapted: bool = True  # False: CSV only (no adapted bag)
    lidar_only: bool = False
    score_options: dict[str, Any] = field(default_factory=dict)  # extra score_bag keywords


@dataclass
class JobResult:
    """What a worker reports back (small: just what the progress line and summary need)."""

    name: str
    status: str  # "ok" | "failed"
    scans: int = 0
    verdicts: int = 0
    seconds: float = 0.0  # wall time on the worker, scoring + bookkeeping
    score_seconds: float = 0.0  # wall time inside score_bag
    error: str = ""
    kind: str = ""


# --------------------------------------------------------------------------- identity


def config_hash(params: Params, storage: str | None, lidar_only: bool = False,
                extra: dict[str, Any] | None = None) -> str:
    """Hash of everything that changes a bag's outputs apart from the bag itself."""
    doc = {
        "params": params_to_dict(params),
        "storage": storage,
        "lidar_only": lidar_only,
        "extra": extra or {},
        "version": __version__,
        "format": FORMAT,
    }
    blob = json.dumps(doc, sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


def fingerprint(source: str | Path) -> dict[str, Any]:
    """Size and mtime of every file of a bag (a directory bag or a single file).

    Cheap (stat only), so thousands of bags are checked in a moment; a bag re-recorded or
    appended to gets a new fingerprint and is scored again.
    """
    src = Path(source)
    if not src.exists():
        raise BagError(f"bag not found: {src}")
    entries: list[tuple[str, int, int]] = []
    if src.is_dir():
        for dirpath, dirnames, filenames in os.walk(src):
            dirnames.sort()
            for f in sorted(filenames):
                p = Path(dirpath) / f
                st = p.stat()
                entries.append((p.relative_to(src).as_posix(), st.st_size, st.st_mtime_ns))
    else:
        st = src.stat()
        entries.append((src.name, st.st_size, st.st_mtime_ns))
    digest = hashlib.sha256(json.dumps(entries).encode()).hexdigest()[:16]
    return {
        "digest": digest,
        "files": len(entries),
        "size": sum(e[1] for e in entries),
        "mtime_ns": max((e[2] for e in entries), default=0),
    }


def _output_size(p: Path) -> dict[str, int]:
    if p.is_dir():
        files = [Path(d) / f for d, _, fs in os.walk(p) for f in fs]
        return {"size": sum(f.stat().st_size for f in files), "files": len(files)}
    return {"size": p.stat().st_size, "files": 1}


def read_json(path: Path) -> dict[str, Any] | None:
    """A JSON object from `path`, or None when it is missing or unreadable."""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return None
    return doc if isinstance(doc, dict) else None


def _jsonable(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None  # JSON has no NaN / inf
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    return x


def write_json_atomic(path: Path, doc: dict[str, Any]) -> None:
    """Write JSON to a temporary sibling and rename it into place (POSIX-atomic)."""
    tmp = temp_sibling(path)  # named after this process: a killed one's is swept later
    try:
        with open(tmp, "w", encoding="utf-8") as fh:
            json.dump(_jsonable(doc), fh, indent=1, sort_keys=True, allow_nan=False)
            fh.write("\n")
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def one_line(exc: BaseException) -> str:
    """An exception as one short line (what error.json and the summary show)."""
    text = " ".join(str(exc).split())
    if not isinstance(exc, SentinelError):
        text = f"{type(exc).__name__}: {text}" if text else type(exc).__name__
    text = text or type(exc).__name__
    return text if len(text) <= _MAX_ERROR_CHARS else text[: _MAX_ERROR_CHARS - 3] + "..."


# --------------------------------------------------------------------------- state


def _required_outputs(job: BagJob) -> tuple[str, ...]:
    return (ADAPTED, CSV) if job.adapted else (CSV,)


def job_state(job: BagJob, retry_failed: bool = False) -> str:
    """`complete`, `failed` (a recorded input failure, still valid) or `todo`."""
    out = Path(job.out_dir)
    try:
        fp = fingerprint(job.source)
    except (OSError, SentinelError):
        return "todo"  # vanished input: let the worker report it
    manifest = read_json(out / MANIFEST)
    if manifest is not None and _manifest_valid(job, manifest, fp):
        return "complete"
    if not retry_failed:
        err = read_json(out / ERROR)
        if (
            err is not None
            and err.get("kind") == KIND_INPUT
            and err.get("config_hash") == job.config_hash
            and err.get("source") == job.source
            and (err.get("input") or {}).get("digest") == fp["digest"]
        ):
            return "failed"
    return "todo"


def _manifest_valid(job: BagJob, manifest: dict[str, Any], fp: dict[str, Any]) -> bool:
    if manifest.get("format") != FORMAT or manifest.get("config_hash") != job.config_hash:
        return False
    if manifest.get("source") != job.source:  # another bag of the same name scored here
        return False
    if (manifest.get("input") or {}).get("digest") != fp["digest"]:
        return False
    outputs = manifest.get("outputs") or {}
    out = Path(job.out_dir)
    for name in _required_outputs(job):
        rec = outputs.get(name)
        p = out / name
        if not isinstance(rec, dict) or not p.exists():
            return False
        try:
            if _output_size(p) != {"size": rec.get("size"), "files": rec.get("files")}:
                return False
        except OSError:
            return False
    return True


# --------------------------------------------------------------------------- scoring


def load_scorer() -> Callable[..., Any]:
    """The offline scorer (`sentinel score`'s library function), imported on the worker; each
    job applies `sentinel score`'s kernel policy (:func:`..scoring.choose_kernels`) first."""
    from ..scoring import score_bag

    return score_bag


def _result_summary(result: Any) -> dict[str, Any]:
    """The scorer's own summary (`ScoreResult.as_dict()`), kept in the manifest."""
    as_dict = getattr(result, "as_dict", None)
    if as_dict is None:
        return {}
    d = dict(as_dict())
    for k in ("camera", "extrinsic"):  # bulky and not what a fleet summary reads
        d.pop(k, None)
    return d


def run_job(job: BagJob) -> JobResult:
    """Score one bag into `job.out_dir` and commit it with a manifest; never raises for a
    bad bag (the failure is written to error.json and returned)."""
    t0 = time.perf_counter()
    out = Path(job.out_dir)
    staging: Path | None = None
    fp: dict[str, Any] = {}
    try:
        out.mkdir(parents=True, exist_ok=True)
        # The old commit point goes first: from here until the new manifest, the bag is
        # incomplete whatever happens to this process.
        remove_path(out / MANIFEST)
        remove_path(out / ERROR)
        for stale in out.glob(".staging-*"):  # left by a killed worker (one job per bag runs)
            remove_path(stale)
        fp = fingerprint(job.source)
        staging = out / f".staging-{uuid.uuid4().hex[:12]}"
        staging.mkdir()
        csv_tmp = staging / CSV
        adapted_tmp = staging / ADAPTED if job.adapted else None
        kwargs: dict[str, Any] = dict(job.score_options)
        if job.storage is not None:
            kwargs["storage"] = job.storage
        if job.lidar_only:
            kwargs["lidar_only"] = True
        from ..scoring import choose_kernels  # the worker imports the scorer lazily

        choose_kernels(job.params, map_given=kwargs.get("map") is not None)
        t_score = time.perf_counter()
        result = load_scorer()(job.source, adapted_tmp, job.params, csv_path=csv_tmp,
                           progress=False, **kwargs)
        score_seconds = time.perf_counter() - t_score
        if fingerprint(job.source)["digest"] != fp["digest"]:
            raise SentinelError(f"bag changed while it was scored: {job.source}")
        if not csv_tmp.is_file():
            raise RuntimeError("the scorer wrote no CSV")
        stats = bag_stats_from_csv(csv_tmp)
        outputs = {}
        for name in _required_outputs(job):
            swap_into(staging / name, out / name)
            outputs[name] = _output_size(out / name)
        if not job.adapted:
            remove_path(out / ADAPTED)  # a stale bag from an earlier full run is not ours any more
        manifest = {
            "format": FORMAT,
            "name": job.name,
            "source": job.source,
            "robot": job.robot,
            "input": fp,
            "config_hash": job.config_hash,
            "profile": job.params.profile_label,
            "sentinel_version": __version__,
            "outputs": outputs,
            "stats": stats,
            "score": {**_result_summary(result), "csv": str(out / CSV),
                      "out": str(out / ADAPTED) if job.adapted else None},
            "score_seconds": score_seconds,
            "host": socket.gethostname(),
            "finished_at": time.time(),
        }
        write_json_atomic(out / MANIFEST, manifest)
        return JobResult(job.name, "ok", scans=stats["scans"], verdicts=stats["verdicts"],
                         seconds=time.perf_counter() - t0, score_seconds=score_seconds)
    except Exception as exc:  # a bad bag must not stop the batch
        kind = KIND_INPUT if isinstance(exc, SentinelError) else KIND_CRASH
        message = one_line(exc)
        for name in (ADAPTED, CSV):
            remove_path(out / name)
        with contextlib.suppress(OSError):
            write_json_atomic(out / ERROR, {
                "format": FORMAT,
                "name": job.name,
                "source": job.source,
                "robot": job.robot,
                "error": message,
                "kind": kind,
                "input": fp,
                "config_hash": job.config_hash,
                "host": socket.gethostname(),
                "finished_at": time.time(),
            })
        return JobResult(job.name, "failed", seconds=time.perf_counter() - t0,
                         error=message, kind=kind)
    finally:
        if staging is not None:
            remove_path(staging)
