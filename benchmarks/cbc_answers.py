"""CBC's held agents answered in-process or in child processes: quick-paper's cbc N = 40 cell.

    python benchmarks/cbc_answers.py 1200 inline
    python benchmarks/cbc_answers.py 1200 child [CAUT_INDICES] [--agents N]

One process per mode (run them one after the other; nothing else running): the cell's 24 c_r x
10 seeds (r = 0.15, l_r = 1), t_end shortened to the first argument (window min(2000, t_end/2)),
on every thread; CAUT_INDICES (e.g. 16,17, or "all") keeps only those c_r; ``--agents 20`` takes
quick-paper's N = 20 cell at the same r and l_r instead. Prints the wall time, this
process's CPU seconds, OSQP's seconds (summed over wherever it ran), the time the engine spent
waiting for a child's answer, and the fallbacks, brakes and the sum of lambda: they must be the
same in both modes (``tiring.osqp_worker``).
"""
import argparse
import os
import resource
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from tiring import cbc_stage, engine, grid as G, osqp_worker  # noqa: E402
from tiring.params import Params  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("t_end", type=float)
    ap.add_argument("mode", choices=("inline", "child"))
    ap.add_argument("caut", nargs="?", default="all", help="c_r indices, e.g. 16,17 (default all)")
    ap.add_argument("--agents", type=int, default=40)
    a = ap.parse_args()
    t_end, mode, n_agents = a.t_end, a.mode, a.agents
    pick = None if a.caut == "all" else [int(x) for x in a.caut.split(",")]
    cbc_stage.OSQP_IN_CHILD = mode == "child"
    g = G.load("quick-paper")
    a = g.algorithms.index("cbc")
    params, seeds = [], []
    for ci, c in enumerate(g.cautiousness[a].tolist()):
        if pick and ci not in pick:
            continue
        params += [Params(algorithm="cbc", n_agents=n_agents, radius=0.15, sensing=1.0,
                          cautiousness=c, t_end=t_end, window=min(2000.0, t_end / 2))] * 10
        seeds += list(range(10))
    blocked = [0.0, 0]
    wait = osqp_worker.Worker.wait

    def timed(self, timeout):
        t0 = time.perf_counter()
        wait(self, timeout)
        blocked[0] += time.perf_counter() - t0
        blocked[1] += 1

    osqp_worker.Worker.wait = timed
    r0 = resource.getrusage(resource.RUSAGE_SELF)
    t0 = time.perf_counter()
    out = engine.run_batch(params, seeds)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_SELF)
    cpu = r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime
    print(f"{mode} N={n_agents} t_end={t_end}: wall {wall:.1f} s, this process {cpu:.1f} CPU-s, "
          f"OSQP {out['osqp_seconds']:.1f} s, waited {blocked[0]:.1f} s in {blocked[1]} waits, "
          f"fallbacks {int(out['fallbacks'].sum())}, brakes {int(out['brakes'].sum())}, "
          f"sum of lambda {np.sum(out['lam']):.17g}", flush=True)


if __name__ == "__main__":
    main()
