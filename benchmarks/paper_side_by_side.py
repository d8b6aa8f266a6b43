"""The paper's workloads (tiring.bench.paper_spec) on two checkouts of tiring, side by side.

    python benchmarks/paper_side_by_side.py --base /work/wt/base-7d3c453 [--threads 1] [--repeats 2]

Each workload runs in a fresh process per checkout (``bench.run_worker(..., any_checkout=True)``: PYTHONPATH picks
the checkout, each checkout has its own Taichi offline cache directory), base and this checkout
alternating, ``--repeats`` times each; the best of the repeats counts. Per core: agent-steps per
CPU second of the process (robust to the machine's load) and per wall second (pinned with
``--cpu``, e.g. taskset to one core). Both runs must give the same metrics (lambda averaged over the
swarms and the collision count): the table says when they differ. With ``--repeats`` > 1 the
table also gives the median of the paired ratios per CPU second (repeat k of this checkout over
repeat k of the base, run one after the other): on a shared machine whose speed per CPU second
drifts between runs, the best of each side can pair a lucky run with an unlucky one.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
MINE = os.path.dirname(HERE)
sys.path.insert(0, MINE)

from tiring import bench  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", required=True, help="the other checkout's root (holds tiring/)")
    ap.add_argument("--mine", default=MINE, help="this checkout's root (default: the one of this file)")
    ap.add_argument("--threads", type=int, default=1, help="TIRING_CPU_THREADS for both (default 1)")
    ap.add_argument("--cpu", default=None, help="taskset -c CPU for every run (e.g. 1)")
    ap.add_argument("--swarms", type=int, default=bench.PAPER_SWARMS)
    ap.add_argument("--t-end", type=float, default=bench.PAPER_T_END)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--methods", default=",".join(bench.PAPER_C_R))
    ap.add_argument("--starts", default=",".join(bench.STARTS))
    ap.add_argument("--cache", default="/tmp/tiring-bench-cache",
                    help="Taichi offline caches go to CACHE/base and CACHE/mine")
    ap.add_argument("--json", default=None, help="also write every measurement to this file")
    a = ap.parse_args(argv)
    prefix = ["taskset", "-c", a.cpu] if a.cpu else []
    sides = {"base": os.path.abspath(a.base), "mine": os.path.abspath(a.mine)}
    env = {k: {"PYTHONPATH": root, "TI_OFFLINE_CACHE_FILE_PATH": os.path.join(a.cache, k)}
           for k, root in sides.items()}
    rows = []
    print(f"# {bench._commit()} vs {a.base}; threads {a.threads}; cpu {a.cpu or 'any'}; "
          f"{a.swarms} swarms x {a.t_end:g} s; load {os.getloadavg()[0]:.1f}", flush=True)
    head = (f"{'method':<10}{'start':<6}{'base/cpu-s':>12}{'mine/cpu-s':>12}{'ratio':>7}"
            f"{'base/wall-s':>12}{'mine/wall-s':>12}{'ratio':>7}{'paired':>8}  same metrics")
    print(head, flush=True)
    for method in a.methods.split(","):
        for start in a.starts.split(","):
            spec = bench.paper_spec(method, start, a.swarms, a.t_end)
            got = {"base": [], "mine": []}
            for _ in range(a.repeats):
                for side in ("base", "mine"):
                    run = bench.run_worker(spec, env=env[side], threads=a.threads,
                                           prefix=prefix, any_checkout=True)
                    if os.path.dirname(os.path.abspath(run["tiring"])) != sides[side]:
                        raise SystemExit(f"the {side} run imported {run['tiring']}, not "
                                         f"{sides[side]}'s tiring")
                    got[side].append(run)
            best = {k: {m: max(r[m] for r in v) for m in ("agent_steps_per_cpu_s", "agent_steps_per_s")}
                    for k, v in got.items()}
            b, m = got["base"][0], got["mine"][0]
            same = b["lam_mean"] == m["lam_mean"] and b["collisions"] == m["collisions"]
            note = "yes" if same else (f"no: lambda {b['lam_mean']:.12g} vs {m['lam_mean']:.12g}, "
                                       f"collisions {b['collisions']} vs {m['collisions']}")
            paired = statistics.median(m["agent_steps_per_cpu_s"] / b["agent_steps_per_cpu_s"]
                                       for b, m in zip(got["base"], got["mine"]))
            row = {"method": method, "start": start, "runs": got, "ratio_cpu_paired": paired,
                   "ratio_cpu": best["mine"]["agent_steps_per_cpu_s"] / best["base"]["agent_steps_per_cpu_s"],
                   "ratio_wall": best["mine"]["agent_steps_per_s"] / best["base"]["agent_steps_per_s"],
                   "same": same}
            rows.append(row)
            print(f"{method:<10}{start:<6}{best['base']['agent_steps_per_cpu_s']:>12.3g}"
                  f"{best['mine']['agent_steps_per_cpu_s']:>12.3g}{row['ratio_cpu']:>7.2f}"
                  f"{best['base']['agent_steps_per_s']:>12.3g}{best['mine']['agent_steps_per_s']:>12.3g}"
                  f"{row['ratio_wall']:>7.2f}{paired:>8.2f}  {note}", flush=True)
    for key in ("ratio_cpu", "ratio_wall", "ratio_cpu_paired"):
        vals = [r[key] for r in rows]
        g = math.exp(sum(math.log(v) for v in vals) / len(vals))
        print(f"{key}: geometric mean {g:.2f}, min {min(vals):.2f}", flush=True)
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"args": vars(a), "rows": rows}, f, indent=1)


if __name__ == "__main__":
    main()
