"""What the sensitivity sweep adds to `sentinel experiment`.

    .venv/bin/python benchmarks/bench_sensitivity.py [--data DIR] [--repeat 10]

Simulates one 60 s arena run per condition (5 runs) and scores it as the experiment does, then
times the three parts the sweep adds:

- per run, in the workers: the dispersion and gate-count columns (`sim_columns`);
- once: the grid sweep over the verdicts (`sweep`), for these 5 runs (3,000 scans) and for the
  rows repeated `--repeat` times (the full experiment's 50 runs = 30,000 scans);
- once: reading and scoring the real recordings (``$SENTINEL_REAL_DATA`` or ``--data``) with
  both families' profiles (`rows_from_bag`).

Prints the times and the resulting estimate for the default experiment (10 trials).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

from sentinel_slam.paper.analysis import sensitivity as sens  # noqa: E402
from sentinel_slam.paper.analysis.table import concat_tables  # noqa: E402
from sentinel_slam.paper.experiment import (  # noqa: E402
    ARENA,
    CONDITIONS,
    RunTask,
    run_one,
    sweep_families,
)
from sentinel_slam.params import get_profile  # noqa: E402


def data_dir(arg: str | None) -> Path:
    if arg:
        return Path(arg)
    env = os.environ.get("SENTINEL_REAL_DATA")
    return Path(env) if env else REPO.parent / "shared" / "data" / "real"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", default=None)
    ap.add_argument("--repeat", type=int, default=10)
    args = ap.parse_args()
    params = get_profile("paper")
    fams = sweep_families(params)
    outs, t_cols = [], []
    for cond in CONDITIONS:
        task = RunTask(ARENA, cond, 0, 0, None, params, sweep=fams)
        out = run_one(task)
        outs.append(out)
        # run_one timed the columns it built: wall clock and this process's CPU time
        t_cols.append((out.info["sweep_s"], out.info["sweep_cpu_s"]))
    table = concat_tables([o.table for o in outs])

    def families(tbl, outputs, repeat):
        doc = {}
        for i, q in enumerate(fams):
            cols = {k: np.concatenate([o.info["sweep"][i][k] for o in outputs]
                                      * repeat) for k in ("q", "n_valid", "counts")}
            rows = sens.rows_from_experiment(tbl, cols, q, own_run=q == params)
            doc[q.profile_label] = (q, rows, {})
        return doc

    def timed(fn):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        return time.perf_counter() - t0, time.process_time() - c0

    t_small = timed(lambda: sens.sweep(families(table, outs, 1)))
    big = concat_tables([dataclasses.replace(
        table, trial=table.trial + 100 * k) for k in range(args.repeat)])
    t_big = timed(lambda: sens.sweep(families(big, outs, args.repeat)))
    root = data_dir(args.data)
    t_real = None
    if root.is_dir():
        t_real = timed(lambda: [sens.rows_from_bag(path, q, b) for q in fams
                                for b, path in sens.real_recordings(root).items()])
    per_run = np.mean(np.array(t_cols), axis=0)
    cores = max(1, len(os.sched_getaffinity(0)))
    print(f"load: {os.getloadavg()[0]:.2f}   (times: wall clock / CPU time of this process)")
    print(f"sim_columns per 60 s run: {1e3 * per_run[0]:.0f} / {1e3 * per_run[1]:.0f} ms "
          f"(x 50 runs: {50 * per_run[1]:.1f} s CPU)")
    print(f"sweep over {len(table)} verdicts: {t_small[0]:.2f} / {t_small[1]:.2f} s; over "
          f"{len(big)}: {t_big[0]:.2f} / {t_big[1]:.2f} s")
    if t_real is None:
        print(f"real recordings: not found under {root}")
    else:
        print(f"real recordings, both families: {t_real[0]:.2f} / {t_real[1]:.2f} s")
    for k, what in ((0, "wall clock at this load"), (1, "CPU time (an idle machine)")):
        total = 50 * per_run[k] / cores + t_big[k] + (0.0 if t_real is None else t_real[k])
        print(f"added to the default experiment on {cores} cores, {what}: {total:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
