"""The folders show the architecture, and the dependencies between them point one way.

core (the engine) <- ros (bag and message I/O) <- transport (DDS) <- apps (what the commands run)
<- commands; sim (the simulator) beside them; paper (the paper reproduction) is a client nobody
on the robot's paths imports. Read from the source (AST, lazy imports inside functions
included) and checked once at run time in a fresh interpreter.
"""

from __future__ import annotations

import ast
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from test_imports import SRC, imports_of, module_of, package_of

PKG = SRC / "sentinel_slam"
ROOT = SRC.parent
TESTS = ROOT / "tests"
BENCHMARKS = ROOT / "benchmarks"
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


def test_production_never_imports_the_simulator():
    # The simulator is a source of test data: the robot's paths, the fleet's spatial map and
    # `sentinel report` read a world file's floor plan through sentinel_slam.site. Only the
    # simulator itself, the paper's reproduction and `sentinel simulate` import it.
    production = [p for p in sorted(PKG.rglob("*.py"))
                  if p.relative_to(PKG).parts[0] not in ("sim", "paper")
                  and not (p.parent.name == "commands" and p.stem == "simulate")]
    names = {p.relative_to(PKG).as_posix() for p in production}
    assert {"apps/fleet/spatial.py", "commands/report.py", "site.py", "ros/bag.py",
            "transport/dds.py", "cli.py"} <= names
    assert offenders(production, ("sentinel_slam.sim",)) == []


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


# ------------------------------------------------------------------ private names across modules


def dotted_module(path: Path) -> str:
    """The module a file is, by its place: `sentinel_slam.x.y` under src, `tests.x.y` for a test
    (or a test helper such as a conftest), `benchmarks.x` for a benchmark script."""
    root = SRC if path.is_relative_to(SRC) else ROOT
    parts = list(path.relative_to(root).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def checked_files() -> list[Path]:
    return [*sorted(PKG.rglob("*.py")), *sorted(TESTS.rglob("*.py")),
            *sorted(BENCHMARKS.rglob("*.py"))]


OWN = ("sentinel_slam", "tests", "benchmarks")
KNOWN_MODULES = {dotted_module(p) for p in checked_files()}


def _is_private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def _dotted(node: ast.expr) -> str | None:
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        base = _dotted(node.value)
        return None if base is None else f"{base}.{node.attr}"
    return None


def private_uses(source: str, module: str, is_package: bool = False) -> list[str]:
    """Private names of another of the project's modules that `source` (the module `module`)
    reaches: `from m import _x`, `m._x` on an imported module, `setattr(m, "_x", ...)`
    (monkeypatch included) and `monkeypatch.setattr("pkg.m._x", ...)`; (target, line) as text."""
    package = module if is_package else module.rpartition(".")[0]
    found: list[str] = []
    aliases: dict[str, str] = {}  # local name -> the project module it is bound to
    tree = ast.parse(source)
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith(OWN):
                    local = a.asname or a.name.split(".")[0]
                    aliases[local] = a.name if a.asname else local
        elif isinstance(node, ast.ImportFrom):
            mod = imports_of(ast.unparse(node), package)[0][0]
            if not mod.startswith(OWN):
                continue
            for a in node.names:
                if _is_private(a.name) and mod != module:
                    found.append(f"{mod}.{a.name} (line {node.lineno})")
                elif f"{mod}.{a.name}" in KNOWN_MODULES:
                    aliases[a.asname or a.name] = f"{mod}.{a.name}"

    def module_named(expr: ast.expr) -> str | None:
        dotted = _dotted(expr)
        if dotted is None:
            return None
        head, _, rest = dotted.partition(".")
        if head not in aliases:
            return None
        full = aliases[head] + ("." + rest if rest else "")
        return full if full in KNOWN_MODULES and full != module else None

    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and _is_private(node.attr):
            target = module_named(node.value)
            if target:
                found.append(f"{target}.{node.attr} (line {node.lineno})")
        elif (isinstance(node, ast.Call)
              and _dotted(node.func) in ("setattr", "monkeypatch.setattr")):
            args = node.args
            if (len(args) >= 2 and isinstance(args[1], ast.Constant)
                    and isinstance(args[1].value, str) and _is_private(args[1].value)):
                target = module_named(args[0])
                if target:
                    found.append(f"{target}.{args[1].value} (line {node.lineno})")
            elif args and isinstance(args[0], ast.Constant) and isinstance(args[0].value, str):
                parts = args[0].value.split(".")
                if parts[0] in OWN and any(_is_private(x) for x in parts):
                    found.append(f"{args[0].value} (line {node.lineno})")
    return sorted(set(found), key=lambda x: int(x.rsplit("line ", 1)[1].rstrip(")")))


def test_the_private_name_check_catches_each_form():
    src = textwrap.dedent("""
        from .live import _index, positive
        from ..errors import InputError
        from sentinel_slam.ros import messages as m
        import sentinel_slam.apps.scoring as sc
        from sentinel_slam.apps.fleet import cluster

        def test(monkeypatch, obj):
            m._header(0, "")
            sc.float32_cdr(1.0)
            monkeypatch.setattr(cluster, "_CONNECT_TIMEOUT_S", 1.0)
            monkeypatch.setattr("sentinel_slam.ros.bag._fast_mcap_writer", None)
            obj._private  # an object's own attribute is not a module's name
            m.__name__
    """)
    assert private_uses(src, "sentinel_slam.commands.fake") == [
        "sentinel_slam.commands.live._index (line 2)",
        "sentinel_slam.ros.messages._header (line 9)",
        "sentinel_slam.apps.fleet.cluster._CONNECT_TIMEOUT_S (line 11)",
        "sentinel_slam.ros.bag._fast_mcap_writer (line 12)",
    ]
    # a test helper module's private name, from a test beside it
    assert private_uses("from .conftest import _numba_missing\n", "tests.core.test_kernels") == [
        "tests.core.conftest._numba_missing (line 1)"]
    # a module using its own private names is fine
    assert private_uses("def _a():\n    pass\n_a()\n", "sentinel_slam.core.gate") == []


def test_no_private_names_used_across_modules_in_src_tests_or_benchmarks():
    files = checked_files()
    assert len(files) > 200
    assert "tests.core.conftest" in KNOWN_MODULES
    assert "sentinel_slam.ros.bag" in KNOWN_MODULES
    offenders = []
    for path in files:
        mod = dotted_module(path)
        offenders += [f"{path.relative_to(ROOT)}: {o}"
                      for o in private_uses(path.read_text(), mod, path.name == "__init__.py")]
    assert offenders == []
