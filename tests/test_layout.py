"""The folders show the architecture, and the dependencies between them point one way.

core (the engine) <- ros (bag and message I/O) <- transport (DDS) <- apps (what the commands run)
<- commands; sim (the simulator) beside them; paper (the paper reproduction) is a client nobody
on the robot's paths imports. Read from the source (AST, lazy imports inside functions
included) and checked once at run time in a fresh interpreter.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from test_imports import SRC, imports_of, module_of, package_of

PKG = SRC / "sentinel_slam"
# commands that run the paper's reproduction; every other command is a robot's
PAPER_COMMANDS = {"experiment", "evaluate", "report"}


def sources(*parts: str) -> list[Path]:
    return sorted(PKG.joinpath(*parts).rglob("*.py"))


def imported(path: Path) -> list[tuple[str, int]]:
    """Full dotted names a file imports (a module, or module.name for `from m import name`)."""
    return [(f"{mod}.{name}" if name else mod, line)
            for mod, name, line in imports_of(path.read_text(), package_of(path))]


def offenders(paths: list[Path], forbidden: tuple[str, ...]) -> list[str]:
    hits = []
    for path in paths:
        for name, line in imported(path):
            if any(name == f or name.startswith(f + ".") for f in forbidden):
                hits.append(f"{path.relative_to(SRC)}:{line} imports {name}")
    return hits


def robot_sources() -> list[Path]:
    """Every source file except the paper subpackage and the commands that run it."""
    return [p for p in sorted(PKG.rglob("*.py"))
            if p.relative_to(PKG).parts[0] != "paper"
            and not (p.parent.name == "commands" and p.stem in PAPER_COMMANDS)]


@pytest.mark.parametrize("folder", ["core", "ros", "transport", "apps", "sim", "paper",
                                    "commands"])
def test_each_part_has_its_folder(folder):
    assert (PKG / folder / "__init__.py").is_file()
    assert sources(folder)


def test_the_checks_see_a_relative_paper_import():
    # the same resolution as the checks below, on a file that does import the paper
    fake = PKG / "apps" / "fake.py"
    rel = [(f"{m}.{n}" if n else m) for m, n, _ in
           imports_of("from ..paper import experiment\n", package_of(fake))]
    assert rel == ["sentinel_slam.paper.experiment"]
    assert module_of(PKG / "apps" / "live.py") == "sentinel_slam.apps.live"


def test_the_robots_paths_never_import_the_paper():
    robot = robot_sources()
    names = {p.relative_to(PKG).as_posix() for p in robot}
    assert {"apps/live.py", "apps/scoring.py", "commands/score.py", "core/engine.py"} <= names
    assert offenders(robot, ("sentinel_slam.paper",)) == []


def test_the_simulator_never_imports_the_paper():
    # the simulator sits below the paper's reproduction: the analysis may use the simulated
    # localisation (reference map, pose estimate), never the other way round
    sim = sources("sim")
    assert PKG / "sim" / "localisation.py" in sim
    assert offenders(sim, ("sentinel_slam.paper", "sentinel_slam.commands",
                           "sentinel_slam.apps")) == []


def test_the_engine_imports_no_io_ros_dds_or_plotting():
    io = ("rosbags", "mcap", "mcap_ros2", "cyclonedds", "rclpy", "matplotlib", "yaml", "dask",
          "tqdm", "sentinel_slam.ros", "sentinel_slam.transport", "sentinel_slam.apps",
          "sentinel_slam.sim", "sentinel_slam.paper", "sentinel_slam.commands",
          "sentinel_slam.atomic", "sentinel_slam.records", "sentinel_slam.outpaths",
          "sentinel_slam.presets", "sentinel_slam.cli")
    assert offenders(sources("core"), io) == []


def test_io_and_transport_do_not_reach_up_into_the_applications():
    up = ("sentinel_slam.apps", "sentinel_slam.commands", "sentinel_slam.paper",
          "sentinel_slam.sim")
    assert offenders(sources("ros"), (*up, "sentinel_slam.transport")) == []
    assert offenders(sources("transport"), up) == []


def test_importing_the_robots_applications_loads_no_paper_module():
    code = textwrap.dedent("""
        import sys
        import sentinel_slam.apps.calibrate
        import sentinel_slam.apps.fleet.run
        import sentinel_slam.apps.live
        import sentinel_slam.apps.mapping
        import sentinel_slam.apps.replay
        import sentinel_slam.apps.scoring
        import sentinel_slam.core
        from sentinel_slam.cli import main
        for argv in (["live", "--help"], ["score", "--help"], ["replay", "--help"],
                     ["batch", "--help"], ["calibrate", "--help"], ["map", "--help"]):
            try:
                main(argv)
            except SystemExit:
                pass
        print(sorted(m for m in sys.modules
                     if m.startswith(("sentinel_slam.paper", "matplotlib"))))
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=120).stdout
    assert out.strip().splitlines()[-1] == "[]"


def test_the_public_entry_points_stay():
    code = ("from sentinel_slam import Params; from sentinel_slam.core import Engine; "
            "from sentinel_slam.sim import builtin_world; print('ok')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=120).stdout
    assert out.strip() == "ok"
