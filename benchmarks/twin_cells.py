"""A grid's tasks that hold twin runs (tiring/twins.py), run through sweep.run_task and compared
with a store of the same grid made without them.

    python benchmarks/twin_cells.py [--grid quick-paper] [--store results/quick-paper-zen5-b4e1ea6.zarr]

Runs every task whose runs have twins (for quick-paper: the 16 l_r = 0 cells and the 4 cells of
r = 0.25, l_r = 1/3 < 2r, 4 800 runs of which 200 distinct, at paper length) as a sweep runs it,
and checks every value against the store, bit for bit. Prints each task's wall time, the runs it simulated, and the mismatches (none
expected).
"""
import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import tiring  # noqa: E402
from tiring import grid, sweep, twins  # noqa: E402


def task_runs(g, task):
    """(runs, distinct runs) of a task."""
    ps, seeds = sweep.task_runs(sweep.task_payload(g, task, "cpu", "f64"))
    return len(ps), len(twins.distinct(ps, seeds)[0])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grid", default="quick-paper")
    ap.add_argument("--store", default="results/quick-paper-zen5-b4e1ea6.zarr")
    a = ap.parse_args()
    g = grid.load(a.grid)
    ds = tiring.open_results(a.store).load()
    t0, bad, runs, simulated = time.time(), [], 0, 0
    for task in g.tasks():
        n, distinct = task_runs(g, task)
        if distinct == n:
            continue
        w = time.time()
        vals = sweep.run_task(sweep.task_payload(g, task, "cpu", "f64"))["values"]
        for ci, (r, l) in enumerate(task.cells):
            ref = ds.sel(algorithm=task.algorithm, n_agents=int(g.n_agents[task.m]),
                         radius=float(g.radius[r]), sensing=float(g.sensing[l]))
            for m, v in vals.items():
                if m in ref and not np.array_equal(v[ci], ref[m].values, equal_nan=True):
                    bad.append((task.algorithm, float(g.radius[r]), float(g.sensing[l]), m))
        runs, simulated = runs + n, simulated + distinct
        print(f"{task.algorithm:>10} N={int(g.n_agents[task.m])} cells {task.cells}: {distinct} of "
              f"{n} runs simulated, {time.time() - w:.1f} s", flush=True)
    print(f"{simulated} of {runs} runs simulated, {time.time() - t0:.0f} s; mismatches: {bad or 'none'}")


if __name__ == "__main__":
    main()
