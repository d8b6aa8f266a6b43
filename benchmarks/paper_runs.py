"""Whole paper-length runs: per method, 128 simulations in one engine batch (one sweep task),
r {0.08, 0.15} x l_r {0.5, 1} x 8 c_r (the registry's spacing over the method's range) x 4 seeds,
N = 20, t_end the method's default (32000 s potential and gyro, 12000 s cbc and orca), f64.

    python benchmarks/paper_runs.py [--methods potential,gyro,cbc,orca] [--base CHECKOUT]

Each method runs in a fresh process (PYTHONPATH = the checkout; its own Taichi cache directory);
compile time is excluded (a 2-step warm-up of the same batch). Prints seconds per simulation,
agent-steps per wall and per CPU second, CPU seconds per wall second, and the implied wall time of
the `quick-paper` preset (the `quick` grid at the paper's run lengths): every quick simulation costed at its method's
measured rate (N = 5 .. 40 costed per agent-step like N = 20: an estimate), at the wall rates as
measured and at the per-CPU-second rates times the core count (an idle machine).
"""
import argparse
import json
import os
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
MINE = os.path.dirname(HERE)

WORKER = r'''
import json, os, resource, sys, time
import numpy as np
import tiring
from tiring import grid as g
method = sys.argv[1]
plist, seeds = [], []
caut = g._default_cautiousness(method, 8)
for r in (0.08, 0.15):
    for l_r in (0.5, 1.0):
        for c in caut:
            for seed in range(4):
                plist.append(tiring.Params(algorithm=method, radius=r, sensing=l_r,
                                           cautiousness=float(c)))
                seeds.append(seed)
warm = [p.replace(t_end=2 * p.time_step, window=p.time_step) for p in plist]
tiring.run_batch(warm, seeds, precision="f64")
r0 = resource.getrusage(resource.RUSAGE_SELF); t0 = time.perf_counter()
out = tiring.run_batch(plist, seeds, precision="f64")
wall = time.perf_counter() - t0; r1 = resource.getrusage(resource.RUSAGE_SELF)
cpu = r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime
steps = sum(p.n_steps * p.n_agents for p in plist)
print(json.dumps({"method": method, "simulations": len(plist), "wall_s": wall, "cpu_s": cpu,
                  "s_per_simulation": wall / len(plist), "agent_steps_per_s": steps / wall,
                  "agent_steps_per_cpu_s": steps / cpu, "cpu_per_wall": cpu / wall,
                  "lam_mean": float(np.mean(out["lam"]))}))
'''


def quick_hours(rates: dict) -> float:
    """Wall hours of the quick grid at paper run lengths, from agent-steps/s per method."""
    sys.path.insert(0, MINE)
    from tiring import grid as g

    grid = g.load("quick-paper")  # quick's axes at the paper's run lengths
    total = 0.0
    for task in grid.tasks():
        if task.algorithm not in rates:
            continue
        N = int(grid.n_agents[task.m])
        for r, l in task.cells:
            p = grid.base_params(task.algorithm, N, float(grid.radius[r]), float(grid.sensing[l]))
            total += grid.cell_simulations(task.a) * N * p.n_steps / rates[task.algorithm]
    return total / 3600


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--methods", default="potential,gyro,cbc,orca")
    ap.add_argument("--base", default=MINE, help="the checkout to measure (default: this one)")
    ap.add_argument("--cache", default="/tmp/tiring-bench-cache")
    a = ap.parse_args()
    root = os.path.abspath(a.base)
    env = dict(os.environ, PYTHONPATH=root,
               TI_OFFLINE_CACHE_FILE_PATH=os.path.join(a.cache, "mine" if root == MINE else "base"))
    rates, cpu_rates = {}, {}
    print(f"# {root}  {time.strftime('%Y-%m-%d %H:%M')}  load {os.getloadavg()[0]:.1f}", flush=True)
    for m in a.methods.split(","):
        p = subprocess.run([sys.executable, "-c", WORKER, m], env=env, capture_output=True, text=True)
        lines = [x for x in p.stdout.splitlines() if x.startswith("{")]
        if p.returncode or not lines:
            sys.exit(f"{m}: worker failed: {p.stderr[-2000:]}")
        row = json.loads(lines[-1])
        rates[m] = row["agent_steps_per_s"]
        cpu_rates[m] = row["agent_steps_per_cpu_s"]
        print(f"{m:<10} {row['s_per_simulation']:.3f} s/simulation  {row['agent_steps_per_s']:.3g} "
              f"agent-steps/s  {row['agent_steps_per_cpu_s']:.3g} per CPU-s  "
              f"{row['cpu_per_wall']:.2f} CPU-s/s  ({row['wall_s']:.0f} s for "
              f"{row['simulations']})", flush=True)
    if set(rates) == {"potential", "gyro", "cbc", "orca"}:
        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
        print(f"quick-paper (quick at paper run lengths): {quick_hours(rates):.2f} h at the measured wall rates; "
              f"{quick_hours({m: r * cores for m, r in cpu_rates.items()}):.2f} h on {cores} idle "
              f"cores (per-CPU-second rates x {cores})", flush=True)


if __name__ == "__main__":
    main()
