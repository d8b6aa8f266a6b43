"""Figure 7's cells on seeds neither store ran: the tuned c_r (a tune store at 100 c_r) against the
best of a sweep store's 12 c_r, each run again on held-out seeds.

    python results/heldout_check.py results/paper-tuned.zarr results/paper-lite.zarr \
        results/paper-tuned-heldout.json [--seeds 5:15] [--radius 0.15] [--sensing 1.0]
    python results/heldout_check.py results/paper-tuned.zarr results/paper-lite.zarr \
        results/paper-tuned-heldout-cells.json --no-figure7 --cells gyro:20:0.15:0.5,...

Why: a best-of-C lambda read on the seeds it was chosen on is biased upward, and more so for
C = 100 than for C = 12 (the maximum of more noisy means), so "the tuned curve is higher" or "it
now rises then falls" needs seeds the choice never saw. For every method with an N sweep at the
(r, l_r) nearest (radius, sensing), and every N of it, this runs both choices (the tune store's
``best_cautiousness`` and the sweep store's best seed mean over its c_r) on the same held-out
seeds (paired: the same initial states), with the grid's own parameters and run lengths, and
writes, per method: each N's two c_r, their held-out lambda (mean with a 95% seed-bootstrap
interval, ``tiring.analysis``'s bootstrap: 2000 resamples, seed 0), the paired difference
tuned - sweep, and ``rise_then_fall`` of each held-out curve (> 0: some interior N beats both
ends) with its interval. Each finished run is kept in ``OUT.runs.json`` (the same command
resumes an interrupted check and skips them). ``--cells ALG:N:R:L_R,...`` runs single cells the same way (key
``cells``), ``--no-figure7`` only those. Both grids must share their parameters (paper-tuned is paper-lite at
100 c_r); a grid whose parameters differ is refused.
"""
from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import tiring  # noqa: E402
from tiring import analysis, grid as grid_mod, storeview  # noqa: E402


def sweep_best_c_r(sweep, alg: str, n: int, ri: int, li: int) -> float:
    """The sweep store's best c_r for one cell: the best seed mean of lambda over its c_r."""
    lam = np.array(sweep["lam"].sel(algorithm=alg, n_agents=n).isel(radius=ri, sensing=li)
                   .transpose("caut_index", "seed").values, float)  # [C, Z]
    return float(sweep["cautiousness"].sel(algorithm=alg).values[int(np.argmax(lam.mean(-1)))])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("tune_store")
    ap.add_argument("sweep_store")
    ap.add_argument("out")
    ap.add_argument("--seeds", default="5:15", help="held-out seeds, half-open range A:B")
    ap.add_argument("--radius", type=float, default=0.15)
    ap.add_argument("--sensing", type=float, default=1.0)
    ap.add_argument("--figure7", action=argparse.BooleanOptionalAction, default=True,
                    help="the N sweep at (radius, sensing) (default: on)")
    ap.add_argument("--cells", default="", help="also these cells, ALG:N:R:L_R comma-separated")
    a = ap.parse_args(argv)
    lo, hi = (int(x) for x in a.seeds.split(":"))
    seeds = list(range(lo, hi))

    tune, sweep = storeview.open_store(a.tune_store), storeview.open_store(a.sweep_store)
    g_tune, g_sweep = grid_mod.load(tune.attrs["grid_name"]), grid_mod.load(sweep.attrs["grid_name"])
    ri = storeview.nearest(tune["radius"].values, a.radius)
    li = storeview.nearest(tune["sensing"].values, a.sensing)
    r, l_r = float(tune["radius"].values[ri]), float(tune["sensing"].values[li])
    seen = set(int(s) for s in tune["seed"].values) | set(int(s) for s in sweep["seed"].values)
    if seen & set(seeds):
        raise SystemExit(f"seeds: {sorted(seen & set(seeds))} were run by a store; give held-out seeds")
    w = analysis.seed_weights(len(seeds), 2000, 0)
    out = {"tune_store": a.tune_store, "sweep_store": a.sweep_store, "radius": r, "sensing": l_r,
           "held_out_seeds": seeds, "bootstrap": {"resamples": 2000, "seed": 0}, "methods": {},
           "cells": []}

    def choices(alg: str, n: int, ri: int, li: int) -> dict:
        """The tune store's and the sweep store's c_r for one cell."""
        if g_tune.resolved_params(alg) != g_sweep.resolved_params(alg):
            raise SystemExit(f"grid: {alg}'s parameters differ between the two grids")
        return {"tuned": float(tune["best_cautiousness"].sel(algorithm=alg, n_agents=n)
                               .isel(radius=ri, sensing=li).values),
                "sweep": sweep_best_c_r(sweep, alg, n, ri, li)}

    done_path = a.out + ".runs.json"  # every finished run, so an interrupted check resumes
    done = json.load(open(done_path)) if os.path.exists(done_path) else {}

    def held_out(alg: str, n: int, r: float, l_r: float, c: float, name: str) -> np.ndarray:
        """[Z] held-out lambda of one cell at c_r ``c``."""
        key = repr((alg, n, r, l_r, c, seeds))
        if key not in done:
            res = tiring.simulate(g_tune.base_params(alg, n, r, l_r, cautiousness=c), seeds)
            done[key] = np.asarray(res.lam, float).tolist()
            with open(done_path + ".tmp", "w") as f:
                json.dump(done, f)
            os.replace(done_path + ".tmp", done_path)
        lam = np.array(done[key], float)
        print(f"{alg} N={n} r={r:g} l_r={l_r:g} {name} c_r={c:.6g}: lambda {lam.mean():.3f}", flush=True)
        return lam

    for alg in storeview.n_sweep_algorithms(tune, ri, li) if a.figure7 else []:
        ns = [int(n) for n in tune["n_agents"].values]
        per_n = [choices(alg, n, ri, li) for n in ns]
        lam = {name: np.array([held_out(alg, n, r, l_r, ch[name], name) for n, ch in zip(ns, per_n)])
               for name in ("tuned", "sweep")}  # [M, Z] each
        m = {"N": ns}
        for name in lam:
            p, b = lam[name].mean(-1), analysis.resampled_mean(lam[name], w)  # [M], [B, M]
            m[name] = {"c_r": [ch[name] for ch in per_n],
                       "lam_vs_N": [analysis.interval(p[k], b[:, k]) for k in range(len(ns))],
                       "rise_then_fall": analysis.interval(float(analysis.rise_then_fall(p[None])[0]),
                                                           analysis.rise_then_fall(b)),
                       "lam_per_seed": lam[name].tolist()}
        d = lam["tuned"] - lam["sweep"]
        pd, bd = d.mean(-1), analysis.resampled_mean(d, w)
        m["tuned_minus_sweep"] = [analysis.interval(pd[k], bd[:, k]) for k in range(len(ns))]
        out["methods"][alg] = m
    for spec in (a.cells.split(",") if a.cells else []):
        alg, n, cr, cl = spec.split(":")
        n, cri = int(n), storeview.nearest(tune["radius"].values, float(cr))
        cli = storeview.nearest(tune["sensing"].values, float(cl))
        rr, ll = float(tune["radius"].values[cri]), float(tune["sensing"].values[cli])
        ch = choices(alg, n, cri, cli)
        lam = {name: held_out(alg, n, rr, ll, c, name) for name, c in ch.items()}
        cell = {"algorithm": alg, "n_agents": n, "radius": rr, "sensing": ll}
        for name, v in lam.items():
            cell[name] = {"c_r": ch[name], "lam": analysis.interval(v.mean(), analysis.resampled_mean(v, w)),
                          "lam_per_seed": v.tolist()}
        d = lam["tuned"] - lam["sweep"]
        cell["tuned_minus_sweep"] = analysis.interval(d.mean(), analysis.resampled_mean(d, w))
        out["cells"].append(cell)
    with open(a.out, "w") as f:
        json.dump(out, f, indent=1)
    print(a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
