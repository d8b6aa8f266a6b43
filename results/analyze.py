"""Numbers behind results/REPORT.md, from a quick sweep store (and optionally its tune store).

Run:  python results/analyze.py results/quick.zarr [results/quick-tune.zarr] > results/quick-numbers.json
Every number is a mean over the store's seeds unless said otherwise; "best" is the best c_r of a
cell by mean lambda over all seeds (Figure 4), averaged over l_r for Figure 5.
"""
import json
import sys

import numpy as np

import tiring

V0 = 0.12


def main(path, tune_path=None):
    ds = tiring.open_results(path)
    out = {"store": path}
    n20 = int(np.where(ds.n_agents.values == 20)[0][0])
    lam = ds.lam.isel(n_agents=n20).load()  # [A, R, L, C, Z]
    algs = [str(a) for a in ds.algorithm.values]
    radius = ds.radius.values.tolist()
    sensing = ds.sensing.values.tolist()
    mean = lam.mean("seed")  # [A, R, L, C]
    best = mean.max("caut_index")  # [A, R, L]
    out["radius"], out["sensing"] = radius, sensing
    # Claim 1: ORCA and CBC beat Potential and Gyro at their best c_r (cells with l_r > 0)
    pos = [i for i, l in enumerate(sensing) if l > 0]
    b = best.isel(sensing=pos)
    out["best_lam_mean_over_cells"] = {a: float(b.sel(algorithm=a).mean()) for a in algs}
    out["best_lam_vs_r"] = {a: [float(x) for x in b.sel(algorithm=a).mean("sensing").values] for a in algs}
    wins = {}
    for good in ("orca", "cbc"):
        for weak in ("potential", "gyro"):
            d = (b.sel(algorithm=good) - b.sel(algorithm=weak)).values
            wins[f"{good}>{weak}"] = float(np.mean(d > 0))
    out["share_of_cells_where_better"] = wins
    # Claim 2: lambda falls with r for all four whatever c_r (averaged over l_r > 0)
    m = mean.isel(sensing=pos).mean("sensing")  # [A, R, C]
    falls = {}
    for a in algs:
        x = m.sel(algorithm=a).values  # [R, C]
        nonincreasing = np.all(np.diff(x, axis=0) <= 0.01, axis=0)
        falls[a] = {"share_of_c_r_nonincreasing_in_r": float(np.mean(nonincreasing)),
                    "lam_r_first_vs_last_mean_over_c_r": [float(x[0].mean()), float(x[-1].mean())],
                    "share_of_c_r_lower_at_largest_r": float(np.mean(x[-1] < x[0]))}
    out["lambda_vs_r"] = falls
    # Claim 3: CBC deadlocks at large r (agents nearly stop; brakes)
    sp = ds.speed.isel(n_agents=n20).mean("seed").load()
    br = ds.brakes.isel(n_agents=n20).mean("seed").load()
    out["cbc_speed_over_v0_vs_r"] = [float(sp.sel(algorithm="cbc").isel(radius=i, sensing=pos).mean() / V0)
                                     for i in range(len(radius))]
    out["cbc_share_of_runs_slower_than_half_v0_vs_r"] = [
        float((ds.speed.isel(n_agents=n20).sel(algorithm="cbc").isel(radius=i, sensing=pos) < 0.5 * V0).mean())
        for i in range(len(radius))]
    out["cbc_brakes_per_run_vs_r"] = [float(br.sel(algorithm="cbc").isel(radius=i, sensing=pos).mean())
                                      for i in range(len(radius))]
    out["orca_speed_over_v0_vs_r"] = [float(sp.sel(algorithm="orca").isel(radius=i, sensing=pos).mean() / V0)
                                      for i in range(len(radius))]
    # Claim 4: ORCA forms flocks at large r: agents keep moving (speed ~ v0) but not around a ring:
    # tangentness high (velocities radial-ish w.r.t. the centre) with low lambda
    tau = ds.tangentness.isel(n_agents=n20).sel(algorithm="orca").isel(sensing=pos).load()
    spd = ds.speed.isel(n_agents=n20).sel(algorithm="orca").isel(sensing=pos).load()
    lo = ds.lam.isel(n_agents=n20).sel(algorithm="orca").isel(sensing=pos).load()
    flock = (tau > 0.4) & (spd > 0.8 * V0) & (lo < 0.5)
    out["orca_share_of_runs_flock_like_vs_r"] = [float(flock.isel(radius=i).mean()) for i in range(len(radius))]
    # Claim 5: for many c_r lambda first rises then falls with N (Figure 7 cells)
    ri = int(np.argmin(np.abs(ds.radius.values - 0.15)))
    li = int(np.argmin(np.abs(ds.sensing.values - 1.0)))
    rise_fall = {}
    for a in ("orca", "cbc"):
        x = ds.lam.sel(algorithm=a).isel(radius=ri, sensing=li).mean("seed").values  # [M, C]
        ok = ~np.isnan(x).any(axis=0)
        peak = np.argmax(x, axis=0)
        interior = (peak > 0) & (peak < x.shape[0] - 1)
        rise_fall[a] = {"N": ds.n_agents.values.tolist(),
                        "share_of_c_r_with_interior_peak": float(np.mean(interior[ok])) if ok.any() else None,
                        "lam_vs_N_best_c_r": [float(v) for v in np.nanmax(x, axis=1)],
                        "lam_vs_N_mean_over_c_r": [float(v) for v in np.nanmean(x, axis=1)]}
    out["lambda_vs_N"] = rise_fall
    out["collisions_per_run"] = {a: float(ds.collisions.isel(n_agents=n20).sel(algorithm=a)
                                          .isel(sensing=pos).mean()) for a in algs}
    out["fallbacks_per_cbc_run"] = float(ds.fallbacks.sel(algorithm="cbc").mean())
    if tune_path:
        out["tune"] = compare_tune(ds, tune_path)
    return out


def compare_tune(ds, tune_path):
    """Per cell: the tuner's full-seed lambda against the exhaustive best, and simulations used."""
    import xarray as xr

    tu = xr.open_zarr(tune_path, consolidated=False)
    ex_best = ds.lam.mean("seed").max("caut_index")
    sel = tu.done.values & ds.selected.values
    diff = (ex_best.values - tu.best_lam.values)[sel]
    sims = float(tu.simulations.values[sel].sum())
    exhaustive = float(sel.sum() * ds.sizes["caut_index"] * ds.sizes["seed"])
    cells = np.argwhere(sel)
    order = np.argsort(-diff)[:5]
    worst = []
    for k in order:
        a, m, r, l = cells[k]
        worst.append({"algorithm": str(ds.algorithm.values[a]), "n_agents": int(ds.n_agents.values[m]),
                      "radius": float(ds.radius.values[r]), "sensing": float(ds.sensing.values[l]),
                      "gap": float(diff[k]),
                      "tuned_c_r": float(tu.best_cautiousness.values[a, m, r, l]),
                      "exhaustive_c_r": float(ds.cautiousness.values[a, int(ds.lam.mean("seed").values[a, m, r, l].argmax())])})
    return {"cells": int(sel.sum()), "share_within_0.02": float(np.mean(diff <= 0.02 + 1e-12)),
            "gap_quantiles": {q: float(np.quantile(diff, q)) for q in (0.5, 0.9, 0.95, 0.99, 1.0)},
            "simulations": sims, "exhaustive_simulations": exhaustive, "fraction": sims / exhaustive,
            "worst": worst}


if __name__ == "__main__":
    print(json.dumps(main(*sys.argv[1:]), indent=1))
