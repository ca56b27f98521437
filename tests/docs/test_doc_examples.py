"""Docs that run: every YAML block and every `sentinel ...` line of the README and docs/ is
executed on small inputs, unless the block is marked as illustrative right before it with an
HTML comment a reader sees in the source and a renderer hides::

    <!-- illustrative: needs a robot -->

A bash block may hold `sentinel` commands, comments and the venv activation the README's set-up
leaves (`. .venv/bin/activate`); anything else (ros2, colcon, export ...) needs the marker. The
README's first block is the set-up itself (what CI runs) and is not executed here.

"Small inputs": a few seconds of the simulated office (glass, mirror, foil, with /map and /tf)
and of the paper's arena, made once per session and linked into a fresh directory per page
under the names the pages use; commands that simulate (experiment, evaluate, simulate) get a
shorter run appended (a later option wins in argparse). Each page's commands run in order in
that directory, as a user pasting the block would run them, and must exit 0.
"""

from __future__ import annotations

import re
import shlex
import shutil
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
PAGES = sorted([ROOT / "README.md", *(ROOT / "docs").glob("*.md")])
FENCE = re.compile(r"(?ms)^```(\w*)\n(.*?)^```")
MARK = re.compile(r"<!--\s*illustrative:\s*(\S[^>]*?)\s*-->\s*$")
SHELL_STATE = (". .venv/bin/activate", "source .venv/bin/activate")
# Appended to commands that simulate: the same command on a short run.
SMALL = {
    "experiment": ["--trials", "1", "--conditions", "clean,glass", "--duration", "3",
                   "--corridor-trials", "1", "--jobs", "1"],
    "evaluate": ["--trials", "1", "--conditions", "glass", "--duration", "3", "--jobs", "1"],
    "simulate": ["--duration", "3"],
}


def _blocks(page: Path) -> list[tuple[int, str, str, str]]:
    """(line, language, body, illustrative reason or "") of every fenced block."""
    text = page.read_text(encoding="utf-8")
    out = []
    for m in FENCE.finditer(text):
        before = text[:m.start()].rstrip("\n").splitlines()
        mark = MARK.search(before[-1]) if before else None
        out.append((text[:m.start()].count("\n") + 1, m.group(1), m.group(2),
                    mark.group(1) if mark else ""))
    return out


def _commands(body: str) -> list[str]:
    """The shell lines of a block, continuation lines joined, comments and blanks dropped."""
    lines, cur = [], ""
    for raw in body.splitlines():
        cur += raw.rstrip()
        if cur.endswith("\\"):
            cur = cur[:-1] + " "
            continue
        s = cur.strip()
        cur = ""
        if s and not s.startswith("#"):
            lines.append(s)
    return lines


def _runnable(page: Path) -> tuple[list[str], list[str]]:
    """(sentinel command lines, YAML bodies) a page asks to be run; fails on a line the test
    cannot run in a block that is not marked illustrative."""
    cmds, yamls, bad = [], [], []
    for i, (line, lang, body, why) in enumerate(_blocks(page)):
        if why or (page.name == "README.md" and i == 0):
            continue
        if lang in ("yaml", "yml"):
            yamls.append(body)
        elif lang in ("bash", "sh", "shell", "console"):
            for cmd in _commands(body):
                if cmd.startswith(SHELL_STATE):
                    continue
                if cmd.startswith(("sentinel ", ".venv/bin/sentinel ")):
                    cmds.append(cmd)
                else:
                    bad.append(f"{page.name}:{line}: {cmd}")
        elif re.search(r"(?m)^\s*sentinel ", body):
            bad.append(f"{page.name}:{line}: a sentinel command in a '{lang}' block")
    assert not bad, ("lines the docs test cannot run; mark the block with "
                     "<!-- illustrative: why --> if it needs a robot:\n" + "\n".join(bad))
    return cmds, yamls


def test_every_illustrative_marker_says_why() -> None:
    for page in PAGES:
        for line, _lang, _body, why in _blocks(page):
            if why:
                assert len(why) > 5, f"{page.name}:{line}: say why the block does not run"


def test_readme_quick_starts_work_in_the_set_up_shell_state() -> None:
    """After the README's first command the shell has `.venv`, not an activated one: every
    block that calls a bare `sentinel` activates the venv first (or is illustrative)."""
    for i, (line, lang, body, why) in enumerate(_blocks(ROOT / "README.md")):
        if i == 0 or why or lang != "bash":
            continue
        cmds = _commands(body)
        first = next(c for c in cmds if "sentinel" in c)
        assert cmds[0].startswith(SHELL_STATE) or first.startswith(".venv/bin/sentinel"), \
            f"README.md:{line}: a bare sentinel before the venv is active"


# --------------------------------------------------------------------------- the inputs


@pytest.fixture(scope="session")
def inputs(tmp_path_factory) -> Path:
    """The files the pages name, made once: simulated bags, a map, a parameter file, a world,
    and a ROS 1 bag."""
    from sentinel_slam.cli import main
    from sentinel_slam.params import dump_params, get_profile
    from sentinel_slam.sim import builtin_world, simulate_run, write_bag

    base = tmp_path_factory.mktemp("doc_inputs")
    office = simulate_run(builtin_world("office").with_duration(3.0), trial=0, seed=1)
    write_bag(office, base / "run")
    for name, cond in (("run1", "glass"), ("run2", "clean")):
        write_bag(simulate_run(builtin_world("arena", cond).with_duration(3.0), seed=0),
                  base / name)
    shutil.copytree(base / "run", base / "my_run")
    shutil.copytree(base / "run", base / "my_run2")  # a later run of the same place
    (base / "run1.mcap").write_bytes(next((base / "run1").glob("*.mcap")).read_bytes())
    for d in ("recordings", "sim_runs"):
        (base / d).mkdir()
    shutil.copytree(base / "run", base / "recordings" / "office")
    shutil.copytree(base / "run1", base / "recordings" / "arena")
    shutil.copytree(base / "run1", base / "sim_runs" / "glass")
    shutil.copytree(base / "run2", base / "sim_runs" / "clean")
    assert main(["map", str(base / "run"), "--out", str(base / "mapdir"), "--quiet"]) == 0
    for f in (base / "mapdir").iterdir():
        if f.name.startswith("map."):
            shutil.copy(f, base / f.name)
    (base / "params.yaml").write_text(dump_params(get_profile("deployment")), encoding="utf-8")
    from sentinel_slam.sim import world as world_mod

    shutil.copy(Path(world_mod.__file__).parent / "worlds" / "arena.yaml", base / "my_arena.yaml")
    _ros1_bag(base / "old.bag")
    return base


def _ros1_bag(path: Path) -> None:
    """Two seconds of a square room's scans as a ROS 1 bag (what an old recording holds)."""
    import math

    import numpy as np
    from rosbags.rosbag1 import Writer as Writer1
    from rosbags.typesys import Stores, get_typestore

    from sentinel_slam.ros import messages as m
    from sentinel_slam.types import Scan

    ros1 = get_typestore(Stores.ROS1_NOETIC)
    n = 360
    theta = -math.pi + np.arange(n) * 2 * math.pi / n
    ranges = (2.0 / np.maximum(np.abs(np.cos(theta)), np.abs(np.sin(theta)))).astype(np.float32)
    with Writer1(path) as w:
        conn = w.add_connection("/scan", m.MSGTYPES["scan"], typestore=ros1)
        for i in range(20):
            stamp = 1_700_000_000_000_000_000 + i * 100_000_000
            scan = Scan(ranges=ranges, angle_min=-math.pi, angle_increment=2 * math.pi / n,
                        range_min=0.1, range_max=12.0, stamp_ns=stamp, scan_time=0.1,
                        frame="laser")
            w.write(conn, stamp, m.TYPESTORE.cdr_to_ros1(m.serialize(m.scan_to_msg(scan)),
                                                          m.MSGTYPES["scan"]))


def _page_id(p: Path) -> str:
    return str(p.relative_to(ROOT))


@pytest.mark.parametrize("page", PAGES, ids=_page_id)
def test_every_example_of_the_page_runs(page: Path, inputs: Path, tmp_path, monkeypatch,
                                        capsys) -> None:
    from sentinel_slam.cli import main
    from sentinel_slam.params import params_from_yaml

    cmds, yamls = _runnable(page)
    for body in yamls:
        doc = yaml.safe_load(body)
        assert isinstance(doc, dict), f"{page.name}: a YAML block that is not a mapping"
        assert "sentinel" in doc, f"{page.name}: a YAML block the test does not know how to check"
        params_from_yaml(body, origin=page.name)     # raises with the key on a bad example
    if not cmds:
        return
    for entry in inputs.iterdir():
        (tmp_path / entry.name).symlink_to(entry)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("HOME", str(tmp_path))
    for cmd in cmds:
        argv = shlex.split(cmd, comments=True)[1:]
        argv += SMALL.get(argv[0], [])
        code = main(argv)
        err = capsys.readouterr().err
        assert code == 0, f"{page.name}: `{cmd}` exited {code}: {err.strip()[-400:]}"
