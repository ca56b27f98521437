"""The gate replayed over many sequences at once (core/rescoring) against stepping the Gate.

    .venv/bin/python benchmarks/bench_rescoring.py [--sequences 420] [--frames 1000]

The sensitivity sweep's shape on a real recording: one R sequence per grid setting (420 = 7
alpha x 5 limits x 12 gate settings) over one recording's verdicts, R in bursts so REJECT is
entered and left often. Times `replay_gate` (best of 5) and a loop stepping one `Gate` per
sequence (once), checks they agree, and prints the load beside the times.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from sentinel_slam.core.gate import Gate
from sentinel_slam.core.rescoring import gate_codes, replay_gate
from sentinel_slam.params import GateParams


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sequences", type=int, default=420)
    ap.add_argument("--frames", type=int, default=1000)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    s_n, t_n = args.sequences, args.frames
    r = np.repeat(rng.random((s_n, t_n // 8 + 1)), 8, axis=1)[:, :t_n] ** 2
    pa = rng.choice([0.5, 0.6, 0.7, 0.8], s_n)
    rb = rng.choice([0.2, 0.3, 0.4], s_n)
    counts = np.tile([5, 10], (t_n, 1))
    best = np.inf
    for _ in range(5):
        t0 = time.perf_counter()
        got = replay_gate(r, pa, rb, counts)
        best = min(best, time.perf_counter() - t0)
    t0 = time.perf_counter()
    ref = np.empty_like(got)
    for i in range(s_n):
        gate = Gate(GateParams(pass_above=float(pa[i]), reject_below=float(rb[i])))
        ref[i] = gate_codes([gate.step(x) for x in r[i].tolist()])
    loop = time.perf_counter() - t0
    assert np.array_equal(got, ref)
    episodes = int(np.count_nonzero(np.diff((got == 2).astype(np.int8), axis=1) == 1))
    print(f"load {os.getloadavg()[0]:.2f}; {s_n} sequences x {t_n} frames, {episodes} REJECT "
          f"entries: replay_gate {1e3 * best:.1f} ms (best of 5), Gate.step loop "
          f"{1e3 * loop:.0f} ms; states identical")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
