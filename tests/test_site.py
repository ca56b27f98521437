"""The site model (a world file's floor plan) read without the simulator: the same walls,
tiles and failure zone the simulator's world has, the simulator's keys ignored, the site's
checked."""

from __future__ import annotations

import copy
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import yaml

from sentinel_slam.errors import WorldError
from sentinel_slam.sim import builtin_world
from sentinel_slam.site import BUILTIN_WORLDS, builtin_site, builtin_world_text, load_site


def _same_floor(site, world) -> None:
    assert site.name == world.name
    assert site.source == world.source
    assert site.walls == world.walls  # frozen dataclasses: names, ends, heights, materials
    assert [t.name for t in site.tiles] == [t.name for t in world.tiles]
    for a, b in zip(site.tiles, world.tiles, strict=True):
        assert np.array_equal(a.polygon, b.polygon)
    assert site.failure_zone == world.failure_zone
    assert site.condition == world.condition
    assert site.conditions == world.conditions


@pytest.mark.parametrize("name", BUILTIN_WORLDS)
def test_every_shipped_world_has_the_simulators_floor_plan(name):
    _same_floor(builtin_site(name), builtin_world(name))
    _same_floor(builtin_world(name).site, builtin_world(name))


def test_a_condition_renames_the_materials_as_in_the_simulator():
    world = builtin_world("arena")
    for cond in world.conditions:
        _same_floor(builtin_site("arena", cond), builtin_world("arena", cond))
    with pytest.raises(WorldError, match="unknown condition"):
        builtin_site("arena", "no_such_condition")


def test_tile_lookup_matches_the_world():
    site, world = builtin_site("arena"), builtin_world("arena")
    rng = np.random.default_rng(3)
    x, y = rng.uniform(-0.2, 2.1, 500), rng.uniform(-0.2, 2.7, 500)
    assert list(site.tiles_at(x, y)) == list(world.tiles_at(x, y))
    assert [site.tile_at(a, b) for a, b in zip(x[:50], y[:50], strict=True)] == [
        world.tile_at(a, b) for a, b in zip(x[:50], y[:50], strict=True)]


def _arena_doc():
    return yaml.safe_load(builtin_world_text("arena")[0])


def test_a_floor_plan_needs_no_robot(tmp_path):
    doc = _arena_doc()
    for key in ("path", "sensors", "robot", "faults", "materials"):
        doc.pop(key, None)
    path = tmp_path / "plan.yaml"
    path.write_text(yaml.safe_dump(doc))
    site = load_site(path)
    assert site.tile_names == builtin_site("arena").tile_names
    assert site.source == str(path)


@pytest.mark.parametrize(("edit", "message"), [
    (lambda d: d.update(walls=[]), "walls: expected a non-empty list"),
    (lambda d: d["tiles"][0].update(rect=[1, 1, 0, 0]), "tiles[0].rect"),
    (lambda d: d.update(failure_zone=["T99"]), "failure_zone"),
    (lambda d: d.update(tilez=[]), "tilez: unknown key"),
    (lambda d: d["walls"][0].update(to=d["walls"][0]["from"]), "zero-length wall"),
])
def test_a_bad_site_key_is_one_world_error_naming_it(tmp_path, edit, message):
    doc = copy.deepcopy(_arena_doc())
    edit(doc)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(WorldError, match=message.replace("[", r"\[").replace("]", r"\]")):
        load_site(path)


def test_unreadable_or_unknown_is_a_world_error(tmp_path):
    with pytest.raises(WorldError, match="cannot read world file"):
        load_site(tmp_path / "missing.yaml")
    (tmp_path / "bad.yaml").write_text("walls: [\n")
    with pytest.raises(WorldError, match="not valid YAML"):
        load_site(tmp_path / "bad.yaml")
    with pytest.raises(WorldError, match="unknown built-in world"):
        builtin_site("atlantis")


def test_reading_a_site_loads_no_simulator_module():
    code = textwrap.dedent("""
        import sys
        from sentinel_slam.site import builtin_site
        builtin_site("office")
        print(sorted(m for m in sys.modules if m.startswith("sentinel_slam.sim")))
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=120).stdout
    assert out.strip().splitlines()[-1] == "[]"
