"""Generated reference files are current; dumped parameter files cite reasons, not tickets."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import yaml

from sentinel_slam.cli import main
from sentinel_slam.params import DEFAULT_PROFILE, PROFILES, dump_params, get_profile
from sentinel_slam.presets import PRESETS, render_preset
from sentinel_slam.reference import (
    GENERATED,
    REGENERATE,
    parameters_markdown,
    ros2_params_yaml,
    stale_files,
)

REPO = Path(__file__).resolve().parents[2]
TICKET = re.compile(r"\bSPEC\b|\bissue\b", re.IGNORECASE)


def test_generated_files_are_current():
    stale = stale_files(REPO)
    assert not stale, (f"stale generated file(s) {', '.join(stale)}: run `.venv/bin/{REGENERATE}` "
                       "from the repository root and commit the result")


def test_stale_file_is_detected(tmp_path):
    for rel, render in GENERATED.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(render(), encoding="utf-8")
    assert stale_files(tmp_path) == []
    (tmp_path / "docs" / "parameters.md").write_text("old", encoding="utf-8")
    assert stale_files(tmp_path) == ["docs/parameters.md"]


def test_ros2_params_is_the_default_dump_with_every_block():
    text = ros2_params_yaml()
    node = yaml.safe_load(text)["sentinel"]["ros__parameters"]
    assert node["profile"] == DEFAULT_PROFILE
    for block in ("topics", "geometric", "gate", "detection", "live"):
        assert block in node
    assert text.endswith(dump_params(get_profile(DEFAULT_PROFILE)))


def _leaf_keys(d, prefix=""):
    for k, v in d.items():
        if isinstance(v, dict):
            yield from _leaf_keys(v, f"{prefix}{k}.")
        else:
            yield f"{prefix}{k}"


def test_parameters_md_lists_every_key_with_each_profile():
    md = parameters_markdown()
    node = yaml.safe_load(dump_params(get_profile("paper")))["sentinel"]["ros__parameters"]
    keys = list(_leaf_keys(node))
    assert len(keys) > 50
    for key in keys:
        assert f"| `{key}` |" in md, key
    header = next(line for line in md.splitlines() if line.startswith("| key |"))
    for name in PROFILES:
        assert f" {name} |" in header


@pytest.mark.parametrize("which", [*(f"profile:{n}" for n in PROFILES),
                                   *(f"preset:{n}" for n in PRESETS)])
def test_dumped_files_cite_reasons_not_tickets(which):
    kind, name = which.split(":")
    text = dump_params(get_profile(name)) if kind == "profile" else render_preset(name)
    assert not TICKET.search(text), TICKET.search(text)


def test_cli_dump_has_no_ticket_numbers(capsys):
    assert main(["params", "--dump"]) == 0
    assert not TICKET.search(capsys.readouterr().out)


def test_params_module_has_no_dead_type_name():
    from sentinel_slam import params

    assert not hasattr(params, "_type_name")


_LINK = re.compile(r"\]\(([^)#\s]+)(#[^)]*)?\)")


def test_doc_links_point_somewhere():
    # The pages of profiles, presets and the parameter reference (other pages check their own).
    pages = [REPO / "docs" / "profiles.md", REPO / "docs" / "parameters.md"]
    for page in pages:
        for target, _anchor in _LINK.findall(page.read_text(encoding="utf-8")):
            if re.match(r"[a-z]+://|mailto:", target):
                continue
            assert (page.parent / target).exists(), f"{page.name}: link to {target}"
