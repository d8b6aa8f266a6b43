"""A store read for figures and analysis: the one view of a sweep or tune store that ``plots``
and ``analysis`` share (no drawing here, no Taichi).

``open_store`` opens through ``tiring.store.open_results`` (the one opener: damaged chunks are
named); the rest slices a Dataset by algorithm, N, radius and sensing: which cells are done or
outside the grid's selection (``cell_state``), per-seed lambda [R, L, C, Z] (``lam_sweep``), its
seed mean, the best c_r per cell (``best_over_cautiousness``), the methods with an N sweep, and
what a method is called and how its c_r is scaled (``method_info``: the store's record of its
plug-ins, then ``tiring.registry``).
"""
from __future__ import annotations

import warnings

import numpy as np

from .errors import ConfigError
from .registry import METHODS

ORDER = ("cbc", "orca", "potential", "gyro", "none")  # the paper's panel order


def open_store(store):
    """An ``xarray.Dataset`` from a store path (``tiring.store.open_results``: lazy, a damaged
    chunk raises ``DamagedStoreError`` naming the array and the cell), or the Dataset itself."""
    import xarray as xr

    from .store import open_results

    if isinstance(store, xr.Dataset):
        return store
    return open_results(store)


def store_kind(ds) -> str:
    """'sweep' (per-seed metrics with caut_index and seed) or 'tune' (best c_r per cell)."""
    if "lam" in ds.data_vars:
        return "sweep"
    if "best_lam" in ds.data_vars:
        return "tune"
    raise ConfigError("store: neither a sweep store (variable 'lam') nor a tune store (variable "
                      f"'best_lam'); variables are {sorted(ds.data_vars)}")


def algorithms(ds) -> list[str]:
    names = [str(a) for a in ds["algorithm"].values]
    return sorted(names, key=lambda a: (ORDER.index(a) if a in ORDER else len(ORDER), a))


def _flags(ds, var: str, alg: str, dims, index) -> np.ndarray | None:
    """A cell flag (``done`` or ``selected``) of one algorithm as bool over ``dims``, the other cell
    dimensions taken at the positions ``index``; None when the store has no such variable."""
    if var not in ds.variables:
        return None
    d = ds[var].sel(algorithm=alg)
    if index:
        d = d.isel(**index)
    return np.asarray(d.transpose(*dims).values).astype(bool)


def cell_state(ds, alg: str, dims, **index) -> tuple[np.ndarray, np.ndarray]:
    """(missing, outside), bool over ``dims`` (the remaining cell dimensions of ``algorithm``,
    ``n_agents``, ``radius``, ``sensing`` after ``index``, positions by dimension): cells of the grid
    that are not done yet, and cells outside the grid's selection. A store without ``done`` flags
    counts every cell done; one without ``selected`` flags, every cell selected.
    """
    shape = tuple(ds.sizes[d] for d in dims)
    done = _flags(ds, "done", alg, dims, index)
    selected = _flags(ds, "selected", alg, dims, index)
    done = np.ones(shape, bool) if done is None else done
    selected = np.ones(shape, bool) if selected is None else selected
    return selected & ~done, ~selected


def n_index(ds, n: int) -> int:
    return [int(v) for v in ds["n_agents"].values].index(int(n))


def nearest(values, target: float) -> int:
    values = np.asarray(values, dtype=float)
    return int(np.argmin(np.abs(values - target)))


def pick_n(ds, n_agents) -> int:
    ns = [int(n) for n in ds["n_agents"].values]
    if n_agents is None:
        return 20 if 20 in ns else ns[0]
    if int(n_agents) not in ns:
        raise ConfigError(f"n_agents: {n_agents} is not in the store (it has {ns})")
    return int(n_agents)


def caut_values(ds, alg: str) -> np.ndarray:
    c = ds["cautiousness"]
    if "algorithm" in c.dims:
        c = c.sel(algorithm=alg)
    return np.asarray(c.values, dtype=float)


def method_info(alg: str, ds=None) -> dict:
    """What figures need of a method: label, caut_short, caut_scale, caut_min, caut_max. From the
    store's ``plugins`` attribute first (a plug-in is labelled without loading its code), then the
    registry (built-ins and plug-ins registered in this process), then the store's
    ``cautiousness_scale``; the code name as label when nothing else is known."""
    info = {"label": alg, "caut_short": "", "caut_scale": "linear", "caut_min": -np.inf,
            "caut_max": np.inf}
    attrs = getattr(ds, "attrs", None) or {}
    scales = attrs.get("cautiousness_scale") or {}
    if isinstance(scales, dict) and alg in scales:
        info["caut_scale"] = scales[alg]
    m = METHODS.get(alg)
    if m is not None:
        info.update(label=m.label or alg, caut_short=m.caut_short, caut_scale=m.caut_scale,
                    caut_min=m.caut_min, caut_max=m.caut_max)
    recorded = (attrs.get("plugins") or {}).get(alg) if isinstance(attrs.get("plugins"), dict) else None
    if isinstance(recorded, dict) and recorded.get("kind", "method") == "method":
        info.update({k: recorded[k] for k in info if recorded.get(k) not in (None, "")})
    return info


def label(alg: str, ds=None) -> str:
    """A method's display name (``method_info``), the code name when it has none."""
    return method_info(alg, ds)["label"] or alg


def method_range(alg: str, ds=None):
    """(min, max) of c_r for a method (``method_info``), or None."""
    m = method_info(alg, ds)
    lo, hi = float(m["caut_min"]), float(m["caut_max"])
    if not np.isfinite(lo) or not np.isfinite(hi):
        return None
    return lo, hi


def is_log(alg: str, ds=None) -> bool:
    return method_info(alg, ds)["caut_scale"] == "log"


def quiet():
    """Silence numpy's all-NaN warnings (missing cells are expected in partial stores)."""
    ctx = warnings.catch_warnings()
    ctx.__enter__()
    warnings.simplefilter("ignore", category=RuntimeWarning)
    return ctx


def lam_sweep(ds, alg: str, n: int) -> np.ndarray:
    """Per-seed lambda [R, L, C, Z] for one algorithm and N, NaN where the cell is not done or not
    in the grid."""
    lam = ds["lam"].sel(algorithm=alg, n_agents=n).transpose("radius", "sensing", "caut_index", "seed")
    a = np.array(lam.values, dtype=float)
    missing, outside = cell_state(ds, alg, ("radius", "sensing"), n_agents=n_index(ds, n))
    a[missing | outside] = np.nan
    return a


def seed_mean(ds, alg: str, n: int) -> np.ndarray:
    """Mean lambda over seeds [R, L, C] (NaN where missing)."""
    ctx = quiet()
    try:
        return np.nanmean(lam_sweep(ds, alg, n), axis=-1)
    finally:
        ctx.__exit__(None, None, None)


def best_over_cautiousness(store, *, n_agents=None):
    """The Figure 4 quantities for every algorithm: an ``xarray.Dataset`` over
    [algorithm, radius, sensing] with ``best_lam`` (max over c_r of the seed-mean lambda),
    ``best_cautiousness`` (the c_r that gives it) and ``best_lam_std`` (seed standard deviation of
    lambda at that c_r). From a tune store these are its own variables. NaN where missing.
    """
    import xarray as xr

    ds = open_store(store)
    kind = store_kind(ds)
    n = pick_n(ds, n_agents)
    algs = algorithms(ds)
    radius = np.asarray(ds["radius"].values, dtype=float)
    sensing = np.asarray(ds["sensing"].values, dtype=float)
    R, L = len(radius), len(sensing)
    best = np.full((len(algs), R, L), np.nan)
    arg = np.full_like(best, np.nan)
    std = np.full_like(best, np.nan)
    ctx = quiet()
    try:
        for k, alg in enumerate(algs):
            if kind == "tune":
                for name, dst in (("best_lam", best), ("best_cautiousness", arg), ("best_lam_std", std)):
                    if name in ds.data_vars:
                        v = ds[name].sel(algorithm=alg, n_agents=n).transpose("radius", "sensing")
                        dst[k] = np.asarray(v.values, float)
                missing, outside = cell_state(ds, alg, ("radius", "sensing"), n_agents=n_index(ds, n))
                for dst in (best, arg, std):
                    dst[k][missing | outside] = np.nan
                continue
            per_seed = lam_sweep(ds, alg, n)  # [R, L, C, Z]
            mean = np.nanmean(per_seed, axis=-1)  # [R, L, C]
            have = np.isfinite(mean).any(axis=-1)
            idx = np.argmax(np.where(np.isfinite(mean), mean, -np.inf), axis=-1)  # [R, L]
            caut = caut_values(ds, alg)
            b = np.take_along_axis(mean, idx[..., None], axis=-1)[..., 0]
            s = np.nanstd(np.take_along_axis(per_seed, idx[..., None, None], axis=2)[:, :, 0, :], axis=-1)
            best[k] = np.where(have, b, np.nan)
            arg[k] = np.where(have, caut[idx], np.nan)
            std[k] = np.where(have, s, np.nan)
    finally:
        ctx.__exit__(None, None, None)
    coords = {"algorithm": algs, "radius": radius, "sensing": sensing}
    dims = ("algorithm", "radius", "sensing")
    return xr.Dataset({"best_lam": (dims, best), "best_cautiousness": (dims, arg),
                       "best_lam_std": (dims, std)}, coords=coords, attrs={"n_agents": n})


def scaling_point(ds, radius=None, sensing=None) -> tuple[int, int]:
    """Positions of the grid (r, l_r) nearest ``radius`` and ``sensing`` (default 0.15 and 1.0)."""
    ri = nearest(ds["radius"].values, 0.15 if radius is None else float(radius))
    li = nearest(ds["sensing"].values, 1.0 if sensing is None else float(sensing))
    return ri, li


def n_sweep_algorithms(ds, ri: int, li: int) -> list[str]:
    """The algorithms whose grid holds an N sweep (2 or more N) at grid position (ri, li)."""
    out = []
    for alg in algorithms(ds):
        missing, outside = cell_state(ds, alg, ("n_agents",), radius=ri, sensing=li)
        if (~outside).sum() >= 2:
            out.append(alg)
    return out
