"""--profile / --params / --preset on every scoring command, through the one shared helper."""

from __future__ import annotations

import pytest

from sentinel_slam.cli import build_parser, main
from sentinel_slam.commands.options import params_from_args, resolve_params
from sentinel_slam.errors import ParameterError
from sentinel_slam.params import DEFAULT_PROFILE, dump_params, get_profile
from sentinel_slam.presets import load_preset

# (command, the arguments it needs besides the parameter options, its default profile)
COMMANDS = [
    ("score", ["in.mcap", "--csv", "x.csv"], DEFAULT_PROFILE),
    ("live", [], DEFAULT_PROFILE),
    ("batch", ["in.mcap", "--out", "d"], DEFAULT_PROFILE),
    ("report", ["in.mcap", "--world", "arena", "--out", "d"], DEFAULT_PROFILE),
    ("calibrate", ["in.mcap", "--out", "p.yaml"], "deployment"),
    ("experiment", ["--out", "d"], "paper"),
    ("evaluate", ["--out", "d"], "paper"),
]
IDS = [c[0] for c in COMMANDS]
WITH_PRESET = {"score", "live", "batch", "report", "calibrate"}


def _parse(argv):
    # as the CLI parses: the parser of the command named first
    return build_parser(only=argv[0]).parse_args(argv)


def test_shipping_default_is_deployment():
    assert DEFAULT_PROFILE == "deployment"
    assert get_profile(DEFAULT_PROFILE).profile == "deployment"


@pytest.mark.parametrize(("cmd", "args", "default"), COMMANDS, ids=IDS)
def test_default_profile(cmd, args, default):
    assert params_from_args(_parse([cmd, *args])) == get_profile(default)


@pytest.mark.parametrize(("cmd", "args", "default"), COMMANDS, ids=IDS)
@pytest.mark.parametrize("name", ["paper", "deployment"])
def test_profile_selects(cmd, args, default, name):
    assert params_from_args(_parse([cmd, *args, "--profile", name])) == get_profile(name)


@pytest.mark.parametrize(("cmd", "args", "default"), COMMANDS, ids=IDS)
def test_params_file_names_its_own_profile(cmd, args, default, tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text(dump_params(get_profile("paper").with_values({"gate.pass_above": 0.65})))
    p = params_from_args(_parse([cmd, *args, "--params", str(f)]))
    assert p.profile == "paper"
    assert p.gate.pass_above == 0.65


@pytest.mark.parametrize(("cmd", "args", "default"), COMMANDS, ids=IDS)
def test_profile_and_params_exclusive(cmd, args, default, capsys):
    with pytest.raises(SystemExit) as e:
        _parse([cmd, *args, "--profile", "paper", "--params", "x.yaml"])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "not allowed with" in err


@pytest.mark.parametrize(("cmd", "args", "default"), COMMANDS, ids=IDS)
def test_profile_name_as_params_says_did_you_mean(cmd, args, default, capsys, tmp_path,
                                                  monkeypatch):
    monkeypatch.chdir(tmp_path)  # no file called 'deployment' here
    assert main([cmd, *args, "--params", "deployment"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "did you mean --profile deployment?" in err


@pytest.mark.parametrize(("cmd", "args", "default"), COMMANDS, ids=IDS)
def test_unknown_profile_is_one_line(cmd, args, default, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main([cmd, *args, "--profile", "nope"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "unknown profile 'nope'" in err


@pytest.mark.parametrize(("cmd", "args", "default"), COMMANDS, ids=IDS)
def test_preset_where_offered(cmd, args, default, capsys):
    if cmd in WITH_PRESET:
        p = params_from_args(_parse([cmd, *args, "--preset", "ydlidar_x4"]))
        assert p == load_preset("ydlidar_x4")
    else:
        # simulated runs have no robot topics to preset
        with pytest.raises(SystemExit):
            _parse([cmd, *args, "--preset", "ydlidar_x4"])
        capsys.readouterr()


def test_replay_takes_a_preset_for_its_topic_names():
    p = params_from_args(_parse(["replay", "bag", "--preset", "turtlebot4"]))
    assert p.topics.depth == "/oakd/stereo/image_raw"


def test_resolve_params_rules(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ParameterError, match="did you mean --preset turtlebot4"):
        resolve_params(params_file="turtlebot4")
    with pytest.raises(ParameterError, match="at most one"):
        resolve_params("paper", "x.yaml")
    # a file named like a profile is a file
    (tmp_path / "paper").write_text(dump_params(get_profile("deployment")))
    assert resolve_params(params_file="paper").profile == "deployment"
    # a file given as --profile: say which option was meant
    (tmp_path / "mine.yaml").write_text(dump_params(get_profile("paper")))
    with pytest.raises(ParameterError, match=r"did you mean --params mine\.yaml"):
        resolve_params(profile="mine.yaml")
    assert resolve_params() == get_profile(DEFAULT_PROFILE)
    assert resolve_params(default_profile="paper") == get_profile("paper")


def test_score_runs_with_the_named_profile(tmp_path, capsys):
    from tests.apps.fleet.conftest import write_scan_bag

    bag = write_scan_bag(tmp_path / "in", n=20)
    for name in ("paper", "deployment"):
        csv = tmp_path / f"{name}.csv"
        assert main(["score", str(bag), "--csv", str(csv), "--no-progress",
                     "--profile", name]) == 0
        assert f"profile {name}" in capsys.readouterr().err
    assert main(["score", str(bag), "--csv", str(tmp_path / "d.csv"), "--no-progress"]) == 0
    assert f"profile {DEFAULT_PROFILE}" in capsys.readouterr().err
    assert (tmp_path / "d.csv").read_bytes() == (tmp_path / "deployment.csv").read_bytes()
    assert (tmp_path / "d.csv").read_bytes() != (tmp_path / "paper.csv").read_bytes()
