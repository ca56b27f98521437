"""`sentinel live` / `sentinel replay` on bad input: one line on stderr, exit code 2."""

from __future__ import annotations

import pytest

pytest.importorskip("cyclonedds")

from sentinel_slam.cli import main


def _run(capsys, *argv):
    code = main([str(a) for a in argv])
    return code, capsys.readouterr().err


def _one_line(err: str) -> None:
    assert err.count("\n") == 1, err
    assert "Traceback" not in err


def test_live_bad_params_file(tmp_path, capsys):
    bad = tmp_path / "p.yaml"
    bad.write_text("sentinel:\n  ros__parameters:\n    gate:\n      pass_above: 7\n")
    code, err = _run(capsys, "live", "--params", bad, "--duration", "1")
    assert code == 2
    _one_line(err)
    assert "gate.pass_above" in err
    code, err = _run(capsys, "live", "--params", tmp_path / "missing.yaml")
    assert code == 2
    assert "parameter file not found" in err


def test_live_bad_domain(capsys):
    code, err = _run(capsys, "live", "--loopback", "--domain-id", "999", "--duration", "1")
    assert code == 2
    _one_line(err)
    assert "domain id" in err


def test_live_bad_ros_domain_env(monkeypatch, capsys):
    monkeypatch.setenv("ROS_DOMAIN_ID", "abc")
    code, err = _run(capsys, "live", "--loopback", "--duration", "1")
    assert code == 2
    assert "ROS_DOMAIN_ID must be an integer" in err


@pytest.mark.parametrize("argv", [["--duration", "0"], ["--participant-index", "x"]])
def test_live_bad_options(capsys, argv):
    with pytest.raises(SystemExit) as exc:
        main(["live", *argv])
    assert exc.value.code == 2
    _one_line(capsys.readouterr().err)


def test_replay_missing_and_broken_bags(tmp_path, capsys):
    code, err = _run(capsys, "replay", tmp_path / "nope", "--loopback", "--domain-id", "5")
    assert code == 2
    _one_line(err)
    assert "bag not found" in err
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "metadata.yaml").write_text("not: a bag\n")
    code, err = _run(capsys, "replay", broken, "--loopback", "--domain-id", "5")
    assert code == 2
    _one_line(err)
    assert "cannot read bag" in err


def test_replay_bad_window(tmp_path, capsys):
    from .live_support import write_glass_run

    bag = write_glass_run(tmp_path / "b", duration_s=0.5, depth_hz=2.0, size=(16, 12)).path
    code, err = _run(capsys, "replay", bag, "--start-at", "3", "--stop-at", "2", "--loopback",
                     "--domain-id", "5")
    assert code == 2
    assert "--start-at must be >= 0 and below --stop-at" in err
    with pytest.raises(SystemExit):
        main(["replay", str(bag), "--rate", "-1"])
    _one_line(capsys.readouterr().err)
