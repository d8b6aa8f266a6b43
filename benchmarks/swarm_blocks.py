"""A sweep task's batch with two sizes of the swarm loops' blocks (``tiring.runtime.swarm_block``),
alternating in one process: wall time, CPU-s per wall second, and whether the results are the same.

    python benchmarks/swarm_blocks.py --method potential --t-end 8000 [--blocks 16,8] [--rounds 3]

The batch is one quick-paper cell (24 c_r x 10 seeds = 240 swarms, N = 20, r = 0.15, l_r = 1, f64,
every thread), run to ``--t-end`` seconds (window: the last half). Taichi's pool hands the blocks
out one at a time, so a batch of 15 blocks of 16 on 2 threads leaves one thread idle for about a
block at the end of every launch; blocks of 8 give 30. Each block size gets its own state (the
other one marked busy, ``engine.swarm_state``), so every kernel is compiled once per size, in a
first run left out of the timing.
"""

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import tiring  # noqa: E402
from tiring import grid as G, runtime  # noqa: E402
from tiring.kernels import cache  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--method", default="potential")
    ap.add_argument("--t-end", type=float, default=8000.0)
    ap.add_argument("--blocks", default="16,8")
    ap.add_argument("--rounds", type=int, default=3)
    a = ap.parse_args()
    blocks = [int(b) for b in a.blocks.split(",")]
    g = G.load("quick-paper")
    cauts = g.cautiousness[g.algorithms.index(a.method)].tolist()
    params, seeds = [], []
    for c in cauts:
        params += [tiring.Params(algorithm=a.method, n_agents=20, radius=0.15, sensing=1.0,
                                 cautiousness=c, t_end=a.t_end, window=a.t_end / 2)] * 10
        seeds += list(range(10))
    states = {}  # block -> the state built with it

    def run(block):
        for b, st in states.items():
            st.busy = b != block
        runtime.SWARM_BLOCK = block
        t0, c0 = time.perf_counter(), time.process_time()
        out = tiring.run_batch(params, seeds)
        wall, used = time.perf_counter() - t0, time.process_time() - c0
        if block not in states:
            states[block] = next(s for k, s in cache._states.items()
                                 if s not in states.values() and s.S == len(params))
        return out, wall, used

    outs = {}
    for b in blocks:  # compile, and check the block size the state took
        outs[b] = run(b)[0]
        print(f"block {b}: state swarm_block {states[b].swarm_block}", flush=True)
    for k in range(a.rounds):
        for b in blocks if k % 2 == 0 else blocks[::-1]:
            out, wall, used = run(b)
            same = all(np.array_equal(out[m], outs[blocks[0]][m], equal_nan=True)
                       for m in ("lam", "fatness", "collisions", "min_distance"))
            print(f"round {k} block {b}: wall {wall:.2f} s, {used / wall:.2f} CPU-s per wall s, "
                  f"same results {same}", flush=True)


if __name__ == "__main__":
    main()
