"""One big swarm, every thread against one: the engine as it is (issue 23 item 3's figures).

    python benchmarks/one_big_swarm.py [--agents 5000,10000] [--methods potential,orca]
        [--steps 300] [--repeats 3] [--rounds 2]

Per N and method, ``tiring.bench.large_spec`` (one swarm from the SPEC start, the paper's c_r,
r = 0.15, l_r = 1, the spatial hash, f64) in a fresh process with TIRING_CPU_THREADS=2 and one
with 1, alternating ``--rounds`` times (the fastest of ``--repeats`` runs inside each process,
the fastest process of each thread count reported). Prints agent-steps per wall and per CPU
second, CPU seconds per wall second, the 2 / 1 thread ratio of wall rates, and whether the two
thread counts gave the same results. The load average is printed: on a shared machine the wall
figures are what the load left.
"""

import argparse
import os
import subprocess
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from tiring import bench  # noqa: E402


def cpu_name():
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True).stdout
        return next(l.split(":", 1)[1].strip() for l in out.splitlines() if l.startswith("Model name"))
    except (OSError, StopIteration):
        return "unknown"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--agents", default="5000,10000")
    ap.add_argument("--methods", default="potential,orca")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--rounds", type=int, default=2)
    a = ap.parse_args()
    print(f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}  CPU {cpu_name()!r}, "
          f"{os.cpu_count()} CPUs, {a.steps} steps, fastest of {a.repeats} x {a.rounds} processes")
    print(f"{'N':>6} {'method':<10}{'threads':>8}{'agent-steps/s':>15}{'per CPU-s':>11}"
          f"{'CPU-s/s':>8}{'load':>6}")
    for n in (int(x) for x in a.agents.split(",")):
        for method in a.methods.split(","):
            spec = bench.large_spec(method, a.steps, n_agents=n, repeats=a.repeats)
            best, loads, results = {}, {}, set()
            for r in range(a.rounds):
                for threads in ((2, 1) if r % 2 == 0 else (1, 2)):
                    x = bench.run_worker(spec, threads=threads)
                    results.add((x["lam_mean"], x["collisions"]))
                    if threads not in best or x["wall_s"] < best[threads]["wall_s"]:
                        best[threads] = x
                        loads[threads] = os.getloadavg()[0]
            for threads in (2, 1):
                x = best[threads]
                print(f"{n:>6} {method:<10}{threads:>8}{x['agent_steps_per_s']:>15.3g}"
                      f"{x['agent_steps_per_cpu_s']:>11.3g}{x['cpu_per_wall']:>8.2f}"
                      f"{loads[threads]:>6.1f}")
            ratio = best[2]["agent_steps_per_s"] / best[1]["agent_steps_per_s"]
            print(f"{'':>6} {method:<10}2 threads / 1: {ratio:.2f}x wall; same results: "
                  f"{len(results) == 1}")


if __name__ == "__main__":
    main()
