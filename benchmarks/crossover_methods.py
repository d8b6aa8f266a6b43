"""Spatial hash against all pairs, per method, from the SPEC start (the paper's runs start there):
the neighbour mode ``neighbours = "auto"`` should take for each method and N (tiring.memory).

    python benchmarks/crossover_methods.py [--methods orca,cbc] [--n 30 40 48 64] [--t-end 1000]

Each (method, N) runs one batch of 8 c_r values (the registry's spacing over the method's range)
x 4 seeds at r = 0.15, l_r = 1 (Figure 7's cell), f64, once with ``neighbours="hash"`` and once
with ``"all_pairs"``, each in a fresh process (compile excluded: a 2-step warm-up of the same
batch). Prints agent-steps per CPU second of each mode, all pairs over hash, and whether every
metric of the two runs is bit for bit the same (it must be: the modes find the same neighbour
sets and collision pairs in the same order).
"""
import argparse
import json
import os

import checkout_worker

MINE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

WORKER = r'''
import json, sys
import numpy as np
from tiring import grid as g
method, N, mode, t_end = sys.argv[1], int(sys.argv[2]), sys.argv[3], float(sys.argv[4])
plist, seeds = [], []
for c in g._default_cautiousness(method, 8):
    for seed in range(4):
        plist.append(tiring.Params(algorithm=method, n_agents=N, radius=0.15, sensing=1.0,
                                   cautiousness=float(c), neighbours=mode, t_end=t_end,
                                   window=min(t_end / 2, 2000.0)))
        seeds.append(seed)
out, wall, cpu = timed_batch(plist, seeds, precision="f64")
steps = sum(p.n_steps * p.n_agents for p in plist)
keys = ("lam", "fatness", "tangentness", "collisions", "collisions_window", "min_distance",
        "ring_radius", "speed")
print(json.dumps({"rate": steps / cpu, "cpu_per_wall": cpu / wall,
                  "metrics": {k: np.asarray(out[k], dtype=float).tolist() for k in keys}}))
'''


def run(method, n, mode, t_end):
    return json.loads(checkout_worker.run(MINE, WORKER, method, n, mode, t_end))


def same(a, b) -> bool:
    return all(str(x) == str(y) for k in a for x, y in zip(a[k], b[k]))  # nan == nan, inf == inf


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--methods", default="potential,gyro,orca,cbc")
    ap.add_argument("--n", type=int, nargs="+", default=[30, 40, 48, 64])
    ap.add_argument("--t-end", type=float, default=1000.0, help="simulated seconds per run")
    a = ap.parse_args()
    print("| method | N | hash (agent-steps/CPU-s) | all pairs | all pairs / hash | metrics identical |")
    print("|---|---|---|---|---|---|")
    for method in a.methods.split(","):
        for n in a.n:
            h, p = run(method, n, "hash", a.t_end), run(method, n, "all_pairs", a.t_end)
            print(f"| {method} | {n} | {h['rate']:.3g} | {p['rate']:.3g} | {p['rate'] / h['rate']:.2f}x "
                  f"| {'yes' if same(h['metrics'], p['metrics']) else 'NO'} |", flush=True)


if __name__ == "__main__":
    main()
