"""One bag's job, in process with a stand-in scorer: outputs, manifest, completeness, failures."""

from __future__ import annotations

import json
import os
import pickle
import subprocess
import sys
from pathlib import Path

import pytest

from sentinel_slam.apps.fleet import jobs
from sentinel_slam.apps.fleet.jobs import (
    ADAPTED,
    CSV,
    ERROR,
    MANIFEST,
    BagJob,
    config_hash,
    job_state,
    run_job,
)
from sentinel_slam.errors import BagError
from sentinel_slam.params import Params, get_profile

from .conftest import csv_rows, write_csv, write_scan_bag


class FakeScorer:
    """Writes a 3-row CSV and a one-file 'bag'; records its calls; can be told to fail."""

    def __init__(self) -> None:
        self.calls: list[str] = []
        self.fail: BaseException | None = None

    def __call__(self, src, out, params, csv_path=None, progress=False, **kw):
        self.calls.append(str(src))
        if self.fail is not None:
            # Fail half-way: something is already written, as a real scorer would.
            Path(csv_path).write_text("partial")
            raise self.fail
        write_csv(Path(csv_path), csv_rows(["pass", "degraded", "pass"], [0.9, 0.5, 0.8]))
        if out is not None:
            Path(out).mkdir()
            (Path(out) / "x.mcap").write_bytes(b"m" * 100)


@pytest.fixture
def fake(monkeypatch):
    f = FakeScorer()
    monkeypatch.setattr(jobs, "load_scorer", lambda: f)
    return f


@pytest.fixture
def job(tmp_path):
    src = write_scan_bag(tmp_path / "in" / "run1", n=3)
    params = Params()
    return BagJob(name="run1", source=str(src), out_dir=str(tmp_path / "out" / "bags" / "run1"),
                  params=params, config_hash=config_hash(params, None))


def listing(d: Path) -> list[str]:
    return sorted(p.name for p in d.iterdir())


def test_scored_bag_is_complete_with_manifest_written_last(fake, job):
    assert job_state(job) == "todo"
    res = run_job(job)
    assert res.status == "ok", res.error
    assert (res.scans, res.verdicts) == (3, 3)
    out = Path(job.out_dir)
    assert listing(out) == [ADAPTED, MANIFEST, CSV]
    m = json.loads((out / MANIFEST).read_text())
    assert m["config_hash"] == job.config_hash
    assert m["stats"]["counts"] == {"pass": 2, "degraded": 1, "reject": 0}
    assert m["outputs"][CSV]["size"] == (out / CSV).stat().st_size
    # Manifest is the commit point: newer than every output it describes.
    assert (out / MANIFEST).stat().st_mtime_ns >= (out / CSV).stat().st_mtime_ns
    assert job_state(job) == "complete"


@pytest.mark.parametrize("what", ["csv", "adapted", "manifest", "touch-input", "params",
                                  "truncate-csv"])
def test_anything_missing_or_changed_makes_the_bag_todo(fake, job, what):
    run_job(job)
    out = Path(job.out_dir)
    if what == "csv":
        (out / CSV).unlink()
    elif what == "adapted":
        (out / ADAPTED / "x.mcap").unlink()
    elif what == "manifest":
        (out / MANIFEST).unlink()
    elif what == "touch-input":
        f = next(Path(job.source).glob("*.mcap"))
        st = f.stat()
        os.utime(f, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000_000))
    elif what == "params":
        p = Params().with_values({"gate.pass_above": 0.7})
        job = BagJob(**{**job.__dict__, "params": p, "config_hash": config_hash(p, None)})
    elif what == "truncate-csv":
        with open(out / CSV, "r+") as fh:
            fh.truncate(10)
    assert job_state(job) == "todo"


def test_csv_only_job_does_not_need_an_adapted_bag(fake, job):
    run_job(job)
    csv_only = BagJob(**{**job.__dict__, "adapted": False})
    assert job_state(csv_only) == "complete"  # a full run's outputs cover a CSV-only one
    run_job(csv_only)
    assert not (Path(job.out_dir) / ADAPTED).exists()
    assert fake.calls[-1] == job.source
    assert job_state(csv_only) == "complete"
    assert job_state(job) == "todo"  # ...but not the other way round


def test_input_failure_is_recorded_and_skipped_until_retried(fake, job):
    run_job(job)  # an earlier good run: its outputs must not survive a failed re-score
    fake.fail = BagError("cannot read bag run1: File end magic is invalid")
    (Path(job.out_dir) / MANIFEST).unlink()
    res = run_job(job)
    assert res.status == "failed"
    assert res.kind == "input"
    assert res.error == "cannot read bag run1: File end magic is invalid"
    out = Path(job.out_dir)
    assert listing(out) == [ERROR]  # no partial CSV, no stale bag, no staging directory
    err = json.loads((out / ERROR).read_text())
    assert err["error"] == res.error
    assert "\n" not in err["error"]
    assert job_state(job) == "failed"
    assert job_state(job, retry_failed=True) == "todo"


def test_crash_is_recorded_and_retried(fake, job):
    fake.fail = MemoryError("out of\nmemory")
    res = run_job(job)
    assert res.status == "failed"
    assert res.kind == "crash"
    assert res.error == "MemoryError: out of memory"
    assert job_state(job) == "todo"


def test_failed_bag_that_changes_is_retried(fake, job):
    fake.fail = BagError("bad")
    run_job(job)
    assert job_state(job) == "failed"
    f = next(Path(job.source).glob("*.mcap"))
    f.write_bytes(f.read_bytes() + b"\0")
    assert job_state(job) == "todo"


def test_stale_staging_from_a_killed_worker_is_cleaned(fake, job):
    out = Path(job.out_dir)
    (out / ".staging-deadbeef" / ADAPTED).mkdir(parents=True)
    run_job(job)
    assert not list(out.glob(".staging-*"))
    assert job_state(job) == "complete"


def test_vanished_input_is_an_input_failure(fake, job, tmp_path):
    gone = BagJob(**{**job.__dict__, "source": str(tmp_path / "nope")})
    res = run_job(gone)
    assert res.status == "failed"
    assert "nope" in res.error


def test_another_bag_with_the_same_name_is_scored_again(fake, job, tmp_path):
    run_job(job)
    twin = write_scan_bag(tmp_path / "other" / "run1", n=3)
    other = BagJob(**{**job.__dict__, "source": str(twin)})
    assert job_state(other) == "todo"


_WORKER = """
import pickle, sys
from sentinel_slam.apps.fleet.jobs import run_job
from sentinel_slam.core import kernels
res = run_job(pickle.load(open(sys.argv[1], "rb")))
print(res.status, kernels.backend(), "numba" in sys.modules)
"""


@pytest.mark.parametrize(("profile", "env", "expected"), [
    ("paper", None, ["ok", "numpy", "False"]),
    ("paper", "numba", ["ok", "numba", "True"]),
    ("deployment", None, ["ok", "numba", "True"]),
    ("deployment", "numpy", ["ok", "numpy", "False"]),
])
def test_batch_worker_follows_the_score_kernel_policy(job, tmp_path, profile, env, expected):
    """A batch worker picks its kernels as `sentinel score` does: the numpy path (numba not
    even imported) when only the whole-scan scores run (the paper profile), the compiled path
    when the map-less detectors run (the deployment profile); SENTINEL_KERNELS overrides both."""
    if "numba" in expected:
        pytest.importorskip("numba")
    params = get_profile(profile)
    job = BagJob(**{**job.__dict__, "params": params, "config_hash": config_hash(params, None)})
    (tmp_path / "job.pkl").write_bytes(pickle.dumps(job))
    environ = {k: v for k, v in os.environ.items() if k != "SENTINEL_KERNELS"}
    if env is not None:
        environ["SENTINEL_KERNELS"] = env
    out = subprocess.run([sys.executable, "-c", _WORKER, str(tmp_path / "job.pkl")],
                         capture_output=True, text=True, check=True, env=environ)
    assert out.stdout.split() == expected
