"""Bag discovery: paths, globs, directories, stable names, robots."""

from __future__ import annotations

import pytest

from sentinel_slam.apps.fleet.discover import discover_bags
from sentinel_slam.errors import InputError

from .conftest import write_scan_bag


@pytest.fixture
def fleet(tmp_path):
    """fleet/r1/{run1 (dir bag), run2.mcap}, fleet/r2/run1 (dir bag, sqlite), notes.txt."""
    root = tmp_path / "fleet"
    (root / "r1").mkdir(parents=True)
    (root / "r2").mkdir()
    write_scan_bag(root / "r1" / "run1", n=3, robot="alpha")
    single = write_scan_bag(tmp_path / "tmpbag", n=3)
    (single / "tmpbag.mcap").rename(root / "r1" / "run2.mcap")
    write_scan_bag(root / "r2" / "run1", n=3, storage="sqlite3")
    (root / "notes.txt").write_text("not a bag")
    return root


def names(bags):
    return [b.name for b in bags]


def test_directory_is_searched_and_names_are_relative_to_it(fleet):
    bags = discover_bags([str(fleet)])
    assert names(bags) == ["r1__run1", "r1__run2", "r2__run1"]
    assert bags[0].path == fleet / "r1" / "run1"
    assert bags[1].path == fleet / "r1" / "run2.mcap"
    assert bags[0].robot == "alpha"  # metadata.yaml custom_data
    assert bags[1].robot == "unknown"


def test_explicit_bag_paths_use_their_own_name(fleet):
    bags = discover_bags([str(fleet / "r1" / "run1"), str(fleet / "r1" / "run2.mcap")])
    assert names(bags) == ["run1", "run2"]


def test_storage_file_inside_a_bag_dir_stands_for_the_bag(fleet):
    bags = discover_bags([str(fleet / "r2" / "run1" / "run1.db3")])
    assert [b.path for b in bags] == [fleet / "r2" / "run1"]


def test_glob_names_relative_to_fixed_prefix_and_ignores_non_bags(fleet):
    bags = discover_bags([str(fleet / "*" / "*")])
    assert names(bags) == ["r1__run1", "r1__run2", "r2__run1"]
    # A recursive glob reaching storage files inside bag dirs gives each bag once.
    bags = discover_bags([str(fleet / "**" / "*.db3"), str(fleet / "**" / "*.mcap")])
    assert sorted(names(bags)) == ["r1__run1", "r1__run2", "r2__run1"]


def test_duplicates_are_dropped_and_name_collisions_suffixed(fleet):
    bags = discover_bags([str(fleet / "r1" / "run1"), str(fleet / "r2" / "run1"),
                          str(fleet / "r1" / "run1")])
    assert names(bags) == ["run1", "run1~2"]


def test_output_directory_is_excluded(fleet):
    out = fleet / "out"
    write_scan_bag(out / "bags" / "r1__run1" / "adapted", n=3)
    assert "out__bags__r1__run1__adapted" not in names(discover_bags([str(fleet)], exclude=out))
    assert len(discover_bags([str(fleet)], exclude=out)) == 3
    with pytest.raises(InputError, match="no bags"):
        discover_bags([str(out)], exclude=out)


def test_robot_pattern(fleet):
    bags = discover_bags([str(fleet)], robot_pattern=r"/(?P<robot>r\d)/")
    assert [b.robot for b in bags] == ["r1", "r1", "r2"]
    bags = discover_bags([str(fleet)], robot_pattern=r"fleet/(r\d)")
    assert [b.robot for b in bags] == ["r1", "r1", "r2"]
    # No match: metadata, then unknown.
    bags = discover_bags([str(fleet)], robot_pattern=r"nomatch(\d)")
    assert [b.robot for b in bags] == ["alpha", "unknown", "unknown"]
    with pytest.raises(InputError, match="robot-pattern"):
        discover_bags([str(fleet)], robot_pattern="(")


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("missing", "bag not found"),
        ("notes.txt", "not a bag"),
        ("*.nothing", "no bags match"),
        ("r3", "no bags under"),
    ],
)
def test_bad_arguments(fleet, spec, message):
    (fleet / "r3").mkdir()
    with pytest.raises(InputError, match=message):
        discover_bags([str(fleet / spec)])


def test_no_arguments():
    with pytest.raises(InputError, match="no bags given"):
        discover_bags([])
