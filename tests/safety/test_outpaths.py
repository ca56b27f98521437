"""The output-path guard: every writing command x every way an output can collide with an input
(is it, lies inside it, is its data file, contains it; through a symlink or a relative path) x
every bag kind (bag directory, bare .mcap, bare .db3), with and without --force. Each case must
exit 2 with one line naming both paths, write nothing, and leave the inputs byte for byte."""

from __future__ import annotations

import argparse
import os
import shlex
import shutil
from pathlib import Path

import pytest

from sentinel_slam import outpaths
from sentinel_slam.cli import COMMANDS, build_parser
from sentinel_slam.params import dump_params, get_profile

from .conftest import BAG_KINDS, make_bag_kind, snapshot


def _subparsers() -> dict[str, argparse.ArgumentParser]:
    # each command's whole parser, as the CLI builds it for that command (a bare parser lists
    # some commands by their help line only)
    out: dict[str, argparse.ArgumentParser] = {}
    for name in COMMANDS:
        for action in build_parser(only=name)._actions:
            if isinstance(action, argparse._SubParsersAction):
                out.update(action.choices)
    return out


AVAILABLE = _subparsers()
# The registered writers this checkout has (a command registered ahead of its module is skipped).
WRITING = sorted(c for c in outpaths.WRITERS if c in AVAILABLE)
BAG_WRITERS = [c for c in WRITING if "{bag}" in outpaths.WRITERS[c].example]
FILE_WRITERS = [c for c in WRITING if "{file}" in outpaths.WRITERS[c].example]
# Commands whose --params FILE could be overwritten by their own output.
PARAM_WRITERS = [c for c in WRITING if "params" in outpaths.WRITERS[c].inputs]

# How the output relates to the input, per input kind: name -> output path from (input, tmp).
BAG_DIR_RELATIONS = {
    "same": lambda bag, tmp: bag,
    "inside": lambda bag, tmp: bag / "new_output",
    "data_file": lambda bag, tmp: next(bag.glob("*.mcap")),
    "metadata": lambda bag, tmp: bag / "metadata.yaml",
    "parent": lambda bag, tmp: bag.parent,
    "symlink": lambda bag, tmp: _link(tmp / "link_to_input", bag),
    "relative": lambda bag, tmp: Path(os.path.relpath(bag)),
    "relative_parent": lambda bag, tmp: Path(os.path.relpath(bag.parent)),
    "symlinked_parent": lambda bag, tmp: _link(tmp / "elsewhere", bag.parent) / bag.name,
}
FILE_RELATIONS = {
    "same": lambda f, tmp: f,
    "parent": lambda f, tmp: f.parent,
    "symlink": lambda f, tmp: _link(tmp / "link_to_input", f),
    "relative": lambda f, tmp: Path(os.path.relpath(f)),
    "dot_dot": lambda f, tmp: f.parent / "sub" / ".." / f.name,
}


def _link(link: Path, target: Path) -> Path:
    link.parent.mkdir(parents=True, exist_ok=True)
    link.symlink_to(target, target_is_directory=target.is_dir())
    return link


def _has_force(command: str) -> bool:
    return any(a.dest == "force" for a in AVAILABLE[command]._actions)


def _forces(command: str) -> tuple[bool, ...]:
    # A command without --force (batch: its output directory is resumable) runs once.
    return (False, True) if _has_force(command) else (False,)


def _bag_cases():
    for command in BAG_WRITERS:
        for kind in BAG_KINDS:
            relations = BAG_DIR_RELATIONS if kind == "dir" else FILE_RELATIONS
            for rel in relations:
                for force in _forces(command):
                    yield command, kind, rel, force


def _argv(command: str, **paths: Path) -> list[str]:
    text = outpaths.WRITERS[command].example
    for key, value in paths.items():
        text = text.replace("{" + key + "}", shlex.quote(str(value)))
    return shlex.split(text)


def _params_file(path: Path) -> Path:
    path.write_text(dump_params(get_profile("paper")), encoding="utf-8")
    return path


def _check_refused(cli, argv, force, out, inp, root):
    before = snapshot(root)
    code, _stdout, err = cli(*argv, *(["--force"] if force else []))
    assert code == 2, (argv, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert str(out) in lines[0]
    assert str(inp.resolve()) in lines[0]
    assert "refused" in lines[0]
    assert snapshot(root) == before  # inputs byte for byte, nothing written beside them


@pytest.mark.parametrize(("command", "kind", "relation", "force"), list(_bag_cases()))
def test_bag_commands_refuse_outputs_over_inputs(tmp_path, monkeypatch, cli, command, kind,
                                                 relation, force):
    monkeypatch.chdir(tmp_path)
    root = tmp_path / "data"
    root.mkdir()
    bag = make_bag_kind(root, kind)
    relations = BAG_DIR_RELATIONS if kind == "dir" else FILE_RELATIONS
    out = relations[relation](bag, tmp_path)
    _check_refused(cli, _argv(command, bag=bag, out=out), force, out, bag, tmp_path)


@pytest.mark.parametrize(("command", "relation", "force"),
                         [(c, r, f) for c in FILE_WRITERS for r in FILE_RELATIONS
                          for f in _forces(c)])
def test_file_commands_refuse_outputs_over_inputs(tmp_path, monkeypatch, cli, command, relation,
                                                  force):
    monkeypatch.chdir(tmp_path)
    root = tmp_path / "data"
    root.mkdir()
    inp = _params_file(root / "input.yaml")
    out = FILE_RELATIONS[relation](inp, tmp_path)
    _check_refused(cli, _argv(command, file=inp, out=out), force, out, inp, tmp_path)


@pytest.mark.parametrize("command", [c for c in PARAM_WRITERS if c in BAG_WRITERS])
@pytest.mark.parametrize("relation", ["same", "parent"])
def test_parameter_file_input_is_protected_too(tmp_path, monkeypatch, cli, command, relation):
    monkeypatch.chdir(tmp_path)
    elsewhere = tmp_path / "bags"
    elsewhere.mkdir()
    bag = make_bag_kind(elsewhere, "dir")
    conf = tmp_path / "conf"
    conf.mkdir()
    params = _params_file(conf / "base.yaml")
    out = params if relation == "same" else conf
    argv = [*_argv(command, bag=bag, out=out), "--params", str(params)]
    _check_refused(cli, argv, _has_force(command), out, params, tmp_path)


@pytest.mark.parametrize("relation", ["search_dir", "bag_in_search_dir", "inside_bag_in_dir",
                                      "bare_bag_in_dir", "parent_of_search_dir", "glob_root"])
def test_batch_search_directory(tmp_path, monkeypatch, cli, relation):
    monkeypatch.chdir(tmp_path)
    fleet = tmp_path / "fleet"
    fleet.mkdir()
    one = make_bag_kind(fleet, "dir", name="one_bag")
    bare = make_bag_kind(fleet, "mcap", name="two")
    spec, out, named = {
        "search_dir": (fleet, fleet, fleet),
        "bag_in_search_dir": (fleet, fleet / "one_bag", one),
        "inside_bag_in_dir": (fleet, fleet / "one_bag" / "results", one),
        "bare_bag_in_dir": (fleet, bare, bare),
        "parent_of_search_dir": (fleet, tmp_path, fleet),
        "glob_root": (f"{fleet}/**/*.mcap", fleet, fleet),
    }[relation]
    _check_refused(cli, ["batch", str(spec), "--out", str(out), "--no-progress"], False, out,
                   named, tmp_path)


def test_batch_output_inside_a_search_directory_is_allowed(tmp_path):
    fleet = tmp_path / "fleet"
    fleet.mkdir()
    make_bag_kind(fleet, "dir", name="one_bag")
    args = build_parser(only="batch").parse_args(["batch", str(fleet), "--out",
                                                  str(fleet / "results")])
    outpaths.check_args("batch", args)  # the search skips it: not an input


@pytest.mark.parametrize("command", BAG_WRITERS)
@pytest.mark.parametrize("kind", BAG_KINDS)
def test_an_output_beside_the_input_passes_the_guard(tmp_path, command, kind):
    # The guard refuses collisions only: a sibling path is fine.
    bag = make_bag_kind(tmp_path, kind)
    argv = _argv(command, bag=bag, out=tmp_path / "fresh_output")
    args = build_parser(only=command).parse_args(argv)
    outpaths.check_args(command, args)


def test_input_given_as_the_data_file_of_a_bag_directory_protects_the_directory(tmp_path, cli):
    bag = make_bag_kind(tmp_path, "dir")
    data = next(bag.glob("*.mcap"))
    out = bag / "metadata.yaml"
    _check_refused(cli, ["score", str(data), "--out", str(out), "--force"], True, out, bag,
                   tmp_path)


def test_score_csv_over_the_input_is_refused(tmp_path, cli):
    bag = make_bag_kind(tmp_path, "mcap")
    _check_refused(cli, ["score", str(bag), "--csv", str(bag), "--force"], True, bag, bag,
                   tmp_path)


def test_the_library_entry_points_guard_too(tmp_path):
    from sentinel_slam.apps.fleet.run import run_batch
    from sentinel_slam.apps.scoring import score_bag

    bag = make_bag_kind(tmp_path, "dir")
    before = snapshot(tmp_path)
    with pytest.raises(outpaths.OutputPathError, match="contains"):
        score_bag(bag, tmp_path, force=True)
    with pytest.raises(outpaths.OutputPathError, match="the input directory"):
        run_batch([str(tmp_path)], tmp_path, get_profile("paper"), progress=False)
    assert snapshot(tmp_path) == before


def test_every_command_with_an_output_is_registered():
    # A new command that writes inherits the tests above by one line in outpaths.WRITERS.
    for name in COMMANDS:
        parser = AVAILABLE.get(name)
        if parser is None:
            continue
        dests = {a.dest for a in parser._actions}
        writes = bool(dests & {"out", "force", "csv", "write_dds_config",
                               "write_fastdds_profile"})
        assert writes == (name in outpaths.WRITERS), name
        if name in outpaths.WRITERS:
            spec = outpaths.WRITERS[name]
            for dest in (*spec.outputs, *spec.inputs, *spec.search):
                assert dest in dests, (name, dest)


def test_missing_inputs_are_left_to_the_command(tmp_path):
    outpaths.check_paths([tmp_path / "absent.mcap"], [("--out", tmp_path)])


def test_cleanup_of_links_does_not_follow_them(tmp_path):
    # The snapshot helper itself must see a link as a link (not its target's files).
    target = tmp_path / "t"
    target.mkdir()
    (target / "f").write_text("x")
    _link(tmp_path / "l", target)
    snap = snapshot(tmp_path)
    assert snap["l"][0].startswith("link:")
    assert "l/f" not in snap
    shutil.rmtree(target)


def _map_files(root: Path) -> Path:
    (root / "floor.pgm").write_bytes(b"P5\n2 2\n255\n" + bytes([0, 254, 254, 0]))
    yml = root / "floor.yaml"
    yml.write_text("image: floor.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\n"
                   "occupied_thresh: 0.65\nfree_thresh: 0.25\n", encoding="utf-8")
    return yml


@pytest.mark.parametrize(("flag", "target"), [("--out", "floor.yaml"), ("--csv", "floor.yaml"),
                                              ("--csv", "floor.pgm"), ("--out", ".")])
def test_a_map_file_and_its_image_are_inputs_too(tmp_path, monkeypatch, cli, flag, target):
    """`--map map.yaml` is read: no output may replace the YAML, the image it names, or the
    directory holding them."""
    monkeypatch.chdir(tmp_path)
    root = tmp_path / "maps"
    root.mkdir()
    yml = _map_files(root)
    bag = make_bag_kind(tmp_path, "mcap")
    out = root / target
    argv = ["score", str(bag), "--map", str(yml)]
    argv += [flag, str(out)] if flag == "--out" else ["--out", str(tmp_path / "o"), flag, str(out)]
    inp = root / ("floor.pgm" if target == "floor.pgm" else "floor.yaml")
    _check_refused(cli, argv, True, out, inp, tmp_path)
