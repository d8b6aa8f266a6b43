"""Two stores of one grid, or of two grids with cells in common, cell by cell: the wall time each
cell took in each (the store's ``task_seconds``, a task's wall time shared by its cells) and
whether every result array is bit for bit the same (NaN equal to NaN) over the cells both have.

    python benchmarks/compare_sweeps.py OLD.zarr NEW.zarr

Prints a table per (algorithm, N): cells, summed minutes in each store, old over new; then each
result variable that differs, with the number of simulations where it does and the largest
difference. Only the algorithms, N, r and l_r both grids have are compared (quick-paper against
a grid of some of its cells, say); their c_r values and seeds must be the same.
"""
import sys

import numpy as np
import xarray as xr

RESULTS = ("lam", "fatness", "tangentness", "collisions", "collisions_window", "min_distance",
           "ring_radius", "speed", "brakes", "lp3", "fallbacks")


def common(old, new):
    """Both stores on the cells they have in common (algorithm, n_agents, radius, sensing)."""
    pick = {d: np.intersect1d(old[d].values, new[d].values)
            for d in ("algorithm", "n_agents", "radius", "sensing")}
    old, new = old.sel(**pick), new.sel(**pick)
    for d in ("seed", "cautiousness"):
        if d in old and not np.array_equal(old[d].values, new[d].values):
            sys.exit(f"the two grids' {d} values differ")
    return old, new


def main(old_path, new_path):
    old, new = common(xr.open_zarr(old_path), xr.open_zarr(new_path))
    print("| method | N | cells | old (min) | new (min) | old / new |")
    print("|---|---|---|---|---|---|")
    total = [0.0, 0.0]
    for a in old.algorithm.values:
        for m in old.n_agents.values:
            t0 = old.task_seconds.sel(algorithm=a, n_agents=m).values / 60
            t1 = new.task_seconds.sel(algorithm=a, n_agents=m).values / 60
            ok = np.isfinite(t0) & np.isfinite(t1)
            if ok.any():
                x, y = t0[ok].sum(), t1[ok].sum()
                total[0] += x
                total[1] += y
                print(f"| {a} | {m} | {ok.sum()} | {x:.1f} | {y:.1f} | {x / y:.2f}x |")
    print(f"| all | | | {total[0]:.1f} | {total[1]:.1f} | {total[0] / total[1]:.2f}x |")
    print()
    differ = 0
    for name in RESULTS:
        if name not in old or name not in new:
            continue
        x, y = old[name].values, new[name].values
        same = (x == y) | (np.isnan(x) & np.isnan(y)) if x.dtype.kind == "f" else (x == y)
        if not same.all():
            differ += 1
            largest = np.nanmax(np.abs(x - y)[~same])
            print(f"{name}: differs in {int((~same).sum())} of {same.size} simulations "
                  f"(largest difference {largest:.3g})")
    print("every result bit for bit the same" if not differ else f"{differ} result variables differ")


if __name__ == "__main__":
    main(*sys.argv[1:3])
