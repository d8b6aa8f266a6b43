"""How crowded a paper workload's swarms are over a whole run: neighbours per agent at evenly
spaced times, counted in numpy from the engine's recorded states.

    python benchmarks/crowd_neighbours.py [--method orca] [--t-end 12000] [--swarms 32] [--records 10]

One batch of the paper workload (tiring.bench: N = 20, r = 0.15, l_r = 1, the paper's c_r for
the method), seeds 0 .. swarms-1, f64, the SPEC start; states recorded ``--records`` times over
the run. Prints for every other record: the mean neighbour count per agent (|p_i - p_j| <= l_r),
the share of agents with more than orca.SMALL_SORT of them, the largest count; then the run's
mean lp3 (ORCA) or brakes (CBC) and lambda.
"""
import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import tiring  # noqa: E402
from tiring import bench  # noqa: E402
from tiring.engine import run_batch  # noqa: E402
from tiring.kernels.avoid.orca import SMALL_SORT  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--method", default="orca")
    ap.add_argument("--t-end", type=float, default=12000.0)
    ap.add_argument("--swarms", type=int, default=32)
    ap.add_argument("--records", type=int, default=10)
    a = ap.parse_args()
    p = tiring.Params(**dict(bench.PAPER_BASE, algorithm=a.method,
                             cautiousness=bench.PAPER_C_R[a.method]),
                      t_end=a.t_end, window=min(2000.0, a.t_end))
    every = max(1, p.n_steps // a.records)
    out = run_batch([p] * a.swarms, list(range(a.swarms)), arch="cpu", precision="f64",
                    record_every=every)
    x = out["positions"]  # [S, T, N, 2]
    for k in range(0, x.shape[1], 2):
        d2 = np.sum((x[:, k, :, None] - x[:, k, None, :]) ** 2, axis=-1)
        count = np.sum(d2 <= p.sensing ** 2, axis=-1) - 1
        print(f"t = {out['times'][k]:7.0f} s: {count.mean():5.2f} neighbours per agent, "
              f"{(count > SMALL_SORT).mean():.2f} with more than {SMALL_SORT}, at most {count.max()}")
    counter = "lp3" if a.method == "orca" else "brakes"
    if counter in out:
        print(f"{counter} per run {np.mean(out[counter]):.4g}; ", end="")
    print(f"lambda {np.mean(out['lam']):.4f}")


if __name__ == "__main__":
    main()
