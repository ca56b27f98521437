"""The map-less detectors see the same scans and poses through a bag as in memory.

`sentinel score` reads the laser's odom pose from the bag's TF (the EKF's odom -> base_link and
the base_link -> laser mount); the benchmark and the evaluation feed the simulator's EKF in
memory. Both must flag the same beams up to what the pose sources themselves differ by (the
bag path extrapolates the latest 50 Hz odom sample with its finite-difference twist, the
in-memory path interpolates the EKF at the scan's stamp)."""

from __future__ import annotations

import numpy as np
import pytest

from sentinel_slam.params import get_profile
from sentinel_slam.ros.odom_feed import OdomFeed
from sentinel_slam.types import Transform

MAPLESS = ("evidence", "mirror", "flicker")


class _Recorder:
    def __init__(self) -> None:
        self.mounts: list[Transform] = []
        self.poses: list = []

    def set_mount(self, tr: Transform) -> None:
        self.mounts.append(tr)

    def feed_pose(self, pose, v, w, frame) -> None:
        self.poses.append((pose, v, w, frame))


def _tr(parent: str, child: str, x: float) -> Transform:
    m = np.eye(4)
    m[0, 3] = x
    return Transform(m, parent, child)


def test_the_mount_is_the_scans_frame_not_another_child_of_the_base():
    """base_link carries a laser and a camera: the laser must not be put where the camera is
    (the camera's static edge arriving last used to win)."""
    eng = _Recorder()
    feed = OdomFeed(eng)
    feed.on_tf([(0, _tr("base_link", "laser", 0.0)), (0, _tr("base_link", "camera_link", 0.09)),
                (0, _tr("camera_link", "camera_optical", 0.0))], static=True)
    feed.on_tf([(10, _tr("odom", "base_link", 1.0))])
    assert eng.mounts == []                        # two children: which is the laser is unknown
    feed.set_laser_frame("/laser")
    assert [t.source for t in eng.mounts] == ["laser"]
    assert eng.mounts[-1].matrix[0, 3] == 0.0
    feed.set_laser_frame("camera_optical")         # a chain through another frame is resolved
    assert eng.mounts[-1].matrix[0, 3] == pytest.approx(0.09)


def test_a_single_child_of_the_base_is_the_mount_without_the_scans_frame():
    eng = _Recorder()
    feed = OdomFeed(eng)
    feed.on_tf([(0, _tr("base_link", "laser", 0.05))], static=True)
    feed.on_tf([(10, _tr("odom", "base_link", 1.0))])
    assert len(eng.mounts) == 1
    assert eng.mounts[0].matrix[0, 3] == pytest.approx(0.05)
    assert eng.poses[0][3] == "odom"


def test_bag_path_and_in_memory_flag_the_same_beams_on_a_clean_run(tmp_path):
    """A clean arena run with the depth camera (so base_link has a laser and a camera child),
    scored through the bag with the shipping profile plus the three detectors, against the
    in-memory feed of the same run: per detector, the flagged shares agree within 0.1
    percentage points of valid beams and the beams flagged by one path only are under 0.2 %
    of the valid beams (the mount bug put them at 0.8 %, the shares at 1.4 % vs 0.6 %)."""
    from sentinel_slam.apps.scoring import score_bag
    from sentinel_slam.paper.analysis.mapless import mapless_params, run_contexts, run_detectors
    from sentinel_slam.sim import simulate_run, write_bag
    from sentinel_slam.sim.world import builtin_world

    run = simulate_run(builtin_world("arena", "clean").with_duration(20.0), 0, 0)
    bag = write_bag(run, tmp_path / "clean")
    p = mapless_params(get_profile("deployment"))
    got: list = []
    score_bag(bag, None, p, on_verdict=got.append, progress=False, lidar_only=True)
    scans = [v for v in got if v.scan is not None]
    assert len(scans) == len(run.scans)
    mem, _, _ = run_detectors(run_contexts(run, p), p)
    valid = np.vstack([np.isfinite(s.ranges) & (s.ranges > 0.05) & (s.ranges < 12.0)
                       for s in run.scans])
    nv = int(valid.sum())
    union_bag = np.zeros_like(valid)
    union_mem = np.zeros_like(valid)
    for name in MAPLESS:
        fb = np.vstack([v.detection[name].flags if v.detection[name].flags is not None
                        else np.zeros(v.n_beams, bool) for v in scans])
        fm = mem[name]
        union_bag |= fb
        union_mem |= fm
        assert abs(int(fb.sum()) - int(fm.sum())) / nv < 1e-3, name
        assert int((fb ^ fm).sum()) / nv < 2e-3, name
    # and what the CSV calls masked is that union
    masked = sum(v.n_masked for v in scans)
    assert masked == int((union_bag & valid).sum())
    assert masked / nv < 0.01
