"""Taichi's fast_math on and off: the paper's workloads in agent-steps per CPU second.

    TIRING_CPU_THREADS=1 python benchmarks/fast_math.py on potential,gyro,orca,cbc
    TIRING_CPU_THREADS=1 python benchmarks/fast_math.py off potential,gyro,orca,cbc

One process per setting (ti.init runs once): each method from the SPEC start and from the ring
(tiring.bench.paper_spec: N = 20, r = 0.15, l_r = 1, the paper's c_r), 128 swarms x 100 s, f64,
the fastest of 3 runs after a compile run, and the mean lambda. fast_math = False keeps every
floating-point operation IEEE-exact (no reassociation, no fused multiply-adds), which would make
results the same bits on every CPU (README "Reproducibility"); tiring runs with it on.
"""
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import tiring  # noqa: E402
from tiring import bench, runtime  # noqa: E402

SWARMS, T_END, REPEATS = 128, 100.0, 3


def main(setting, methods):
    fast = {"on": True, "off": False}[setting]
    engine_kwargs = runtime.init_kwargs

    def init_kwargs(ti, arch, precision):  # the one ti.init's arguments, with fast_math set
        return dict(engine_kwargs(ti, arch, precision), fast_math=fast)

    runtime.init_kwargs = init_kwargs
    for method in methods.split(","):
        for start in ("spec", "ring"):
            p = tiring.Params(**bench.paper_spec(method, start, SWARMS, T_END)["params"])
            init = {}
            if start == "ring":
                init["initial_positions"], init["initial_velocities"] = bench.ring_start(SWARMS, p.n_agents)
            tiring.simulate(p.replace(t_end=1.0, window=0.5), range(SWARMS), precision="f64", **init)
            best = float("inf")
            for _ in range(REPEATS):
                c0 = time.process_time()
                res = tiring.simulate(p, range(SWARMS), precision="f64", **init)
                best = min(best, time.process_time() - c0)
            rate = SWARMS * p.n_agents * p.n_steps / best
            print(f"fast_math {setting} {method} {start}: {rate:.3g} agent-steps per CPU second, "
                  f"lambda {np.mean(res.lam):.6f}", flush=True)


if __name__ == "__main__":
    main(*sys.argv[1:3])
