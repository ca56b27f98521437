"""A planted phantom wall: the raw map shows it; the gated map does not when the gate rejects.

The plant, in a clean short run: from scan K0 a glass sheet with a mirror patch is held around
the robot. Most beams pass through the glass and return nothing (+inf, as behind the paper's
acrylic sheets); the beams looking south (world direction within 60 deg of -y) return a mirror
ghost: a wall 0.4 m behind the real south wall (y = -0.4 m), where nothing can ever clear it.
Case "caught": the sheet blocks every beam for the first 8 scans (the gate goes to REJECT) and
then shows the ghost, while the scans stay poor enough for the gate to stay in REJECT. Case
"missed": the ghost shows from the first scan; then the scan keeps a third of its beams, R_geo
stays near 0.6 and the paper's gate only degrades it, so the ghost reaches the map (with noise).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from sentinel_slam.paper.evaluation.occupancy import dilate
from sentinel_slam.paper.evaluation.run import evaluate_simulated
from sentinel_slam.paper.evaluation.streams import scan_verdicts
from sentinel_slam.types import GateState

from .conftest import short_task

K0, K1 = 30, 58          # planted scans
BLACKOUT = 8             # scans with no return at all before the ghost shows (case "caught")
Y_GHOST = -0.4


def _ghost_ranges(scan, pose) -> np.ndarray:
    dy = np.sin(pose.yaw + scan.angles())
    r = np.full(scan.ranges.shape, np.inf, np.float32)
    south = dy < -0.5
    r[south] = (pose.y - Y_GHOST) / -dy[south]
    return r


def _plant(run, blackout: int):
    scans = list(run.scans)
    for k in range(K0, K1):
        if k < K0 + blackout:
            r = np.full(scans[k].ranges.shape, np.inf, np.float32)
        else:
            r = _ghost_ranges(scans[k], run.scan_poses[k])
        scans[k] = dataclasses.replace(scans[k], ranges=r)
    return dataclasses.replace(run, scans=scans)


def _ghost_phantoms(ev, stream: str) -> int:
    """Phantom cells of `stream`'s map behind the south wall (where only the ghost lies)."""
    s = ev.streams[stream]
    phantom = s.counts.occupied() & ~dilate(ev.truth_map, 1)
    yc = ev.grid.y0 + (np.arange(ev.grid.ny) + 0.5) * ev.grid.resolution_m
    return int(phantom[yc < Y_GHOST / 2].sum())


@pytest.fixture(scope="module")
def caught(clean_run, reference, paper):
    run = _plant(clean_run, BLACKOUT)
    task = short_task(paper, streams=("raw", "gated", "odometry"))
    return run, scan_verdicts(run, paper), evaluate_simulated(task, run, reference, True)


def test_planted_ghost_is_in_the_raw_map_only_when_the_gate_rejects(caught, clean_eval):
    _, verdicts, ev = caught
    gates = [v.gate for v in verdicts]
    # Precondition (the paper's gate on these scans): REJECT before the ghost shows and for
    # every ghost scan (R stays <= 0.6: a third of the beams valid, no camera comparison).
    assert gates[K0 - 1] is GateState.PASS
    assert all(g is GateState.REJECT for g in gates[K0 + BLACKOUT - 1:K1])
    # The raw map holds the ghost wall; the gated map holds none of it.
    assert _ghost_phantoms(ev, "raw") >= 10
    assert _ghost_phantoms(ev, "gated") == 0
    assert ev.streams["gated"].quality.phantom_cells < ev.streams["raw"].quality.phantom_cells
    # Without the plant neither map has a phantom there.
    assert _ghost_phantoms(clean_eval, "raw") == 0
    # The rejected scans left the pose on odometry, the ghost scans did not match the map.
    st = ev.streams["gated"].localisation.status
    assert (st[K0 + BLACKOUT:K1] != 0).all()


def test_a_ghost_the_gate_only_degrades_reaches_the_map(clean_run, reference, paper):
    run = _plant(clean_run, blackout=0)
    gates = [v.gate for v in scan_verdicts(run, paper)]
    assert GateState.REJECT not in gates[K0:K1]
    # The first ghost scans may still pass on the R_cross held from before (5 Hz depth).
    assert all(g is GateState.DEGRADED for g in gates[K0 + 2:K1])
    ev = evaluate_simulated(short_task(paper, streams=("raw", "gated")), run, reference, True)
    # The paper's gate adds 5 cm noise to the ghost instead of removing it.
    assert _ghost_phantoms(ev, "raw") >= 10
    assert _ghost_phantoms(ev, "gated") >= 10
