"""One cell of the `quick-paper` grid as its sweep runs it: the cell's 24 c_r x 10 seeds (240
simulations) in one engine batch, in a fresh process, on every thread; wall time, CPU seconds per
wall second and agent-steps per wall second, for this checkout and, with --base, another one.

    python benchmarks/sweep_cell.py --method orca --n 40 [--radius 0.15 --sensing 1] \\
        [--t-end 1500] [--base CHECKOUT]

--t-end shortens the runs (default: the method's paper length, as in the grid); the warm-up (a
2-step run of the same batch) keeps the compile out of the time. Prints the two runs' metrics
digest: they must be equal (swarms are independent of the threads and the neighbour mode).
"""
import argparse
import json
import os

import checkout_worker

MINE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

WORKER = r'''
import hashlib, json, sys
import numpy as np
from tiring import grid as g
method, N, r, l_r, t_end = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4]), sys.argv[5]
plist, seeds = [], []
for c in g._default_cautiousness(method, 24):
    for seed in range(10):
        p = tiring.Params(algorithm=method, n_agents=N, radius=r, sensing=l_r, cautiousness=float(c))
        if t_end != "paper":
            p = p.replace(t_end=float(t_end), window=min(float(t_end) / 2, p.window))
        plist.append(p)
        seeds.append(seed)
out, wall, cpu = timed_batch(plist, seeds, precision="f64")
digest = hashlib.sha1(b"".join(np.ascontiguousarray(out[k]).tobytes() for k in
                               ("lam", "fatness", "tangentness", "collisions", "min_distance"))).hexdigest()[:12]
steps = sum(p.n_steps * p.n_agents for p in plist)
print(json.dumps({"wall_s": wall, "cpu_per_wall": cpu / wall, "agent_steps_per_s": steps / wall,
                  "mode": out["neighbour_mode"], "digest": digest}))
'''


def run(checkout, args):
    return json.loads(checkout_worker.run(checkout, WORKER, args.method, args.n, args.radius, args.sensing,
                                          args.t_end if args.t_end else "paper"))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--method", default="orca")
    ap.add_argument("--n", type=int, default=40)
    ap.add_argument("--radius", type=float, default=0.15)
    ap.add_argument("--sensing", type=float, default=1.0)
    ap.add_argument("--t-end", type=float, default=None)
    ap.add_argument("--base", default=None, help="another checkout, run first")
    a = ap.parse_args()
    runs = ([("base", a.base)] if a.base else []) + [("this", MINE)]
    res = {}
    for name, path in runs:
        res[name] = r = run(path, a)
        print(f"{name}: {a.method} N={a.n} r={a.radius} l_r={a.sensing} ({r['mode']}): wall {r['wall_s']:.1f} s, "
              f"{r['cpu_per_wall']:.2f} CPU-s/s, {r['agent_steps_per_s']:.3g} agent-steps/s, digest {r['digest']}",
              flush=True)
    if a.base:
        print(f"this / base wall: {res['base']['wall_s'] / res['this']['wall_s']:.2f}x faster, "
              f"metrics {'identical' if res['base']['digest'] == res['this']['digest'] else 'DIFFER'}")


if __name__ == "__main__":
    main()
