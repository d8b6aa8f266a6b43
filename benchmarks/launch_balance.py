"""Launches of several batch sizes alternating in one process: wall seconds per swarm and CPU-s
per wall second (how much of the threads a launch leaves idle).

    python benchmarks/launch_balance.py --sizes 240,480 --t-end 2000 --rounds 8 [--same 0.5]

Each batch is potential, N = 20, r = 0.15, l_r = 1 (quick-paper's cell), swarm i at c_r index
i mod 24 of 24 in [0, 1] and seed i // 24 (``--same C``: every swarm c_r = C, seed 0, so that
they all cost the same), run to ``--t-end`` seconds (window: the last half), f64, every thread.
A batch of 240 swarms is one quick-paper task: 15 blocks of 16 swarms (``runtime.swarm_block``);
480 is two of them in one launch (``tiring.sweep._launch_groups`` on 2 threads). Each size is
run once short first (compiling its state's kernels) and left out. Prints one line per run,
then per size the median and fastest wall seconds per swarm and the median CPU-s per wall second.
"""

import argparse
import os
import statistics
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import tiring  # noqa: E402


def batch(S: int, t_end: float, same):
    cauts = np.linspace(0.0, 1.0, 24)
    params = [tiring.Params(algorithm="potential", n_agents=20, radius=0.15, sensing=1.0,
                            cautiousness=float(cauts[i % 24]) if same is None else same,
                            t_end=t_end, window=t_end / 2) for i in range(S)]
    seeds = [i // 24 if same is None else 0 for i in range(S)]
    return params, seeds


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="240,480")
    ap.add_argument("--t-end", type=float, default=2000.0)
    ap.add_argument("--rounds", type=int, default=8)
    ap.add_argument("--same", type=float, default=None)
    a = ap.parse_args()
    sizes = [int(x) for x in a.sizes.split(",")]
    for S in sizes:
        tiring.run_batch(*batch(S, 50.0, a.same))
    runs = {S: [] for S in sizes}
    for k in range(a.rounds):
        for S in sizes if k % 2 == 0 else sizes[::-1]:
            t0, c0 = time.perf_counter(), time.process_time()
            tiring.run_batch(*batch(S, a.t_end, a.same))
            wall, used = time.perf_counter() - t0, time.process_time() - c0
            runs[S].append((wall / S, used / wall))
            print(f"round {k} S {S}: wall {wall:.2f} s, per swarm {wall / S * 1000:.2f} ms, "
                  f"{used / wall:.3f} CPU-s per wall s", flush=True)
    for S, r in runs.items():
        print(f"S {S}: per swarm median {statistics.median(x for x, _ in r) * 1000:.2f} ms, "
              f"fastest {min(x for x, _ in r) * 1000:.2f} ms, "
              f"CPU-s per wall s median {statistics.median(y for _, y in r):.3f}")


if __name__ == "__main__":
    main()
