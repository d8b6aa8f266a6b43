"""A batch of a few big swarms (potential, the paper's c_r, r = 0.15, l_r = 1, the SPEC start, the
spatial hash, 1 000 steps), on this checkout and optionally another one, every thread: wall
time, CPU seconds per wall second and agent-steps per second (compile excluded: a 2-step warm-up
of the same batch). One swarm runs the split step; 2 or more run one swarm per thread.

    python benchmarks/few_big_swarms.py [--base CHECKOUT] [--swarms 2 4] [--agents 5000]
"""
import argparse
import os

import checkout_worker

MINE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

WORKER = r'''
import sys
S, N = int(sys.argv[1]), int(sys.argv[2])
p = tiring.Params(algorithm="potential", n_agents=N, radius=0.15, sensing=1.0, cautiousness=0.286,
                  t_end=15.0, window=5.0)
out, wall, cpu = timed_batch([p] * S, list(range(S)))
print(f"{S} x {N} ({out['neighbour_mode']}): wall {wall:.2f} s, {cpu / wall:.2f} CPU-s/s, "
      f"{S * N * p.n_steps / wall:.3g} agent-steps/s, lam {out['lam'].tolist()}")
'''


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--base", default=None, help="another checkout, run first")
    ap.add_argument("--swarms", type=int, nargs="+", default=[2, 4])
    ap.add_argument("--agents", type=int, default=5000)
    a = ap.parse_args()
    for S in a.swarms:
        for name, path in ([("base", a.base)] if a.base else []) + [("this", MINE)]:
            print(f"{name}: {checkout_worker.run(path, WORKER, S, a.agents)}", flush=True)


if __name__ == "__main__":
    main()
