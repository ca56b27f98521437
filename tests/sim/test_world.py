"""World files: the shipped arena and corridor, conditions, tiles, validation messages."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import yaml

from sentinel_slam.errors import WorldError
from sentinel_slam.sim import builtin_world, load_world
from sentinel_slam.sim.materials import parse_materials
from sentinel_slam.sim.world import parse_world


def test_arena_matches_the_paper():
    w = builtin_world("arena")
    xs = [c for wall in w.walls if wall.name in ("south", "east", "north", "west")
          for c in (wall.p0[0], wall.p1[0])]
    ys = [c for wall in w.walls if wall.name in ("south", "east", "north", "west")
          for c in (wall.p0[1], wall.p1[1])]
    assert max(xs) - min(xs) == pytest.approx(1.85)
    assert max(ys) - min(ys) == pytest.approx(2.45)
    faces = [x for x in w.walls if x.group == "obstacle"]
    assert len(faces) == 4
    for f in faces:
        assert np.hypot(f.p1[0] - f.p0[0], f.p1[1] - f.p0[1]) == pytest.approx(0.61)
    assert w.tile_names == [f"T{i}" for i in range(1, 11)]
    assert w.failure_zone == ("T4", "T5", "T6", "T7", "T8")
    # Waypoints are the tile centres in order, counter-clockwise.
    for i, (x, y) in enumerate(w.path.waypoints):
        assert w.tile_at(x, y) == f"T{i + 1}"
    c = w.path.waypoints - w.path.waypoints.mean(axis=0)
    area = 0.5 * np.sum(c[:, 0] * np.roll(c[:, 1], -1) - np.roll(c[:, 0], -1) * c[:, 1])
    assert area > 0   # counter-clockwise
    assert w.tile_at(0.925, 1.225) is None   # the obstacle is not a tile


@pytest.mark.parametrize(("cond", "expected"), [
    ("clean", {"cardboard"}), ("glass", {"glass"}), ("mirror", {"mirror"}),
    ("shining", {"foil"}), ("mixed", {"mirror", "foil"}),
])
def test_conditions_rematerial_only_the_obstacle(cond, expected):
    w = builtin_world("arena", condition=cond)
    faces = [x.material for x in w.walls if x.group == "obstacle"]
    assert set(faces) == expected
    if cond == "mixed":
        assert faces.count("mirror") == 2
        assert faces.count("foil") == 2
    others = {x.material for x in w.walls if x.group != "obstacle"}
    assert others == {"cardboard", "painted_wall"}
    assert w.failure_wall_mask().sum() == (0 if cond == "clean" else 4)


def test_unknown_condition_is_a_world_error():
    with pytest.raises(WorldError, match="unknown condition 'fog'"):
        builtin_world("arena", condition="fog")


def test_corridor_sheets_exist_only_in_their_interval():
    w = builtin_world("corridor")
    sheets = [x for x in w.walls if x.material == "acrylic"]
    assert len(sheets) == 4
    assert all(s.active_at(15.0) and not s.active_at(5.0) and not s.active_at(25.0)
               for s in sheets)
    assert [p.name for p in w.phases] == ["normal", "acrylic", "recovery"]


def _doc():
    from importlib import resources

    text = resources.files("sentinel_slam.sim").joinpath("worlds/arena.yaml").read_text()
    return yaml.safe_load(text)


@pytest.mark.parametrize(("edit", "message"), [
    (lambda d: d["walls"][0].update(height=-1), r"walls\[0\]\.height"),
    (lambda d: d["walls"][1].update(colour="red"), r"walls\[1\]\.colour: unknown key"),
    (lambda d: d["walls"][2].update(material="unobtainium"), "unknown material 'unobtainium'"),
    (lambda d: d["path"].update(speed_mps="fast"), r"path\.speed_mps"),
    (lambda d: d["sensors"]["lidar"].update(preset="velodyne"), "unknown lidar preset"),
    (lambda d: d["sensors"]["depth"]["mount"].update(rpy_deg=[0, 10, 0]), "level camera"),
    (lambda d: d["tiles"][0].update(rect=[1, 1, 0, 0]), r"tiles\[0\]\.rect"),
    (lambda d: d["conditions"]["glass"]["obstacles"].update(box2="glass"), "no obstacle"),
    (lambda d: d["faults"].update(dropouts=[[5, -1]]), r"faults\.dropouts\[0\]"),
    (lambda d: d.update(surprise=1), "surprise: unknown key"),
])
def test_malformed_worlds_name_the_key(edit, message):
    d = copy.deepcopy(_doc())
    edit(d)
    with pytest.raises(WorldError, match=message):
        parse_world(d, "arena.yaml")


def test_world_file_round_trip_and_unreadable(tmp_path):
    p = tmp_path / "w.yaml"
    p.write_text(yaml.safe_dump(_doc()))
    assert load_world(p, condition="glass").condition == "glass"
    with pytest.raises(WorldError, match="cannot read world file"):
        load_world(tmp_path / "missing.yaml")
    p.write_text("walls: [unclosed")
    with pytest.raises(WorldError, match="not valid YAML"):
        load_world(p)


def test_material_probabilities_must_sum_to_one():
    bad = {"materials": {"x": {
        "lidar785": {"angles_deg": [0, 90], "diffuse": 0.5, "drop": 0.2},
        "ir850": {"diffuse": 1.0}, "visible": {"diffuse": 1.0}}}}
    with pytest.raises(WorldError, match=r"materials\.x\.lidar785: outcome probabilities sum"):
        parse_materials(bad)


def test_unsatisfiable_paths_are_world_errors():
    d = copy.deepcopy(_doc())
    d["path"]["speed_mps"] = 0.0
    with pytest.raises(WorldError, match=r"arena\.yaml: path: speed_mps must be > 0"):
        parse_world(d, "arena.yaml")
    d = copy.deepcopy(_doc())
    d["path"].update(stop_at_waypoints=False, turn_radius_m=5.0)
    with pytest.raises(WorldError, match="turn_radius_m"):
        parse_world(d, "arena.yaml")
