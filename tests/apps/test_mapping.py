"""`build_map`: a return seen once in a whole mapping run is not a wall (a person walking
past), walls are; bad arguments are bad input."""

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
    yaml_path, _ = build_map(tmp_path / "bag", tmp_path / "m", params=PARAMS)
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
