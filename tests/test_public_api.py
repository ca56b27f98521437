"""The library surface: what `sentinel_slam` and `sentinel_slam.core` export, that importing the
package stays light, and that docs/api.md's examples run and give what the command line gives."""

from __future__ import annotations

import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import sentinel_slam
import sentinel_slam.core

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "api.md"

# What a user or a detector plugin needs of the core; growing this list is an API decision.
CORE_SURFACE = {
    "CameraEvent", "ClockEvent", "DepthEvent", "Detector", "DetectorResult", "Driver", "Engine",
    "EngineCounters", "Event", "MapEvent", "PoseEvent", "ScanContext", "ScanEvent",
    "TransformEvent", "VerdictTable", "build_detectors", "detector_columns", "detector_names",
    "register", "score_batch", "score_cross_modal", "score_geometric",
}


def test_every_exported_name_resolves():
    for name in sentinel_slam.__all__:
        assert getattr(sentinel_slam, name) is not None, name
    for name in sentinel_slam.core.__all__:
        assert getattr(sentinel_slam.core, name) is not None, name
    with pytest.raises(AttributeError):
        sentinel_slam.no_such_name  # noqa: B018


def test_the_top_level_names_are_the_librarys_own():
    from sentinel_slam.apps.scoring import ScoreResult, score_bag
    from sentinel_slam.core.engine import Engine

    assert sentinel_slam.score_bag is score_bag
    assert sentinel_slam.ScoreResult is ScoreResult
    assert sentinel_slam.Engine is Engine is sentinel_slam.core.Engine
    from sentinel_slam.ros.stream import Stream

    assert sentinel_slam.Stream is Stream
    assert {"score_bag", "Engine", "Params", "load_params", "Scan", "Verdict"} <= set(
        sentinel_slam.__all__)


def test_the_core_exports_only_its_surface():
    assert set(sentinel_slam.core.__all__) == CORE_SURFACE
    # the internals stay importable by their module path
    from sentinel_slam.core.cross_modal import CrossModalScorer  # noqa: F401
    from sentinel_slam.core.gate import Gate  # noqa: F401
    from sentinel_slam.core.watchdog import Watchdog  # noqa: F401


def test_importing_the_package_loads_nothing_heavy():
    code = textwrap.dedent("""
        import sys
        import sentinel_slam
        heavy = ("numpy", "numba", "rosbags", "yaml", "sentinel_slam.core", "sentinel_slam.apps")
        print(sorted(h for h in heavy if h in sys.modules))
        sentinel_slam.score_bag
        print("rosbags" in sys.modules, "numba" in sys.modules)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=120).stdout.strip().splitlines()
    assert out == ["[]", "True False"]


def _python_blocks() -> list[str]:
    return re.findall(r"(?ms)^```python\n(.*?)^```", PAGE.read_text(encoding="utf-8"))


def test_the_pages_examples_run_and_match_the_command_line(tmp_path, monkeypatch, capsys):
    from sentinel_slam.cli import main
    from sentinel_slam.sim import builtin_world, simulate_run, write_bag

    blocks = _python_blocks()
    assert len(blocks) == 3
    write_bag(simulate_run(builtin_world("arena", "glass").with_duration(3.0), seed=0),
              tmp_path / "run")
    monkeypatch.chdir(tmp_path)
    exec(compile(blocks[0], "docs/api.md", "exec"), {})
    printed = capsys.readouterr().out
    assert re.search(r"^\d+ scans, \d+% passed, mean R \d\.\d{3}$", printed, re.M), printed
    assert (tmp_path / "run_scored").is_dir()
    assert main(["score", "run", "--profile", "deployment", "--csv", "cli.csv", "--quiet"]) == 0
    assert (tmp_path / "run.csv").read_bytes() == (tmp_path / "cli.csv").read_bytes()

    exec(compile(blocks[1], "docs/api.md", "exec"), {})
    rows = capsys.readouterr().out.split("\n")
    assert rows[0].split() == ["0", "1.0", "pass"]  # a steady round room at 2 m: R_geo 1
    assert len([r for r in rows if r]) == 20

    exec(compile(blocks[2], "docs/api.md", "exec"), {})
    assert capsys.readouterr().out.split("\n") == rows  # the stream gives the engine's verdicts
