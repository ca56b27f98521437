"""Missing extras: every command that needs one says so in one line (exit 2) before any work,
with the extra's import blocked in a subprocess (a meta-path blocker on PYTHONPATH)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from sentinel_slam import extras

from .conftest import make_bag_kind

BLOCKER = textwrap.dedent("""
    import os, sys

    _BLOCKED = tuple(m for m in os.environ.get("SENTINEL_TEST_BLOCK", "").split(",") if m)

    class _Block:
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in _BLOCKED:
                raise ModuleNotFoundError(f"No module named '{name}'", name=name)
            return None

    sys.meta_path.insert(0, _Block())
""")

# (case id, command line with {bag}/{out}, blocked module, extra, exit code when blocked)
CASES = [
    ("live", "live --loopback --duration 1", "cyclonedds", "live", 2),
    ("replay", "replay {bag} --loopback", "cyclonedds", "live", 2),
    ("evaluate", "evaluate --out {out} --trials 1", "small_gicp", "eval", 2),
    ("evaluate_evo", "evaluate --out {out} --trials 1", "evo", "eval", 2),
    ("experiment_evaluate", "experiment --evaluate --out {out} --trials 1", "small_gicp",
     "eval", 2),
    ("batch", "batch {bag} --out {out} --no-progress", "distributed", "fleet", 2),
    ("batch_dask", "batch {bag} --out {out} --no-progress", "dask", "fleet", 2),
]


@pytest.fixture(scope="module")
def blocker(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("blocker")
    (d / "sitecustomize.py").write_text(BLOCKER, encoding="utf-8")
    return d


def _run(blocker: Path, blocked: str, argv: list[str], cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(blocker), env.get("PYTHONPATH", "")]).rstrip(
        os.pathsep)
    env["SENTINEL_TEST_BLOCK"] = blocked
    return subprocess.run([sys.executable, "-m", "sentinel_slam", *argv], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=120, check=False)


def test_the_blocker_blocks(blocker, tmp_path):
    r = subprocess.run([sys.executable, "-c", "import cyclonedds"], capture_output=True,
                       text=True, check=False, timeout=60,
                       env={**os.environ, "PYTHONPATH": str(blocker),
                            "SENTINEL_TEST_BLOCK": "cyclonedds"})
    assert r.returncode != 0
    assert "No module named 'cyclonedds'" in r.stderr


@pytest.mark.parametrize(("case", "line", "blocked", "extra", "code"), CASES,
                         ids=[c[0] for c in CASES])
def test_missing_extra_is_one_line_before_any_work(blocker, tmp_path, case, line, blocked,
                                                   extra, code):
    bag = make_bag_kind(tmp_path, "dir")
    out = tmp_path / "out"
    argv = line.format(bag=bag, out=out).split()
    before = sorted(p.name for p in tmp_path.iterdir())
    r = _run(blocker, blocked, argv, tmp_path)
    assert r.returncode == code, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert f"sentinel {argv[0]} needs" in lines[0]
    assert f"pip install 'sentinel-slam[{extra}]'" in lines[0]
    assert "Traceback" not in r.stderr
    assert not out.exists()  # before output directories
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_write_dds_config_needs_no_cyclonedds(blocker, tmp_path):
    out = tmp_path / "cyclone.xml"
    r = _run(blocker, "cyclonedds", ["live", "--write-dds-config", str(out)], tmp_path)
    assert r.returncode == 0, r.stderr
    assert "<CycloneDDS" in out.read_text()


def test_every_command_with_an_extra_has_a_case():
    covered = {c[1].split()[0] for c in CASES}
    assert set(extras.NEEDS) <= covered
    for name in extras.NEEDS:
        assert {c[3] for c in CASES if c[1].split()[0] == name}, name
    # Every module of every extra is blocked by some case.
    blocked = {c[2] for c in CASES}
    for e in extras.EXTRAS.values():
        assert set(e.modules) <= blocked, e


def test_installed_extras_pass_the_check():
    # In the test environment every extra is installed: the check must not refuse.
    for e in extras.EXTRAS:
        extras.require("test", e)
