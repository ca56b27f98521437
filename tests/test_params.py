"""Parameters: paper defaults, YAML round trip, partial files, every rejection, the CLI."""

from __future__ import annotations

import dataclasses

import pytest
import yaml

from sentinel_slam import params as params_mod
from sentinel_slam.cli import main
from sentinel_slam.errors import ParameterError
from sentinel_slam.params import (
    DEFAULT_PROFILE,
    PROFILES,
    Params,
    dump_params,
    get_profile,
    load_params,
    params_from_dict,
    params_from_yaml,
    params_to_dict,
)


def _yaml(body: dict) -> str:
    return yaml.safe_dump({"sentinel": {"ros__parameters": body}})


def test_paper_defaults_are_spec_section_2():
    p = get_profile("paper")
    assert p.profile == "paper"
    g, c, f, gt, w = p.geometric, p.cross_modal, p.fusion, p.gate, p.watchdog
    assert (g.alpha, g.var_max, g.override_range_limits) == (0.6, 2.0, False)
    assert (c.rate_hz, c.depth_window, c.agree_threshold, c.n_min, c.min_z) == (
        5.0, 3, 0.3, 10, 0.1)
    assert (c.sync_tolerance_s, c.stale_s, c.enabled) == (0.1, 1.0, True)
    assert f.beta == 0.69
    assert (gt.pass_above, gt.reject_below, gt.reject_after, gt.restore_after) == (
        0.6, 0.3, 5, 10)
    assert (gt.noise_sigma, gt.reject_output) == (0.05, "inf")
    assert (w.enabled, w.timeout_s) == (True, 1.0)
    assert p.topics.scan == "/scan"
    assert p.topics.scan_adapted == "/scan_adapted"


def test_dump_load_round_trip(tmp_path):
    for p in (Params(), Params().with_values({"gate.seed": 7, "fusion.beta": 0.5,
                                              "topics.depth": "", "gate.reject_output": "nan",
                                              "extrinsic.camera_in_laser_xyz": [0.1, 0, 0.2]})):
        text = dump_params(p)
        assert params_from_yaml(text) == p
        f = tmp_path / "p.yaml"
        f.write_text(text)
        assert load_params(f) == p


def test_dump_types_survive_yaml():
    d = yaml.safe_load(dump_params(Params()))["sentinel"]["ros__parameters"]
    assert isinstance(d["geometric"]["var_max"], float)  # "2.0", not "2"
    assert isinstance(d["gate"]["reject_after"], int)
    assert isinstance(d["cross_modal"]["enabled"], bool)
    assert d["profile"] == "paper"


def test_partial_file_keeps_other_defaults():
    # A file naming no profile starts from the shipping default.
    p = params_from_yaml(_yaml({"gate": {"pass_above": 0.7}}))
    default = get_profile(DEFAULT_PROFILE)
    assert p.profile == DEFAULT_PROFILE == "deployment"
    assert p.gate.pass_above == 0.7
    assert dataclasses.replace(p.gate, pass_above=0.6) == default.gate
    assert p.geometric == default.geometric
    # ... and one naming the paper profile from the paper's values
    q = params_from_yaml(_yaml({"profile": "paper", "gate": {"pass_above": 0.7}}))
    assert dataclasses.replace(q.gate, pass_above=0.6) == Params().gate
    assert q.geometric == Params().geometric


def test_empty_file_and_none_path_give_defaults(tmp_path):
    f = tmp_path / "empty.yaml"
    f.write_text("")
    default = get_profile(DEFAULT_PROFILE)
    assert load_params(f) == default
    assert load_params(None) == default
    assert params_from_yaml(_yaml({})) == default
    assert default != Params()  # Params() is the paper profile, not the shipping default


def test_integer_accepted_for_float():
    p = params_from_yaml(_yaml({"geometric": {"var_max": 3}}))
    assert p.geometric.var_max == 3.0
    assert isinstance(p.geometric.var_max, float)


def test_alternative_node_keys():
    text = yaml.safe_dump({"/**": {"ros__parameters": {"fusion": {"beta": 0.5}}}})
    assert params_from_yaml(text).fusion.beta == 0.5


@pytest.mark.parametrize(
    ("body", "key"),
    [
        # unknown keys, top level and nested
        ({"gates": {}}, "gates"),
        ({"gate": {"pass_abov": 0.7}}, "gate.pass_abov"),
        # wrong types
        ({"geometric": {"alpha": "0.5"}}, "geometric.alpha"),
        ({"geometric": {"alpha": True}}, "geometric.alpha"),
        ({"gate": {"reject_after": 5.0}}, "gate.reject_after"),
        ({"gate": {"reject_after": True}}, "gate.reject_after"),
        ({"cross_modal": {"enabled": 1}}, "cross_modal.enabled"),
        ({"topics": {"scan": 3}}, "topics.scan"),
        ({"gate": 0.5}, "gate"),
        ({"extrinsic": {"camera_in_laser_xyz": [0.1, 0.2]}}, "extrinsic.camera_in_laser_xyz"),
        ({"extrinsic": {"camera_in_laser_xyz": "0 0 0"}}, "extrinsic.camera_in_laser_xyz"),
        # out of range
        ({"geometric": {"alpha": 1.5}}, "geometric.alpha"),
        ({"geometric": {"alpha": -0.1}}, "geometric.alpha"),
        ({"fusion": {"beta": 1.01}}, "fusion.beta"),
        ({"geometric": {"var_max": 0.0}}, "geometric.var_max"),
        ({"geometric": {"var_max": -2.0}}, "geometric.var_max"),
        ({"geometric": {"var_max": float("nan")}}, "geometric.var_max"),
        ({"geometric": {"var_max": float("inf")}}, "geometric.var_max"),
        ({"gate": {"reject_below": 0.6}}, "gate.reject_below"),
        ({"gate": {"reject_below": 0.7}}, "gate.reject_below"),
        ({"gate": {"pass_above": 0.2}}, "gate.reject_below"),
        ({"gate": {"reject_after": -1}}, "gate.reject_after"),
        ({"gate": {"reject_after": 0}}, "gate.reject_after"),
        ({"gate": {"restore_after": -3}}, "gate.restore_after"),
        ({"cross_modal": {"n_min": -1}}, "cross_modal.n_min"),
        ({"cross_modal": {"depth_window": 4}}, "cross_modal.depth_window"),
        ({"cross_modal": {"rate_hz": 0.0}}, "cross_modal.rate_hz"),
        ({"gate": {"noise_sigma": -0.01}}, "gate.noise_sigma"),
        ({"gate": {"reject_output": "zero"}}, "gate.reject_output"),
        ({"watchdog": {"timeout_s": 0.0}}, "watchdog.timeout_s"),
        ({"geometric": {"override_range_limits": True, "r_min": 5.0, "r_max": 1.0}},
         "geometric.r_min"),
        # unknown profile
        ({"profile": "nope"}, "nope"),
        ({"profile": 3}, "profile"),
    ],
)
def test_rejections_name_the_key(body, key):
    with pytest.raises(ParameterError, match=key.replace(".", r"\.").replace("[", r"\[")):
        params_from_yaml(_yaml(body))


def test_bad_yaml_and_bad_structure(tmp_path):
    with pytest.raises(ParameterError, match="not valid YAML"):
        params_from_yaml("sentinel: {ros__parameters: [unclosed", origin="x.yaml")
    with pytest.raises(ParameterError, match="unknown top-level key 'node'"):
        params_from_yaml(yaml.safe_dump({"node": {"ros__parameters": {}}}))
    with pytest.raises(ParameterError, match="ros__parameters"):
        params_from_yaml(yaml.safe_dump({"sentinel": {"params": {}}}))
    with pytest.raises(ParameterError, match="expected"):
        params_from_yaml("- 1\n- 2\n")
    with pytest.raises(ParameterError, match="not found"):
        load_params(tmp_path / "missing.yaml")
    f = tmp_path / "bin.yaml"
    f.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(ParameterError, match="cannot read"):
        load_params(f)


def test_error_message_carries_the_file(tmp_path):
    f = tmp_path / "bad.yaml"
    f.write_text(_yaml({"geometric": {"alpha": 2.0}}))
    with pytest.raises(ParameterError, match=r"bad\.yaml.*geometric\.alpha"):
        load_params(f)


def test_unknown_profile_lookup():
    with pytest.raises(ParameterError, match="unknown profile 'x'"):
        get_profile("x")
    assert "paper" in PROFILES


def test_with_values():
    p = Params().with_values({"gate.seed": 3, "cross_modal.n_min": 0})
    assert (p.gate.seed, p.cross_modal.n_min) == (3, 0)
    with pytest.raises(ParameterError, match=r"gate\.sed"):
        Params().with_values({"gate.sed": 3})
    with pytest.raises(ParameterError, match=r"nothing\.seed"):
        Params().with_values({"nothing.seed": 3})
    with pytest.raises(ParameterError, match=r"geometric\.alpha"):
        Params().with_values({"geometric.alpha": 9})


def test_params_are_frozen_and_dicts_round_trip():
    p = Params()
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.gate.seed = 1  # type: ignore[misc]
    assert params_from_dict(params_to_dict(p)) == p


# ---------------------------------------------------------------- CLI


def test_cli_dump(capsys):
    assert main(["params", "--dump"]) == 0
    out = capsys.readouterr().out
    assert params_from_yaml(out) == get_profile(DEFAULT_PROFILE)
    assert "# " in out  # units and sources as comments
    assert main(["params", "--dump", "--profile", "paper"]) == 0
    assert params_from_yaml(capsys.readouterr().out) == get_profile("paper") == Params()


def test_cli_dump_profile(capsys):
    assert main(["params", "--dump", "--profile", "paper"]) == 0
    assert params_from_yaml(capsys.readouterr().out) == get_profile("paper")


def test_cli_unknown_profile_exits_2(capsys):
    assert main(["params", "--dump", "--profile", "nope"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "unknown profile 'nope'" in err
    assert "Traceback" not in err


def test_cli_check(tmp_path, capsys):
    good = tmp_path / "good.yaml"
    good.write_text(_yaml({"fusion": {"beta": 0.5}}))
    assert main(["params", "--check", str(good)]) == 0
    assert params_from_yaml(capsys.readouterr().out).fusion.beta == 0.5
    bad = tmp_path / "bad.yaml"
    bad.write_text(_yaml({"gate": {"reject_after": -1}}))
    assert main(["params", "--check", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "gate.reject_after" in err
    assert err.count("\n") == 1


def test_cli_usage_error_exits_2(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["params"])  # --dump or --check required
    assert exc.value.code == 2


# --------------------------------------------------------------------------- one model


def test_each_detector_has_its_own_switch_and_no_master_switch():
    from sentinel_slam.core.detectors import detector_names
    from sentinel_slam.params import detector_switches

    assert not hasattr(params_mod.DetectionParams(), "enabled")
    dep = dict(detector_switches(get_profile("deployment")))
    assert dep["evidence"] == dep["mirror"] == dep["flicker"] == "without a map, masks"
    assert dep["map"] == "needs a map, masks"
    assert dep["sector"] == "with a map, flags only"
    # what runs is what the blocks say: the registry builds exactly the enabled ones
    for name in ("paper", "deployment"):
        p = get_profile(name)
        on = {n for n, when in detector_switches(p) if when != "off"}
        assert set(detector_names(p)) == on


def test_retired_master_switch_says_what_to_write(tmp_path):
    f = tmp_path / "old.yaml"
    f.write_text("sentinel:\n  ros__parameters:\n    detection:\n      enabled: true\n")
    with pytest.raises(ParameterError) as exc:
        load_params(f)
    msg = str(exc.value)
    assert "'detection.enabled' is retired" in msg
    assert "detection.sector.without_map: true" in msg
    assert "\n" not in msg


@pytest.mark.parametrize(("values", "suggestion"), [
    ({"gate": {"pass_abov": 0.7}}, "gate.pass_above"),
    ({"topic": {"scan": "/x"}}, "topics"),
    ({"gate": {"alpha": 0.5}}, "geometric.alpha"),
    ({"detection": {"evidnce": {"enabled": True}}}, "detection.evidence"),
])
def test_unknown_key_suggests_the_nearest(values, suggestion):
    with pytest.raises(ParameterError, match=f"did you mean '{suggestion}'"):
        params_from_dict(values)


def test_dump_says_what_is_on_per_profile():
    dep = dump_params(get_profile("deployment"))
    assert "#   evidence        without a map, masks" in dep
    assert "gate.mode mask removes them" in dep
    paper = dump_params(get_profile("paper"))
    assert "#   evidence        off" in paper
    # the dump still loads as the profile it shows
    assert params_from_yaml(dep) == get_profile("deployment")


def test_mask_gate_works_from_a_file_with_only_the_gate_mode(tmp_path):
    f = tmp_path / "mask.yaml"
    f.write_text("sentinel:\n  ros__parameters:\n    gate: {mode: mask}\n")
    p = load_params(f)
    assert p.profile == "deployment"
    assert "gate.mode mask: /scan_adapted drops the beams flagged by" in dump_params(p)
