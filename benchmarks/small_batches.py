"""CPU seconds per wall second and thread balance of 64-swarm batches (the paper's workloads,
tiring.bench.paper_spec), on this checkout and optionally another one, every thread.

    python benchmarks/small_batches.py [--base /work/wt/base-7d3c453] [--swarms 64]

A batch of fewer than 1024 swarms ran on one thread with Taichi's default splitting of the swarm
loop; CPU-s/s is what the run got from the machine (it cannot pass the cores a loaded machine
leaves it), balance is the CPU time of Taichi's worker threads over the busiest one's (the cores
the launches would keep busy on an idle machine).
"""
import argparse
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
MINE = os.path.dirname(HERE)
sys.path.insert(0, MINE)

from tiring import bench  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", default=None, help="another checkout's root, measured first")
    ap.add_argument("--swarms", type=int, default=bench.SMALL_SWARMS)
    ap.add_argument("--t-end", type=float, default=bench.PAPER_T_END)
    ap.add_argument("--cache", default="/tmp/tiring-bench-cache")
    a = ap.parse_args()
    sides = ([("base", os.path.abspath(a.base))] if a.base else []) + [("mine", MINE)]
    print(f"# {a.swarms} swarms x {a.t_end:g} s, all threads; load {os.getloadavg()[0]:.1f}")
    print(f"{'checkout':<10}{'method':<10}{'start':<6}{'CPU-s/s':>8}{'balance':>8}{'agent-steps/s':>15}")
    for method in bench.PAPER_C_R:
        for start in bench.STARTS:
            for side, root in sides:
                env = {"PYTHONPATH": root, "TI_OFFLINE_CACHE_FILE_PATH": os.path.join(a.cache, side)}
                r = bench.run_worker(bench.paper_spec(method, start, a.swarms, a.t_end), env=env)
                print(f"{side:<10}{method:<10}{start:<6}{r['cpu_per_wall']:>8.2f}"
                      f"{r.get('thread_balance') or float('nan'):>8.2f}{r['agent_steps_per_s']:>15.3g}",
                      flush=True)


if __name__ == "__main__":
    main()
