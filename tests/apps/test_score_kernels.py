"""`sentinel score`'s kernel policy: the numpy path from the first scan, numba loaded beside it
only where the bag is long enough for it to pay back, the same verdicts either way."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys

import pytest

from sentinel_slam.apps.score_setup import (
    COMPILED_SAVES_PER_POSED_SCAN_S,
    NUMBA_LOAD_CPU_S,
    compiled_gain_s,
    kernels_for_bag,
)
from sentinel_slam.core import kernels
from sentinel_slam.params import get_profile

from .fleet.conftest import write_scan_bag

needs_numba = pytest.mark.skipif(importlib.util.find_spec("numba") is None,
                                 reason="numba is not installed")

# the scans at which the compiled kernels start to pay back their loading
BREAK_EVEN = NUMBA_LOAD_CPU_S / COMPILED_SAVES_PER_POSED_SCAN_S


class _Bag:
    """What the policy reads of an open bag: messages per topic, from its metadata."""

    def __init__(self, counts):
        self.counts = counts

    def message_counts(self):
        return dict(self.counts)


@pytest.fixture
def restore_kernels(monkeypatch):
    monkeypatch.delenv("SENTINEL_KERNELS", raising=False)
    yield
    kernels.set_default("auto")


def test_the_gain_counts_the_scans_the_map_less_detectors_score():
    deployment, paper = get_profile("deployment"), get_profile("paper")
    long_with_odom = _Bag({"/scan": 6000, "/tf": 6000})
    assert compiled_gain_s(deployment, long_with_odom, False) == pytest.approx(
        6000 * COMPILED_SAVES_PER_POSED_SCAN_S)
    # without odometry on /tf the map-less detectors never score a scan
    assert compiled_gain_s(deployment, _Bag({"/scan": 6000, "/tf_static": 1}), False) == 0.0
    # the paper profile runs no map-less detector
    assert compiled_gain_s(paper, long_with_odom, False) == 0.0
    # a reference map: the map test is always worth compiling
    assert compiled_gain_s(paper, _Bag({"/scan": 10}), True) == float("inf")


@pytest.mark.parametrize(("counts", "expected"), [
    ({"/scan": 6000}, "numpy"),                                   # no odometry
    ({"/scan": int(BREAK_EVEN) - 1, "/tf": 10_000}, "numpy"),     # too short to pay back
    ({"/scan": int(BREAK_EVEN) + 100, "/tf": 10_000}, "background"),
])
def test_the_policy_weighs_the_bag(restore_kernels, counts, expected):
    choice = kernels_for_bag(get_profile("deployment"), _Bag(counts), map_given=False)
    assert choice == expected
    if expected == "numpy":
        assert kernels.backend() == "numpy"
    else:  # the numpy path serves until the kernels are loaded
        assert kernels.loading() or kernels.backend() in ("numba", "numpy")


def test_the_environment_decides_over_the_policy(restore_kernels, monkeypatch):
    monkeypatch.setenv("SENTINEL_KERNELS", "numpy")
    assert kernels_for_bag(get_profile("deployment"), _Bag({"/scan": 9000, "/tf": 9000}),
                           True) == "numpy"
    assert kernels.backend() == "numpy"


_CHILD = """
import sys
from sentinel_slam.cli import main
code = main(sys.argv[1:])
print(code, "numba" in sys.modules)
"""


def test_a_bag_without_odometry_is_scored_without_numba(tmp_path):
    """The shipping profile on a bag without /tf: numba is not even imported (unless the
    environment asks for it), and the CSV is the same on every path."""
    bag = write_scan_bag(tmp_path / "bag", n=20)
    has_numba = importlib.util.find_spec("numba") is not None
    for env in (None, "numpy", *(("numba",) if has_numba else ())):
        environ = {k: v for k, v in os.environ.items() if k != "SENTINEL_KERNELS"}
        if env is not None:
            environ["SENTINEL_KERNELS"] = env
        csv = tmp_path / f"{env}.csv"
        out = subprocess.run([sys.executable, "-c", _CHILD, "score", str(bag), "--csv",
                              str(csv), "--profile", "deployment", "--no-progress"],
                             capture_output=True, text=True, check=True, env=environ)
        code, imported = out.stdout.split()
        assert code == "0"
        assert imported == str(env == "numba")
        assert ("kernels: numba" if env == "numba" else "kernels: numpy path") in out.stderr
        assert csv.read_bytes() == (tmp_path / "None.csv").read_bytes()


def _bag_with_odometry(path, n):
    """/scan (360 beams of a 6 m x 4 m room, 10 Hz) with the robot's odometry on /tf and its
    laser mount on /tf_static: the map-less detectors score every scan."""
    import math

    import numpy as np
    from rosbags.rosbag2 import Writer

    from sentinel_slam.ros import messages as m
    from sentinel_slam.types import Scan, Transform

    beams = 360
    a = -math.pi + np.arange(beams) * (2 * math.pi / beams)
    c, s = np.cos(a), np.sin(a)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 0, 4.0 / c, np.where(c < 0, -2.0 / c, np.inf))
        ty = np.where(s > 0, 1.5 / s, np.where(s < 0, -2.5 / s, np.inf))
    room = np.minimum(tx, ty)
    rng = np.random.default_rng(3)
    t0 = 1_700_000_000_000_000_000
    mount = Transform.from_rpy((0.1, 0.0, 0.2), (0, 0, 0), "base_link", "laser")
    with Writer(path, version=8) as w:
        c_static = w.add_connection("/tf_static", m.MSGTYPES["tf"], typestore=m.TYPESTORE,
                                    offered_qos_profiles=[m.qos_transient_local()])
        c_tf = w.add_connection("/tf", m.MSGTYPES["tf"], typestore=m.TYPESTORE)
        c_scan = w.add_connection("/scan", m.MSGTYPES["scan"], typestore=m.TYPESTORE,
                                  offered_qos_profiles=[m.qos_sensor_data()])
        w.write(c_static, t0, m.serialize(m.transforms_to_tfmsg([mount], t0)))
        for i in range(n):
            t = t0 + 1_000_000 + i * 100_000_000
            base = Transform.from_rpy((1.0, 2.0, 0.0), (0, 0, 0), "odom", "base_link")
            w.write(c_tf, t, m.serialize(m.transforms_to_tfmsg([base], t)))
            r = (room + rng.normal(0.0, 0.01, beams)).astype(np.float32)
            scan = Scan(r, -math.pi, 2 * math.pi / beams, 0.15, 12.0, stamp_ns=t,
                        frame="laser", scan_time=0.1)
            w.write(c_scan, t + 2_000_000, m.serialize(m.scan_to_msg(scan)))
    return path


@needs_numba
def test_a_long_bag_with_odometry_hands_over_to_numba_with_the_same_verdicts(
        tmp_path, restore_kernels):
    """Numba loads beside the numpy path and takes over; whichever scored each scan, the CSV
    is the numpy path's, and the map-less detectors did score."""
    import csv as csvmod

    from sentinel_slam.apps.scoring import score_bag
    from sentinel_slam.core.warmup import warm

    bag = _bag_with_odometry(tmp_path / "bag", int(BREAK_EVEN) + 50)
    params = get_profile("deployment")
    with kernels.use("numpy"):
        ref = score_bag(bag, csv_path=tmp_path / "ref.csv", params=params)
    with kernels.use("numba"):
        warm(params, with_map=False)  # the disk cache filled, as on a machine's second run
    res = score_bag(bag, csv_path=tmp_path / "bg.csv", params=params, kernel_policy=True)
    assert res.kernels.startswith("numpy path")
    assert (tmp_path / "bg.csv").read_bytes() == (tmp_path / "ref.csv").read_bytes()
    assert res.scans == ref.scans == int(BREAK_EVEN) + 50
    with open(tmp_path / "ref.csv", newline="") as f:
        rows = list(csvmod.DictReader(f))
    # flicker judged beams on (nearly) every scan: the odom pose reached the detectors
    assert sum(1 for r in rows if float(r["flicker_judged"] or 0) > 0) > len(rows) // 2
    assert not any("no odom pose" in r["reason"] for r in rows[5:])
