"""`build_map`: a return seen once in a whole mapping run is not a wall (a person walking
past), walls are; bad arguments are bad input; the reflection-aware map's files (the default)
and the plain map (`--plain`)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from sentinel_slam.apps.mapping import build_map, scans_with_poses
from sentinel_slam.errors import InputError
from sentinel_slam.params import get_profile
from sentinel_slam.ros.bag import BagReader
from sentinel_slam.ros.maps import load_map_file
from sentinel_slam.sim import builtin_world, simulate_run, write_bag

PARAMS = get_profile("deployment")


@pytest.fixture(scope="module")
def passer_by(tmp_path_factory):
    """A clean run whose first scan also sees a person 0.4 m in front of the wall over 15
    beams; the bag and the person's return points (map frame)."""
    run = simulate_run(builtin_world("arena", "clean").with_duration(1.0), trial=0, seed=3)
    base = tmp_path_factory.mktemp("mapping")
    write_bag(run, base / "plain")
    with BagReader(base / "plain") as bag:
        j, (scan, pose) = next((k, sp) for k, sp in enumerate(scans_with_poses(bag, PARAMS))
                               if sp[1] is not None)
    r = np.array(scan.ranges, dtype=np.float64)
    valid = np.isfinite(r)
    i0 = int(np.flatnonzero(valid & (r > 0.9))[0])
    person = np.arange(i0, i0 + 15)
    assert valid[person].all()
    r[person] -= 0.4
    scans = list(run.scans)
    scans[j] = dataclasses.replace(scans[j], ranges=r.astype(scans[j].ranges.dtype))
    path = base / "bag"
    write_bag(dataclasses.replace(run, scans=scans), path)
    ang = pose[2] + scan.angle_min + person * scan.angle_increment
    pts = np.column_stack([pose[0] + r[person] * np.cos(ang), pose[1] + r[person] * np.sin(ang)])
    return path, pts, run.scans[j + 3].stamp_ns, j + 4


def _occupied_at(grid, pts):
    c, r = grid.to_grid(pts[:, 0], pts[:, 1])
    return grid.occupied()[np.floor(r).astype(int), np.floor(c).astype(int)]


def test_a_passer_by_seen_once_is_not_a_wall(passer_by, tmp_path):
    path, person, until, n_scans = passer_by
    maps = {}
    for k in (1, 2):
        yaml_path, info = build_map(path, tmp_path / f"hits{k}", until_ns=until, min_hit_scans=k,
                                    params=PARAMS)
        maps[k] = load_map_file(yaml_path)
        assert info.scans == n_scans
        assert info.scans_without_pose == n_scans - 4
    # with one scan enough, the person is in the map; with two, not
    assert _occupied_at(maps[1], person).sum() >= 5
    assert not _occupied_at(maps[2], person).any()
    # the walls are in both: every scan returns from them
    occ1, occ2 = maps[1].occupied(), maps[2].occupied()
    assert occ2.sum() >= 0.8 * (occ1.sum() - _occupied_at(maps[1], person).sum())
    assert not (occ2 & ~occ1).any()


@pytest.mark.parametrize(("kw", "words"), [({"min_hit_scans": 0}, "min hit scans"),
                                           ({"resolution_m": 0.0}, "resolution")])
def test_bad_arguments_are_bad_input(passer_by, tmp_path, kw, words):
    path = passer_by[0]
    with pytest.raises(InputError, match=words):
        build_map(path, tmp_path / "m", params=PARAMS, **kw)
    assert not (tmp_path / "m").exists()


def test_a_turning_robots_sweeps_are_deskewed(tmp_path):
    """The simulated robot drives and turns while each 0.1 s sweep is taken: projected from
    the stamp's pose alone a sweep is drawn turned by its own rotation and the walls come out
    thick (22 % of the occupied cells more than a cell from a true wall, measured); each beam
    projected from where the laser was when it fired, they stay within a cell (3 %)."""
    from scipy.ndimage import distance_transform_edt

    from sentinel_slam.sim.localisation import rasterised_map

    run = simulate_run(builtin_world("arena", "clean").with_duration(10.0), trial=0, seed=0)
    assert run.scans[0].time_increment > 0.0
    write_bag(run, tmp_path / "bag")
    yaml_path, _ = build_map(tmp_path / "bag", tmp_path / "m", params=PARAMS, plain=True)
    g, truth = load_map_file(yaml_path), rasterised_map(run.world)
    dist = distance_transform_edt(~truth.occupied()) * truth.resolution_m
    rows, cols = np.nonzero(g.occupied())
    c, r = truth.to_grid(*g.to_map(cols + 0.5, rows + 0.5))
    c = np.clip(np.floor(c).astype(int), 0, truth.width - 1)
    r = np.clip(np.floor(r).astype(int), 0, truth.height - 1)
    off = dist[r, c] > 1.01 * truth.resolution_m
    assert rows.size >= truth.occupied().sum()
    assert off.mean() <= 0.08


def test_cli_min_hit_scans_is_checked_and_used(passer_by, tmp_path, capsys):
    from sentinel_slam.cli import main

    path = passer_by[0]
    assert main(["map", str(path), "--out", str(tmp_path / "m0"), "--min-hit-scans", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "--min-hit-scans" in err[0]
    assert not (tmp_path / "m0").exists()
    for k in (1, 3):
        assert main(["map", str(path), "--out", str(tmp_path / f"m{k}"), "--min-hit-scans",
                     str(k), "--quiet"]) == 0
    occ1 = load_map_file(tmp_path / "m1" / "map.yaml").occupied().sum()
    occ3 = load_map_file(tmp_path / "m3" / "map.yaml").occupied().sum()
    assert occ3 < occ1


@pytest.fixture(scope="module")
def glass_bag(tmp_path_factory):
    """30 s of the arena with the glass box: the robot drives round its south and east faces."""
    run = simulate_run(builtin_world("arena", "glass").with_duration(30.0), trial=0, seed=11)
    path = tmp_path_factory.mktemp("glass") / "bag"
    write_bag(run, path)
    return path


@pytest.fixture(scope="module")
def glass_maps(glass_bag, tmp_path_factory):
    """`sentinel map` of the glass bag, reflection-aware and --plain."""
    from sentinel_slam.cli import main

    base = tmp_path_factory.mktemp("glass_maps")
    assert main(["map", str(glass_bag), "--out", str(base / "refl"), "--quiet"]) == 0
    assert main(["map", str(glass_bag), "--out", str(base / "plain"), "--plain", "--quiet"]) == 0
    return base / "refl", base / "plain"


def test_cli_writes_the_map_its_class_layer_and_surfaces(glass_maps):
    import yaml

    from sentinel_slam.core.reflections import CLASS_CODES
    from sentinel_slam.ros.reflection_files import CLASS_VALUES, FILES, load_reflections

    refl, plain = glass_maps
    assert sorted(p.name for p in refl.iterdir()) == sorted(FILES)
    assert sorted(p.name for p in plain.iterdir()) == ["map.pgm", "map.yaml"]
    doc = yaml.safe_load((refl / "reflections.yaml").read_text())
    assert doc["classes"] == CLASS_VALUES
    assert set(doc["classes"]) == set(CLASS_CODES)
    g = load_map_file(refl / "map.yaml")
    layer, classes = load_reflections(refl / "reflections.yaml")
    assert classes.shape == g.data.shape
    assert (layer.resolution_m, layer.origin) == (g.resolution_m, g.origin)
    # the layer loads as a map too: its occupied cells are exactly the specular ones
    as_map = load_map_file(refl / "reflections.yaml")
    spec = np.isin(classes, [CLASS_CODES[k] for k in ("glass", "mirror", "other_specular")])
    assert np.array_equal(as_map.occupied(), spec)
    # the glass box's faces are drawn and occupied in map.pgm
    surfaces = yaml.safe_load((refl / "surfaces.yaml").read_text())["surfaces"]
    glass = [s for s in surfaces if s["class"] == "glass"]
    assert sum(s["length_m"] for s in glass) >= 0.6
    for s in glass:
        for x, y in (s["p0"], s["p1"]):     # the box: x 0.62-1.23, y 0.92-1.53, +- 0.1 m
            assert 0.52 <= x <= 1.33
            assert 0.82 <= y <= 1.63
        cells = np.array(s["cells"])
        assert g.occupied()[cells[:, 1], cells[:, 0]].all()
        assert (classes[cells[:, 1], cells[:, 0]] == CLASS_CODES["glass"]).all()
    assert spec.sum() == doc["cells"]["glass"] + doc["cells"]["mirror"] \
        + doc["cells"]["other_specular"]


def test_plain_is_the_old_map_and_the_rest_of_the_reflection_aware_map(glass_maps, glass_bag):
    from sentinel_slam.apps.mapping import reflection_map
    from sentinel_slam.core.reflections import CLASS_CODES
    from sentinel_slam.ros.reflection_files import load_reflections

    refl, plain = glass_maps
    p = load_map_file(plain / "map.yaml")
    r = load_map_file(refl / "map.yaml")
    assert (p.width, p.height, p.origin) == (r.width, r.height, r.origin)
    result, _, _ = reflection_map(glass_bag, params=PARAMS)
    # the plain rule on the reflection grid's counts is the plain map, cell for cell
    assert np.array_equal(np.where(result.plain == 100, 100, np.where(result.plain == 0, 0, -1)),
                          p.data.astype(np.int64))
    _, classes = load_reflections(refl / "reflections.yaml")
    # outside the classes (and what lies behind a mirror: none here) the maps agree, but for
    # the cells judged without the beams that went through a wall first, or a pane's scatter
    # beside its line: those lose evidence and are never walls the plain map lacks
    none = classes == CLASS_CODES["none"]
    same = none & ~result.discounted
    assert np.array_equal(p.data[same], r.data[same])
    assert not (r.occupied() & ~p.occupied() & result.discounted).any()
    # the panes are walls only in the reflection-aware map
    glass = classes == CLASS_CODES["glass"]
    assert r.occupied()[glass].all()
    assert p.occupied()[glass].mean() < 0.5


def test_score_takes_the_reflection_aware_map(glass_maps, glass_bag, tmp_path, capsys):
    from sentinel_slam.cli import main

    refl, _ = glass_maps
    assert main(["score", str(glass_bag), "--out", str(tmp_path / "scored"),
                 "--map", str(refl / "map.yaml")]) == 0
    err = capsys.readouterr().err
    assert "map.yaml" in err
    assert (tmp_path / "scored").exists()


def test_cli_bad_input_is_one_line_and_nothing_replaced(glass_maps, tmp_path, capsys):
    from sentinel_slam.cli import main

    refl, _ = glass_maps
    before = {p.name: p.read_bytes() for p in refl.iterdir()}
    assert main(["map", str(tmp_path / "no_such_bag"), "--out", str(tmp_path / "m")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "no_such_bag" in err[0]
    assert not (tmp_path / "m").exists()
    # an existing map is refused before any work, and left as it was
    bag = tmp_path / "bag"
    run = simulate_run(builtin_world("arena", "clean").with_duration(1.0), trial=0, seed=3)
    write_bag(run, bag)
    assert main(["map", str(bag), "--out", str(refl)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "exists" in err[0]
    assert {p.name: p.read_bytes() for p in refl.iterdir()} == before
