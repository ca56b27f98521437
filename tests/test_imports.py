"""Import hygiene of the package, read from the source (AST): no import cycles at all, and the
robot's command line never loading the paper reproduction (private names across modules:
tests/test_layout.py)."""

from __future__ import annotations

import ast
import subprocess
import sys
import textwrap
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"
PKG = SRC / "sentinel_slam"


def module_of(path: Path) -> str:
    parts = list(path.relative_to(SRC).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def package_of(path: Path) -> str:
    mod = module_of(path)
    return mod if path.name == "__init__.py" else mod.rpartition(".")[0]


def imports_of(source: str, package: str) -> list[tuple[str, str | None, int]]:
    """Every import in `source` (module level and inside functions), relative ones resolved
    against `package`: (module, imported name or None, line)."""
    found: list[tuple[str, str | None, int]] = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found += [(a.name, None, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            found += [(mod, a.name, node.lineno) for a in node.names]
    return found


SOURCES = sorted(PKG.rglob("*.py"))
MODULES = {module_of(p): p for p in SOURCES}


def import_graph() -> dict[str, set[str]]:
    graph: dict[str, set[str]] = {}
    for mod, path in MODULES.items():
        deps = set()
        for target, name, _ in imports_of(path.read_text(), package_of(path)):
            if name and f"{target}.{name}" in MODULES:
                deps.add(f"{target}.{name}")
            elif target in MODULES:
                deps.add(target)
        deps.discard(mod)
        graph[mod] = deps
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    for root, deps in graph.items():
        if root in index:
            continue
        work = [(root, iter(sorted(deps)))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            v, children = work[-1]
            w = next(children, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    x = stack.pop()
                    on_stack.discard(x)
                    comp.append(x)
                    if x == v:
                        break
                if len(comp) > 1:
                    found.append(sorted(comp))
    return found


def test_the_cycle_finder_finds_a_lazy_cycle():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert cycles(graph) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycles():
    # Every import counts, module-level, lazy (inside a function) and typing-only: a cycle
    # means two modules that should be one or a name in the wrong module (as the world file
    # parser and the path follower once were, the compiled kernels' warm-up and the scores it
    # warms, the value types and the detector protocol).
    graph = import_graph()
    assert {"sentinel_slam.sim.world", "sentinel_slam.types", "sentinel_slam.core.warmup",
            "sentinel_slam.core.detectors.base"} <= set(graph)
    assert cycles(graph) == []


def test_the_robot_command_line_loads_only_its_command():
    # `sentinel live` on a robot must not load the paper's experiment (its analysis and
    # plotting) only to list the experiment's conditions in a help text it never shows.
    code = textwrap.dedent("""
        import sys
        from sentinel_slam.cli import main
        for argv in (["live", "--help"], ["score", "--help"], ["batch", "--help"]):
            try:
                main(argv)
            except SystemExit:
                pass
        paper = ("paper", "experiment", "analysis", "evaluation", "profiles")
        print(sorted(m for m in sys.modules
                     if m.startswith("sentinel_slam.") and m.split(".")[1] in paper))
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=120).stdout
    assert out.strip().splitlines()[-1] == "[]"


def test_help_imports_nothing_heavy():
    # `sentinel --help` and `sentinel score --help` answer at once: no numpy, numba, rosbags
    # (the package's data types and the paper's experiment load on first use)
    code = textwrap.dedent("""
        import sys
        from sentinel_slam.cli import main
        for argv in (["--help"], ["score", "--help"]):
            try:
                main(argv)
            except SystemExit:
                pass
        heavy = ("numpy", "numba", "llvmlite", "rosbags", "matplotlib", "scipy")
        print(sorted({m.split(".")[0] for m in sys.modules} & set(heavy)))
        import sentinel_slam
        print(sentinel_slam.Scan.__name__, "numpy" in sys.modules)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=120).stdout.strip().splitlines()
    assert out[-2:] == ["[]", "Scan True"]

