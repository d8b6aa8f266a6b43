"""Spatial hash (issue 3): agent-steps per second against N, hash and all-pairs.

    python benchmarks/bench_hash.py                      # the README table (a few minutes)
    python benchmarks/bench_hash.py --crossover          # hash vs all-pairs around the crossover
    python benchmarks/bench_hash.py --n 100 10000 --t-end 20 --agents 20000

Workload: ``potential``, sensing 0.5, radius 0.01, S = agents // N swarms per launch (one thread
per swarm), SPEC 5 start (a lattice of spacing 0.5, so about 4 neighbours per agent) and a short run.
Each point is compiled and warmed up first (same shapes), then timed ``--repeat`` times; the best
time is kept (the machine is shared and noisy). Cost is compared in CPU time per agent-step
(process CPU seconds from the end of the first kernel launch to the end of the last, over the
agent-steps in between, so that setup is excluded: less sensitive to other load than wall time;
with 2 busy threads it is about 2x the wall time per agent-step on an idle machine). Prints a markdown table.
"""
import argparse
import time

import numpy as np

import tiring
from tiring import engine


def ring_start(S, N, seed=0, radius=3.716, v0=0.12):
    """Positions and velocities [S, N, 2] on the ring state (SPEC 3), slightly jittered."""
    rng = np.random.default_rng(seed)
    phase = 2 * np.pi * (np.arange(N)[None, :] + rng.uniform(-0.2, 0.2, (S, N))) / N
    pos = radius * np.stack([np.cos(phase), np.sin(phase)], axis=-1)
    vel = v0 * np.stack([-np.sin(phase), np.cos(phase)], axis=-1)
    return pos, vel


def measure(N, mode, *, agents, t_end, repeat, sensing, radius, algorithm="potential",
            cautiousness=1.0, start="lattice"):
    S = max(1, agents // N)
    p = tiring.Params(algorithm=algorithm, n_agents=N, radius=radius, sensing=sensing,
                      cautiousness=cautiousness, t_end=t_end, window=min(t_end, 1.0),
                      neighbours=mode)
    seeds = list(range(S))
    kw = {}
    if start == "ring":
        kw["initial_positions"], kw["initial_velocities"] = ring_start(S, N)
    engine.run_batch([p.replace(t_end=0.1, window=0.0)] * S, seeds, **kw)  # compile, allocate
    best, best_cpu = None, None
    for _ in range(repeat):
        # CPU time between the ends of the first and the last kernel launch (setup excluded)
        marks = []
        out = engine.run_batch([p] * S, seeds, **kw,
                               progress=lambda done, total: marks.append((time.process_time(), done)))
        cpu = (marks[-1][0] - marks[0][0]) / (S * N * (marks[-1][1] - marks[0][1]))
        best = out["wall_seconds"] if best is None else min(best, out["wall_seconds"])
        best_cpu = cpu if best_cpu is None else min(best_cpu, cpu)
    steps = p.n_steps
    return {"N": N, "mode": mode, "S": S, "steps": steps, "seconds": best,
            "rate": S * N * steps / best, "cpu_ns": 1e9 * best_cpu,
            "collisions": int(out["collisions"].sum()), "K": int(out["neighbour_capacity"])}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, nargs="+", default=[20, 100, 1000, 10000])
    ap.add_argument("--agents", type=int, default=20000, help="agents per launch (S = agents // N)")
    ap.add_argument("--t-end", type=float, default=15.0, help="simulated seconds (dt = 0.015)")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--sensing", type=float, default=0.5)
    ap.add_argument("--radius", type=float, default=0.01)
    ap.add_argument("--all-pairs-max", type=int, default=10000,
                    help="largest N also run with all pairs (with a shorter run above 1000)")
    ap.add_argument("--crossover", action="store_true",
                    help="hash and all pairs for N in 20..300 (sets --n)")
    ap.add_argument("--start", choices=("lattice", "ring"), default="lattice",
                    help="SPEC 5 lattice, or agents spread evenly on the ring state (radius 3.716)")
    ap.add_argument("--algorithm", default="potential")
    ap.add_argument("--cautiousness", type=float, default=1.0)
    a = ap.parse_args()
    if a.crossover:
        a.n = [20, 30, 40, 50, 64, 80, 96, 128, 160, 200, 300]
    rows = []
    for N in a.n:
        for mode in ("hash", "all_pairs"):
            if mode == "all_pairs" and N > a.all_pairs_max:
                continue
            t_end = a.t_end
            if mode == "all_pairs" and N > 1000:
                t_end = max(0.3, a.t_end * 1000 / N / 5)  # O(N^2): a short run is enough
            r = measure(N, mode, agents=a.agents, t_end=t_end, repeat=a.repeat,
                        sensing=a.sensing, radius=a.radius, algorithm=a.algorithm,
                        cautiousness=a.cautiousness, start=a.start)
            rows.append(r)
            print(f"# N={N} {mode}: {r['rate']:.3g} agent-steps/s ({r['seconds']:.2f} s), "
                  f"{r['cpu_ns']:.0f} CPU-ns per agent-step", flush=True)
    ref = {r["mode"]: r["cpu_ns"] for r in rows if r["N"] == 100}
    print()
    print(f"{a.algorithm} (c_r {a.cautiousness}), sensing {a.sensing}, radius {a.radius}, "
          f"{a.start} start, ~{a.agents} agents per launch, Taichi CPU "
          f"({tiring.runtime.actual_arch()}), f64, best of {a.repeat}")
    print()
    print("| N | swarms | steps | neighbours | agent-steps/s (wall) | CPU-ns per agent-step | "
          "cost vs N=100 hash |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        rel = r["cpu_ns"] / ref.get("hash", np.nan)
        print(f"| {r['N']} | {r['S']} | {r['steps']} | {r['mode']} | {r['rate']:.3g} | "
              f"{r['cpu_ns']:.0f} | {rel:.2f}x |")


if __name__ == "__main__":
    main()
