"""What a user sets and reads through the CLI: `-p KEY:=VALUE` overrides on every command that
takes parameters, and the per-scan CSV, whose columns do not depend on mode, profile or map."""

from __future__ import annotations

import csv
import dataclasses

import pytest
import yaml

from sentinel_slam.records import SCHEMA_VERSION, read_table_csv, scan_columns, schema_path
from sentinel_slam.sim import builtin_world, simulate_run, write_bag

from .conftest import make_bag, standard_entries, write_entries


@pytest.fixture(scope="module")
def base_scan_bag(tmp_path_factory):
    """A bag whose LiDAR publishes on /base_scan (a robot whose driver is not remapped)."""
    entries = [dataclasses.replace(e, topic="/base_scan") if e.topic == "/scan" else e
               for e in standard_entries(20)]
    return write_entries(tmp_path_factory.mktemp("base") / "bag", entries)


@pytest.fixture(scope="module")
def office(tmp_path_factory):
    """A short simulated office (glass, mirror, foil) with /map and /tf in it."""
    run = simulate_run(builtin_world("office").with_duration(3.0), trial=0, seed=1)
    path = tmp_path_factory.mktemp("office") / "office.mcap"
    write_bag(run, path)
    return path


def test_p_overrides_the_scan_topic(cli, base_scan_bag, tmp_path):
    code, _, err = cli("score", base_scan_bag, "--csv", tmp_path / "a.csv")
    assert code == 2                                         # the default topic is not there
    assert "topics.scan" in err
    code, _, err = cli("score", base_scan_bag, "--csv", tmp_path / "b.csv",
                       "-p", "topics.scan:=/base_scan")
    assert code == 0, err
    assert "20 on /base_scan" in err
    with open(tmp_path / "b.csv", newline="") as fh:
        assert len(list(csv.DictReader(fh))) == 20


def test_p_is_typed_repeatable_and_applied_after_the_profile(cli, tmp_path):
    code, out, _ = cli("params", "--dump", "--profile", "paper", "-p", "gate.pass_above:=0.7",
                       "-p", "topics.depth:=", "-p", "gate.mode:=mask")
    assert code == 0
    node = yaml.safe_load(out)["sentinel"]["ros__parameters"]
    assert node["profile"] == "paper"
    assert node["gate"]["pass_above"] == 0.7
    assert node["gate"]["mode"] == "mask"
    assert node["topics"]["depth"] == ""
    assert node["geometric"]["variance_model"] == "absolute"   # the paper's, not deployment's


@pytest.mark.parametrize(("override", "says"), [
    ("gate.pass_abov:=0.7", "did you mean 'gate.pass_above'"),
    ("gate.pass_above:=high", "must be a number"),
    ("gate.pass_above:=1.5", "must be <= 1"),
    ("topics.scan", "expected KEY:=VALUE"),
    ("detection.enabled:=true", "retired"),
])
@pytest.mark.parametrize("command", ["score", "batch", "params", "map"])
def test_bad_override_is_one_line_exit_2(cli, base_scan_bag, tmp_path, command, override, says):
    argv = {"score": ("score", base_scan_bag, "--csv", tmp_path / "x.csv"),
            "batch": ("batch", base_scan_bag.parent, "--out", tmp_path / "fleet"),
            "params": ("params", "--dump"),
            "map": ("map", base_scan_bag, "--out", tmp_path / "m")}[command]
    code, _, err = cli(*argv, "-p", override)
    assert code == 2
    assert says in err
    assert err.count("\n") == 1
    assert "Traceback" not in err
    assert not (tmp_path / "x.csv").exists()
    assert not (tmp_path / "fleet").exists()


def test_help_lists_p(capsys):
    from sentinel_slam.cli import main

    for command in ("score", "live", "batch", "report", "calibrate", "experiment", "evaluate",
                    "replay", "map", "params"):
        with pytest.raises(SystemExit):
            main([command, "--help"])
        assert "KEY:=VALUE" in capsys.readouterr().out, command


def _header(path):
    with open(path, newline="") as fh:
        return next(csv.reader(fh))


def test_csv_has_the_same_columns_in_every_mode_profile_and_map_setting(cli, office, tmp_path):
    runs = {
        "deployment": (),
        "deployment-map": ("--map", "/map"),
        "paper": ("--profile", "paper"),
        "paper-map": ("--profile", "paper", "--map", "/map"),
        "lidar-only-mask": ("--lidar-only", "-p", "gate.mode:=mask"),
    }
    headers = {}
    for name, extra in runs.items():
        code, _, err = cli("score", office, "--csv", tmp_path / f"{name}.csv", *extra)
        assert code == 0, err
        headers[name] = _header(tmp_path / f"{name}.csv")
        side = yaml.safe_load(schema_path(tmp_path / f"{name}.csv").read_text())
        assert side["sentinel_scan_csv"] == SCHEMA_VERSION
        assert side["columns"] == headers[name]
        assert side["map"] == ("--map" in extra)
    assert all(h == list(scan_columns()) for h in headers.values()), headers
    with open(tmp_path / "paper.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert {r["evidence"] for r in rows} == {""}              # off in the paper: empty, no nan
    assert all("nan" not in r.values() for r in rows)
    with open(tmp_path / "deployment.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert any(r["evidence"] for r in rows)                  # on without a map
    assert {r["map"] for r in rows} == {""}                  # needs a map: empty
    side = yaml.safe_load(schema_path(tmp_path / "deployment.csv").read_text())
    assert side["detectors"]["map"].startswith("needs a map")
    assert side["detectors"]["evidence"].startswith("without a map")
    with open(tmp_path / "deployment-map.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert any(r["map"] for r in rows)
    assert {r["evidence"] for r in rows} == {""}
    # a scan without a map pose: the map tests did not run and the reason says so
    no_pose = [r for r in rows if not r["map"] and r["gate"] != "" and "timeout" not in r["reason"]]
    assert all("no map pose" in r["reason"] or "not run: " in r["reason"] for r in no_pose)


def test_an_older_csv_still_reads(tmp_path):
    """Version 1 files: detector columns only for the detectors that were on, nan where one
    did not run, no counts in the oldest."""
    old = tmp_path / "v1.csv"
    old.write_text(
        "stamp,r_geo,r_cross,r,validity,variance,n_compare,n_agree,gate,reason,evidence\n"
        "1.000000000,0.9,0.0,0.9,1.0,0.1,0,0,pass,lidar-only,nan\n"
        "1.100000000,0.0,0.0,0.0,0.0,0.0,0,0,degraded,timeout,\n")
    table, _ = read_table_csv(old)
    assert table.r.tolist() == [0.9, 0.0]
    assert table.watchdog.tolist() == [False, True]
    assert table.n_masked.tolist() == [0, 0]
    from sentinel_slam.apps.fleet.stats import bag_stats_from_csv

    stats = bag_stats_from_csv(old)
    assert stats["verdicts"] == 2
    assert stats["timeouts"] == 1


def test_make_bag_still_scores_with_the_stable_header(cli, tmp_path):
    bag = make_bag(tmp_path / "bag", n_scans=5)
    code, _, err = cli("score", bag.path, "--csv", tmp_path / "s.csv", "--profile", "paper")
    assert code == 0, err
    assert _header(tmp_path / "s.csv") == list(scan_columns())


def test_the_schema_sidecar_never_lands_on_an_input(cli, tmp_path):
    """The sidecar is replaced on every run; an input where it would go is refused."""
    bag = make_bag(tmp_path / "x.schema.yaml", n_scans=3)
    code, _, err = cli("score", bag.path, "--csv", tmp_path / "x.csv")
    assert code == 2
    assert "CSV schema" in err
    assert not (tmp_path / "x.csv").exists()
    assert (bag.path / "metadata.yaml").is_file()       # the input untouched
