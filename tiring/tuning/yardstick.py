"""The tuner judged on seeds it never saw: its method replayed against a complete exhaustive store.

Each cell's seeds are split: the first ``tuning_seeds`` are the tuning seeds (half of the grid's
seeds unless told otherwise), the rest are held out. The tuner searches the tuning seeds only;
since a tuner evaluation is bit-identical to the sweep's value for the same cell, c_r and seed,
an evaluation is a lookup into the sweep store, and nothing is simulated. The exhaustive sweep's
choice is the c_r with the best mean lambda over the same tuning seeds. Both choices are scored on
the held-out seeds:

    regret = (held-out mean lambda at the exhaustive choice) - (held-out mean lambda at the tuner's)

(negative when the tuner's choice is better on the held-out seeds). ``within_0_02`` is the share
of cells with regret <= 0.02; ``budget`` is the tuner's simulations over the exhaustive
simulations on the tuning seeds (cells x C x tuning seeds).
"""
from __future__ import annotations

import os

import numpy as np

from ..errors import ConfigError
from . import driver, method


def _sweep_lam(store_path, g) -> np.ndarray:
    """lam [A, M, R, L, C, Z] of a complete sweep store of grid ``g``."""
    import zarr

    from .. import store

    path = os.fspath(store_path)
    attrs = store.check_store(path)
    if attrs.get("tiring_kind", store.KIND) != store.KIND:
        raise ConfigError(f"replay: {path!r} is a {attrs.get('tiring_kind')} store, not a sweep store")
    if attrs.get("fingerprint") != g.fingerprint():
        raise ConfigError(f"replay: {path!r} holds grid {attrs.get('grid_name')!r}, not this grid "
                          f"({g.name!r}); give the grid the store was swept with")
    grp = zarr.open_group(path, mode="r")
    done = np.asarray(grp["done"][...], dtype=bool)
    missing = sum(1 for c in g.cells() if not done[c])
    if missing:
        raise ConfigError(f"replay: {path!r} is not complete ({missing} of {len(g.cells())} cells "
                          f"not done); replay needs every cell")
    return np.asarray(grp["lam"][...], dtype=np.float64)


def split_seeds(Z: int, tuning_seeds) -> int:
    """The number of tuning seeds (the first ones); the rest are held out."""
    k = Z // 2 if tuning_seeds is None else tuning_seeds
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not (1 <= k < Z):
        raise ConfigError(f"tuning_seeds: must be an integer in [1, {Z - 1}] (the grid has {Z} "
                          f"seeds; at least one is held out), got {tuning_seeds!r}")
    return int(k)


def split_order(Z: int, split: int) -> np.ndarray:
    """The seed indices in the order a split uses them (the first k tune): split 0 is the grid's
    order (what a real tune of the first k seeds does); split j > 0 a fixed random permutation."""
    return np.arange(Z) if split == 0 else np.random.default_rng(split).permutation(Z)


def _replay_split(g, lam: np.ndarray, budget: float, k: int, order: np.ndarray) -> dict:
    """The method replayed on every cell for one seed split (see ``replay_cells``)."""
    C = g.n_caut
    s = method.setting_for(C, k, budget)
    out = {"tuner": {}, "exhaustive": {}, "regret": {}, "evaluations": {}, "random": {}}
    for p in driver.problems(g):
        table = np.stack([lam[c][:, order[:k]] for c in p.cells])  # [K, C, k]
        held = np.stack([lam[c][:, order[k:]].mean(axis=1) for c in p.cells])  # [K, C]
        ev = np.full(table.shape, np.nan)
        chosen, _ = driver.search(p, ev, lambda want, t=table: [t[q] for q in want], s,
                                  driver.cap(p, C, k, budget))
        exhaustive = np.argmax(table.mean(axis=2), axis=1)
        for j, cell in enumerate(p.cells):
            out["tuner"][cell], out["exhaustive"][cell] = int(chosen[j]), int(exhaustive[j])
            out["regret"][cell] = float(held[j, exhaustive[j]] - held[j, chosen[j]])
            out["evaluations"][cell] = ev[j]
            out["random"][cell] = float(np.mean(held[j, exhaustive[j]] - held[j] <= 0.02))
    out["seeds"] = [int(x) for x in g.seeds[order]]
    return out


def _load(grid_or_path, store_path, budget, tuning_seeds):
    from .. import grid as grid_mod

    g = grid_mod.load(grid_or_path)
    budget = driver.check_budget(budget)
    if "none" in g.algorithms:
        raise ConfigError("algorithms: 'none' has no cautiousness to tune")
    lam = _sweep_lam(store_path, g)
    return g, lam, budget, split_seeds(len(g.seeds), tuning_seeds)


def replay_cells(grid_or_path, store_path, *, budget: float = 0.1, tuning_seeds=None,
                 split: int = 0) -> dict:
    """The method replayed on every cell. Returns per-cell dicts keyed by cell (grid index tuple):
    ``tuner`` and ``exhaustive`` (chosen c_r indices), ``regret``, ``random`` (the share of c_r
    values within 0.02: the chance that a c_r picked at random is), ``evaluations`` {cell: [C, k]
    lambda the tuner saw, NaN elsewhere}; and ``seeds`` (tuning seeds first)."""
    g, lam, budget, k = _load(grid_or_path, store_path, budget, tuning_seeds)
    return _replay_split(g, lam, budget, k, split_order(len(g.seeds), split))


def _score(r: dict, cells, C: int, k: int) -> tuple[float, float]:
    """(within_0_02, budget) of one split's replay."""
    regret = np.array([r["regret"][c] for c in cells])
    sims = sum(int(np.sum(~np.isnan(r["evaluations"][c]))) for c in cells)
    return float(np.mean(regret <= 0.02)), sims / (len(cells) * C * k)


def replay(grid_or_path, store_path, *, budget: float = 0.1, tuning_seeds=None,
           splits: int = 1) -> dict:
    """The held-out summary of the tuner on a complete exhaustive store (see the module text),
    for the split that tunes on the first seeds; with ``splits`` > 1 also the spread of
    ``within_0_02`` and ``budget`` over that many splits (``split_order``)."""
    if isinstance(splits, bool) or not isinstance(splits, (int, np.integer)) or not 1 <= splits <= 1000:
        raise ConfigError(f"splits: must be an integer in [1, 1000], got {splits!r}")
    g, lam, budget, k = _load(grid_or_path, store_path, budget, tuning_seeds)
    C, Z = g.n_caut, len(g.seeds)
    r = _replay_split(g, lam, budget, k, split_order(Z, 0))
    cells = list(r["regret"])
    regret = np.array([r["regret"][c] for c in cells])
    sims = np.array([int(np.sum(~np.isnan(r["evaluations"][c]))) for c in cells])
    per_alg = {}
    for a, alg in enumerate(g.algorithms):
        idx = [i for i, c in enumerate(cells) if c[0] == a]
        if idx:
            per_alg[alg] = {"cells": len(idx), "within_0_02": float(np.mean(regret[idx] <= 0.02)),
                            "budget": float(sims[idx].sum() / (len(idx) * C * k)),
                            "median_regret": float(np.median(regret[idx]))}
    return {"grid": g.name, "store": os.fspath(store_path), "cells": len(cells),
            "within_0_02": float(np.mean(regret <= 0.02)),
            "budget": float(sims.sum() / (len(cells) * C * k)),
            "median_regret": float(np.median(regret)),
            "p95_regret": float(np.percentile(regret, 95)),
            "max_regret": float(regret.max()), "mean_regret": float(regret.mean()),
            "same_choice": float(np.mean([r["tuner"][c] == r["exhaustive"][c] for c in cells])),
            "random_within_0_02": float(np.mean([r["random"][c] for c in cells])),
            "simulations": int(sims.sum()), "exhaustive_simulations": len(cells) * C * k,
            "tuning_seeds": r["seeds"][:k], "held_out_seeds": r["seeds"][k:],
            "budget_limit": budget, "per_algorithm": per_alg, "splits": _spread(g, lam, budget, k, splits, r)}


def _spread(g, lam, budget, k, splits, first: dict) -> dict:
    """within_0_02 and budget over ``splits`` seed splits (``first``: split 0's replay): mean,
    min, max; and the regret of every cell of every split pooled: median, 95th percentile, mean."""
    runs = [first] + [_replay_split(g, lam, budget, k, split_order(len(g.seeds), j))
                      for j in range(1, splits)]
    scores = [_score(r, g.cells(), g.n_caut, k) for r in runs]
    w, b = np.array(scores).T
    regret = np.concatenate([[r["regret"][c] for c in g.cells()] for r in runs])
    return {"n": splits, "within_0_02_mean": float(w.mean()), "within_0_02_min": float(w.min()),
            "within_0_02_max": float(w.max()), "budget_mean": float(b.mean()),
            "median_regret": float(np.median(regret)), "p95_regret": float(np.percentile(regret, 95)),
            "mean_regret": float(regret.mean())}


def format_replay(s: dict) -> str:
    """The replay summary as a few lines of text."""
    lines = [f"{s['grid']} replayed on {s['store']}: {s['cells']} cells, tuning seeds "
             f"{s['tuning_seeds']}, held-out seeds {s['held_out_seeds']}",
             f"  within 0.02 of the exhaustive choice (held out): {s['within_0_02']:.1%}   "
             f"budget: {s['budget']:.1%} ({s['simulations']} of {s['exhaustive_simulations']})",
             f"  regret median {s['median_regret']:.3f}, 95% {s['p95_regret']:.3f}, "
             f"max {s['max_regret']:.3f}; same c_r as the exhaustive choice in {s['same_choice']:.0%}; "
             f"a c_r picked at random: within 0.02 in {s['random_within_0_02']:.0%}"]
    sp = s["splits"]
    if sp["n"] > 1:
        lines.append(f"  over {sp['n']} seed splits: within 0.02 {sp['within_0_02_mean']:.1%} on average "
                     f"({sp['within_0_02_min']:.1%} to {sp['within_0_02_max']:.1%}), budget "
                     f"{sp['budget_mean']:.1%}; regret over every cell of every split: median "
                     f"{sp['median_regret']:.3f}, 95% {sp['p95_regret']:.3f}, mean {sp['mean_regret']:.3f}")
    for alg, a in s["per_algorithm"].items():
        lines.append(f"  {alg:>9}: {a['cells']:3d} cells, within 0.02 {a['within_0_02']:.0%}, "
                     f"budget {a['budget']:.1%}, median regret {a['median_regret']:.3f}")
    return "\n".join(lines)
