"""SIGTERM and SIGHUP (what `timeout`, systemd, a CI cancel and a closed terminal send) end every
writing command as Ctrl-C does: exit 128 + the signal, no temporary left anywhere under the
output's directory, and an earlier output (replaced with --force) byte for byte as it was.

Each command runs as a real `sentinel` process on one short simulated bag (made once) and is
signalled while it works: when its temporary output has appeared, or, for the commands that
write only at the end, once it holds the input bag open. Both signals go to two processes
started together, so a command costs one start-up.

A process killed outright (SIGKILL) leaves its temporaries; the next run into the same place
removes them (they are named after their process), and leaves a live writer's alone."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from sentinel_slam.atomic import atomic_file, sweep_stale, temp_sibling

from .conftest import snapshot

pytestmark = pytest.mark.slow

SIGNALS = (signal.SIGTERM, signal.SIGHUP)
_TIMEOUT_S = 60.0
# temporaries and staging as the writers name them (atomic.temp_sibling, the batch's staging)
_LEFTOVER = ("*.sentinel-*.tmp", "*.sentinel-*.old", ".staging-*")


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """20 s of the arena with the depth camera: long enough that each command is still at
    work when it is signalled (score about 5 s, map about 1 s after opening it)."""
    path = tmp_path_factory.mktemp("signals") / "arena"
    subprocess.run([*_SENTINEL, "simulate", "--out", str(path), "--duration", "20", "--quiet"],
                   check=True, capture_output=True, timeout=_TIMEOUT_S)
    return path


_SENTINEL = [sys.executable, "-m", "sentinel_slam"]


def _leftovers(root: Path) -> list[Path]:
    return sorted(p for pattern in _LEFTOVER for p in root.rglob(pattern))


def _holds_open(pid: int, path: Path) -> bool:
    """True when process `pid` has a file under `path` open (Linux /proc)."""
    fd_dir = Path(f"/proc/{pid}/fd")
    try:
        links = [os.readlink(fd_dir / fd) for fd in os.listdir(fd_dir)]
    except OSError:
        return False
    return any(link.startswith(str(path)) for link in links)


def _temp_beside(out: Path) -> Callable[[int], bool]:
    return lambda pid: any(out.parent.glob(f".{out.name}.sentinel-*.tmp"))


def _reading(bag_dir: Path) -> Callable[[int], bool]:
    return lambda pid: _holds_open(pid, bag_dir)


def _staging(out: Path) -> Callable[[int], bool]:
    return lambda pid: any(out.glob("bags/*/.staging-*"))


def _earlier_output(out: Path, kind: str) -> dict[str, str]:
    """An existing output the forced run would replace; returns its snapshot."""
    if kind == "dir":
        out.mkdir()
        (out / "earlier.txt").write_text("an earlier run's output\n")
    elif kind == "file":
        out.write_text("an earlier run's output\n")
    return snapshot(out) if kind else {}


# command -> (argument list from (bag, out), what the earlier output is, when it is at work)
COMMANDS: dict[str, tuple[Callable[[Path, Path], list[str]], str,
                          Callable[[Path, Path], Callable[[int], bool]]]] = {
    "score": (lambda bag, out: ["score", str(bag), "--out", str(out), "--force"], "dir",
              lambda bag, out: _temp_beside(out)),
    "simulate": (lambda bag, out: ["simulate", "--out", str(out), "--duration", "60",
                                   "--quiet", "--force"], "dir",
                 lambda bag, out: _temp_beside(out)),
    "map": (lambda bag, out: ["map", str(bag), "--out", str(out), "--force"], "dir",
            lambda bag, out: _reading(bag)),
    "calibrate": (lambda bag, out: ["calibrate", str(bag), "--out", str(out), "--force",
                                    "--no-progress"], "file",
                  lambda bag, out: _reading(bag)),
    "experiment": (lambda bag, out: ["experiment", "--out", str(out), "--trials", "1",
                                     "--conditions", "clean,glass", "--duration", "20",
                                     "--corridor-trials", "0", "--jobs", "1",
                                     "--compare-profiles", "none", "--no-detection",
                                     "--no-sensitivity", "--quiet", "--force"], "dir",
                   lambda bag, out: _temp_beside(out)),
    # resumable, no --force: what it keeps is the bags it finished, none here
    "batch": (lambda bag, out: ["batch", str(bag), "--out", str(out), "--workers", "1",
                                "--no-progress"], "",
              lambda bag, out: _staging(out)),
}


def _wait_until(proc: subprocess.Popen, ready: Callable[[int], bool]) -> None:
    deadline = time.monotonic() + _TIMEOUT_S
    while not ready(proc.pid):
        if proc.poll() is not None:
            pytest.fail(f"finished (exit {proc.returncode}) before it could be signalled: "
                        f"{proc.stderr.read() if proc.stderr else ''}")
        if time.monotonic() > deadline:
            proc.kill()
            pytest.fail("never started its work")
        time.sleep(0.02)


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_signal_ends_command_cleanly(command: str, bag: Path, tmp_path: Path) -> None:
    args, earlier_kind, at_work = COMMANDS[command]
    runs = []
    for sig in SIGNALS:
        place = tmp_path / sig.name
        place.mkdir()
        out = place / ("learned.yaml" if earlier_kind == "file" else "out")
        before = _earlier_output(out, earlier_kind)
        proc = subprocess.Popen([*_SENTINEL, *args(bag, out)], cwd=place,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        runs.append((sig, place, out, before, proc))
    for sig, _place, out, _before, proc in runs:
        _wait_until(proc, at_work(bag, out))
        proc.send_signal(sig)
    for sig, place, out, before, proc in runs:
        _, err = proc.communicate(timeout=_TIMEOUT_S)
        assert proc.returncode == 128 + sig, (sig.name, proc.returncode, err)
        assert "Traceback" not in err, err
        assert f"interrupted ({sig.name})" in err
        assert _leftovers(place) == [], sig.name
        if before:
            assert snapshot(out) == before, f"{sig.name} changed the earlier output"
        if command == "batch":
            assert not (out / ".sentinel-batch.lock").exists()


def test_sigkill_leftovers_removed_by_next_run(bag: Path, tmp_path: Path) -> None:
    """SIGKILL cannot be handled: the temporary stays; the next run into the same place (here
    a finished one) removes it, and the earlier output is replaced only by a whole one."""
    out = tmp_path / "out"
    before = _earlier_output(out, "dir")
    argv = [*_SENTINEL, "score", str(bag), "--out", str(out), "--force", "--lidar-only"]
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    _wait_until(proc, _temp_beside(out))
    proc.kill()
    proc.wait(timeout=_TIMEOUT_S)
    stale = _leftovers(tmp_path)
    assert stale, "a killed run leaves its temporary (else this test shows nothing)"
    assert snapshot(out) == before
    subprocess.run(argv, check=True, capture_output=True, timeout=_TIMEOUT_S)
    assert _leftovers(tmp_path) == []
    assert (out / "metadata.yaml").is_file()


def test_sweep_keeps_live_writers_and_other_outputs(tmp_path: Path) -> None:
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)
    dead_pid = int(dead.stdout)
    mine = temp_sibling(tmp_path / "a.yaml")
    mine.write_text("being written")
    killed = tmp_path / f".a.yaml.sentinel-{dead_pid}-0123abcd.tmp"
    killed.mkdir()
    killed_old = tmp_path / f".a.yaml.sentinel-{dead_pid}-89abcdef.old"
    killed_old.write_text("")
    other = tmp_path / f".b.yaml.sentinel-{dead_pid}-0123abcd.tmp"
    other.write_text("")
    unrelated = tmp_path / ".a.yaml.tmp"
    unrelated.write_text("")
    assert sorted(sweep_stale(tmp_path, "a.yaml")) == sorted([killed, killed_old])
    assert mine.exists()
    assert other.exists()
    assert unrelated.exists()
    with atomic_file(tmp_path / "b.yaml") as fh:  # a write of b.yaml sweeps b.yaml's
        fh.write("x")
    assert not other.exists()
    assert mine.exists()
