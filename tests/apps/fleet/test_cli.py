"""`sentinel batch` bad input: one line on stderr, exit code 2, nothing started."""

from __future__ import annotations

import json
import os
import socket

import pytest

from sentinel_slam.apps.fleet import cluster
from sentinel_slam.cli import main

from .conftest import write_scan_bag


@pytest.fixture
def bag(tmp_path):
    return write_scan_bag(tmp_path / "run0", n=5)


def run_cli(capsys, *args):
    try:
        rc = main(["batch", *args])
    except SystemExit as exc:  # argparse errors exit from inside the parser
        rc = exc.code
    err = capsys.readouterr().err
    return rc, err


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--workers", "0"], "--workers must be at least 1"),
        (["--pose-topic", "/pose"], "--pose-topic needs --world"),
        (["--world", "nowhere.yaml"], "world file not found: nowhere.yaml"),
        (["--robot-pattern", "(unclosed"], "invalid --robot-pattern"),
        (["--params", "missing.yaml"], "parameter file not found: missing.yaml"),
        (["--storage", "zip"], "invalid choice: 'zip'"),
        (["--workers", "2", "--scheduler", "tcp://x:1"], "not allowed with argument"),
    ],
)
def test_bad_options(capsys, tmp_path, bag, extra, message):
    rc, err = run_cli(capsys, str(bag), "--out", str(tmp_path / "out"), *extra)
    assert rc == 2
    assert message in err
    assert err.count("\n") == 1
    assert "Traceback" not in err


def test_no_bags(capsys, tmp_path):
    rc, err = run_cli(capsys, str(tmp_path / "*.mcap"), "--out", str(tmp_path / "out"))
    assert rc == 2
    assert f"no bags match {tmp_path / '*.mcap'}" in err
    assert not (tmp_path / "out").exists()


def test_out_is_a_file(capsys, tmp_path, bag):
    (tmp_path / "out").write_text("x")
    rc, err = run_cli(capsys, str(bag), "--out", str(tmp_path / "out"))
    assert rc == 2
    assert "--out is not a directory" in err


def test_bad_parameter_value(capsys, tmp_path, bag):
    p = tmp_path / "p.yaml"
    p.write_text("sentinel:\n  ros__parameters:\n    fusion:\n      beta: 2.0\n")
    rc, err = run_cli(capsys, str(bag), "--out", str(tmp_path / "out"), "--params", str(p))
    assert rc == 2
    assert "fusion.beta" in err


def test_a_running_batch_holds_the_directory(capsys, tmp_path, bag):
    out = tmp_path / "out"
    out.mkdir()
    lock = {"pid": os.getpid(), "host": socket.gethostname(), "started": 0}
    (out / ".sentinel-batch.lock").write_text(json.dumps(lock))
    rc, err = run_cli(capsys, str(bag), "--out", str(out))
    assert rc == 2
    assert f"another sentinel batch (pid {os.getpid()}" in err
    assert (out / ".sentinel-batch.lock").exists()  # not ours to remove


def test_unreachable_scheduler(capsys, tmp_path, bag, monkeypatch):
    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT_S", 1.0)
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    rc, err = run_cli(capsys, str(bag), "--out", str(tmp_path / "out"), "--scheduler",
                      f"tcp://127.0.0.1:{port}")
    assert rc == 2
    assert f"cannot reach the Dask scheduler at tcp://127.0.0.1:{port}" in err
    assert "Traceback" not in err
