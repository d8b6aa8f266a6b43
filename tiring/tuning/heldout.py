"""The tuner judged on seeds it never saw: its method replayed against an exhaustive store.

Each cell's seeds are split: the first ``tuning_seeds`` are the tuning seeds (half of the grid's
seeds unless told otherwise), the rest are held out. The tuner searches the tuning seeds only;
since a tuner evaluation is bit-identical to the sweep's value for the same cell, c_r and seed,
an evaluation is a lookup into the sweep store, and nothing is simulated. The exhaustive sweep's
choice is the c_r with the best mean lambda over the same tuning seeds. Both choices are scored on
the held-out seeds. The yardstick, over every cell of ``splits`` seed splits (split 0 the grid's
order, split j a fixed permutation ``default_rng(j).permutation``):

- *regret* per cell and split = (held-out mean lambda at the exhaustive choice) - (held-out mean
  lambda at the tuner's), negative when the tuner's choice does better on the held-out seeds;
  summarised by its mean and 95th percentile over all cells and splits (``regret_mean``,
  ``regret_p95``);
- the *Figure 5 error*: Figure 5 draws, per algorithm, the best lambda at each r averaged over
  l_r (at N = 20). Drawn from each choice's held-out lambda, the tuned and the exhaustive curves
  differ by a mean absolute difference over their (algorithm, r) points; ``figure5_error`` is that,
  averaged over the splits;
- the old yardstick beside them: ``within_0_02``, the share of cells with regret <= 0.02 (mostly
  seed noise with few held-out seeds: a c_r picked at random passes in ``random_within_0_02``).

``budget`` is the tuner's simulations over the exhaustive simulations on the tuning seeds (cells x
C x tuning seeds); ``store_share`` the same simulations over the store's (cells x C x all seeds).
"""
from __future__ import annotations

import os

import numpy as np

from ..errors import ConfigError
from . import driver, method


def _sweep_lam(store_path, g, partial: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """(lam [A, M, R, L, C, Z], done [A, M, R, L] bool) of a sweep store of grid ``g``: complete,
    or with ``partial`` any number of finished cells (only those are replayed). Read through
    ``store.open_results``: a damaged chunk is named with its cell."""
    from .. import store

    path = os.fspath(store_path)
    attrs = store.check_store(path)
    if attrs.get("tiring_kind", store.KIND) != store.KIND:
        raise ConfigError(f"replay: {path!r} is a {attrs.get('tiring_kind')} store, not a sweep store")
    store.same_grid(path, attrs, g, field="replay", advice="give the grid the store was swept with")
    ds = store.open_results(path)
    done = np.asarray(ds["done"].values, dtype=bool) & g.selected
    missing = sum(1 for c in g.cells() if not done[c])
    if missing and not partial:
        raise ConfigError(f"replay: {path!r} is not complete ({missing} of {len(g.cells())} cells "
                          f"not done); replay needs every cell (or --partial: the finished ones)")
    if not done.any():
        raise ConfigError(f"replay: {path!r} has no finished cell yet")
    return np.asarray(ds["lam"].values, dtype=np.float64), done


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


def regrets(held: np.ndarray, tuned: np.ndarray, exhaustive: np.ndarray) -> np.ndarray:
    """Held-out regret per cell: ``held [K, C]`` (mean lambda over the held-out seeds of every
    c_r), the tuner's and the exhaustive choices ``[K]`` (c_r indices). Returns [K]: held-out
    lambda at the exhaustive choice minus at the tuner's (negative: the tuner's does better)."""
    i = np.arange(len(held))
    return held[i, exhaustive] - held[i, tuned]


def figure5_error(cells: list, held: np.ndarray, tuned: np.ndarray, exhaustive: np.ndarray,
                  n_index: int) -> dict:
    """Figure 5 from both choices, on the held-out seeds: for every (algorithm, r) with cells at
    grid N index ``n_index``, the held-out lambda at the chosen c_r averaged over those cells'
    l_r (the curve of Figure 5), tuned and exhaustive. ``cells`` [K] grid index tuples (a, m, r,
    l), ``held [K, C]``, choices [K]. Returns {"points": {(a, r): (tuned, exhaustive)}, "error":
    the mean over the points of |tuned - exhaustive| (NaN without points)}."""
    i = np.arange(len(held))
    tu, ex = held[i, tuned], held[i, exhaustive]
    groups = {}
    for j, (a, m, r, _) in enumerate(cells):
        if m == n_index:
            groups.setdefault((a, r), []).append(j)
    points = {key: (float(tu[js].mean()), float(ex[js].mean())) for key, js in groups.items()}
    diffs = [abs(t - e) for t, e in points.values()]
    return {"points": points, "error": float(np.mean(diffs)) if diffs else float("nan")}


REFERENCES = {
    "second_best": "the second-best c_r by tuning-seed mean (all the tuning seeds' values)",
    "first_seed": "the best c_r on the first tuning seed alone, every c_r run (costs 1/k of the budget)",
    "smoothed": "the best tuning-seed mean after a Gaussian smoothing over 1 c_r index step (all values)",
    "random": "a c_r drawn at random (a fixed draw per split)",
}


def reference_choices(table: np.ndarray, order: np.ndarray) -> dict:
    """Choices made by simple rules from the full tuning table ``table [K, C, k]`` (``REFERENCES``):
    what the yardstick gives to an answer that is not a tuner's. Returns {name: [K] int}."""
    from scipy.ndimage import gaussian_filter1d

    mean = table.mean(axis=2)
    rng = np.random.default_rng(int(order[0]) * 1000 + int(order[-1]))  # fixed per split
    return {"second_best": np.argsort(-mean, axis=1, kind="stable")[:, 1],
            "first_seed": np.argmax(table[:, :, 0], axis=1),
            "smoothed": np.argmax(gaussian_filter1d(mean, 1.0, axis=1, mode="nearest"), axis=1),
            "random": rng.integers(0, table.shape[1], len(table))}


def figure5_n_index(g) -> int:
    """The grid N index Figure 5 is drawn at (as ``tiring plot``: N = 20 if present, else the first)."""
    ns = [int(n) for n in g.n_agents]
    return ns.index(20) if 20 in ns else 0


def _problems(g, done: np.ndarray) -> list:
    """The grid's tuning problems restricted to the finished cells ``done [A, M, R, L]``."""
    out = []
    for p in driver.problems(g):
        keep = [j for j, c in enumerate(p.cells) if done[c]]
        if keep:
            out.append(driver.Problem(p.algorithm, [p.cells[j] for j in keep], p.coords[keep]))
    return out


def _replay_split(g, lam: np.ndarray, done: np.ndarray, budget: float, k: int,
                  order: np.ndarray) -> dict:
    """The method replayed on every finished cell for one seed split (see ``replay_cells``)."""
    C = g.n_caut
    s = method.setting_for(C, k, budget)
    out = {"tuner": {}, "exhaustive": {}, "regret": {}, "evaluations": {}, "random": {}, "held": {}}
    for p in _problems(g, done):
        table = np.stack([lam[c][:, order[:k]] for c in p.cells])  # [K, C, k]
        held = np.stack([lam[c][:, order[k:]].mean(axis=1) for c in p.cells])  # [K, C]
        ev = np.full(table.shape, np.nan)
        chosen, _ = driver.search(p, ev, lambda want, t=table: [t[q] for q in want], s,
                                  driver.cap(p, C, k, budget))
        exhaustive = np.argmax(table.mean(axis=2), axis=1)
        regret = regrets(held, chosen, exhaustive)
        for j, cell in enumerate(p.cells):
            out["tuner"][cell], out["exhaustive"][cell] = int(chosen[j]), int(exhaustive[j])
            out["regret"][cell] = float(regret[j])
            out["evaluations"][cell] = ev[j]
            out["held"][cell] = held[j]
            out["random"][cell] = float(np.mean(held[j, exhaustive[j]] - held[j] <= 0.02))
    out["references"] = {}
    for p in _problems(g, done):
        table = np.stack([lam[c][:, order[:k]] for c in p.cells])
        for name, choice in reference_choices(table, order).items():
            out["references"].setdefault(name, {}).update(zip(p.cells, (int(x) for x in choice)))
    cells = list(out["regret"])
    out["figure5"] = figure5_error(cells, np.array([out["held"][c] for c in cells]),
                                   np.array([out["tuner"][c] for c in cells]),
                                   np.array([out["exhaustive"][c] for c in cells]), figure5_n_index(g))
    out["seeds"] = [int(x) for x in g.seeds[order]]
    return out


def _load(grid_or_path, store_path, budget, tuning_seeds, partial=False):
    from .. import grid as grid_mod

    g = grid_mod.load(grid_or_path)
    budget = driver.check_budget(budget)
    if "none" in g.algorithms:
        raise ConfigError("algorithms: 'none' has no cautiousness to tune")
    k = split_seeds(len(g.seeds), tuning_seeds)
    lam, done = _sweep_lam(store_path, g, partial)
    return g, lam, done, budget, k


def replay_cells(grid_or_path, store_path, *, budget: float = 0.1, tuning_seeds=None,
                 split: int = 0, partial: bool = False) -> dict:
    """The method replayed on every cell (with ``partial``: every finished cell). Returns per-cell
    dicts keyed by cell (grid index tuple): ``tuner`` and ``exhaustive`` (chosen c_r indices),
    ``regret``, ``held`` ([C] held-out mean lambda of every c_r), ``random`` (the share of c_r
    values within 0.02: the chance that a c_r picked at random is), ``evaluations`` {cell: [C, k]
    lambda the tuner saw, NaN elsewhere}; ``figure5`` (``figure5_error``'s dict) and ``seeds``
    (tuning seeds first)."""
    g, lam, done, budget, k = _load(grid_or_path, store_path, budget, tuning_seeds, partial)
    return _replay_split(g, lam, done, budget, k, split_order(len(g.seeds), split))


def _split_scores(r: dict, cells, C: int, k: int) -> dict:
    """One split's summary: within_0_02, regret mean and 95th percentile, Figure 5 error, budget."""
    regret = np.array([r["regret"][c] for c in cells])
    sims = sum(int(np.sum(~np.isnan(r["evaluations"][c]))) for c in cells)
    return {"within_0_02": float(np.mean(regret <= 0.02)), "regret_mean": float(regret.mean()),
            "regret_p95": float(np.percentile(regret, 95)), "figure5_error": r["figure5"]["error"],
            "budget": sims / (len(cells) * C * k), "simulations": sims}


def _pooled(runs: list, cells, C: int, k: int) -> dict:
    """The yardstick over ``runs`` (one replay per split) and ``cells``: regret pooled over every
    cell of every split (mean, 95th percentile, median, max), the Figure 5 error averaged over the
    splits (and its worst split), the old within-0.02 share, the budget."""
    regret = np.concatenate([[r["regret"][c] for c in cells] for r in runs])
    per = [_split_scores(r, cells, C, k) for r in runs]
    fig5 = np.array([p["figure5_error"] for p in per])
    w = np.array([p["within_0_02"] for p in per])
    return {"cells": len(cells), "regret_mean": float(regret.mean()),
            "regret_p95": float(np.percentile(regret, 95)), "regret_median": float(np.median(regret)),
            "regret_max": float(regret.max()),
            "figure5_error": float(np.mean(fig5)) if np.isfinite(fig5).any() else float("nan"),
            "figure5_error_worst_split": float(np.max(fig5)) if np.isfinite(fig5).any() else float("nan"),
            "within_0_02": float(w.mean()), "within_0_02_min": float(w.min()),
            "within_0_02_max": float(w.max()),
            "budget": float(np.mean([p["budget"] for p in per])),
            "same_choice": float(np.mean([r["tuner"][c] == r["exhaustive"][c] for r in runs for c in cells])),
            "random_within_0_02": float(np.mean([r["random"][c] for r in runs for c in cells]))}


def replay(grid_or_path, store_path, *, budget: float = 0.1, tuning_seeds=None,
           splits: int = 16, partial: bool = False) -> dict:
    """The held-out yardstick of the tuner on an exhaustive store (see the module text), over
    ``splits`` seed splits (``split_order``: split 0 tunes on the grid's first seeds, as a real
    tune does). With ``partial`` only the store's finished cells are replayed (each algorithm's
    surrogate then sees only those). Returns a JSON-able dict; ``per_algorithm`` and ``split0``
    hold the same fields for one algorithm's cells (the reference rules' too) and for split 0
    alone."""
    if isinstance(splits, bool) or not isinstance(splits, (int, np.integer)) or not 1 <= splits <= 1000:
        raise ConfigError(f"splits: must be an integer in [1, 1000], got {splits!r}")
    g, lam, done, budget, k = _load(grid_or_path, store_path, budget, tuning_seeds, partial)
    C, Z = g.n_caut, len(g.seeds)
    runs = [_replay_split(g, lam, done, budget, k, split_order(Z, j)) for j in range(splits)]
    cells = list(runs[0]["regret"])
    out = {"grid": g.name, "store": os.fspath(store_path), "method_version": method.Setting.version,
           "grid_cells": len(g.cells()),
           "partial": len(cells) < len(g.cells()), "splits": int(splits),
           "tuning_seeds": runs[0]["seeds"][:k], "held_out_seeds": runs[0]["seeds"][k:],
           "budget_limit": budget, "exhaustive_simulations": len(cells) * C * k,
           "store_simulations": len(cells) * C * Z,
           "figure5_points": len(runs[0]["figure5"]["points"]),
           "figure5_n_agents": int(g.n_agents[figure5_n_index(g)])}
    out.update(_pooled(runs, cells, C, k))
    out["simulations"] = int(round(out["budget"] * out["exhaustive_simulations"]))
    out["store_share"] = out["budget"] * k / Z
    first = _split_scores(runs[0], cells, C, k)
    out["split0"] = {**first, "regret_median": float(np.median([runs[0]["regret"][c] for c in cells])),
                     "regret_max": float(max(runs[0]["regret"][c] for c in cells))}
    per_alg = {}
    for a, alg in enumerate(g.algorithms):
        mine = [c for c in cells if c[0] == a]
        if mine:
            sub = [{**r, "figure5": figure5_error(mine, np.array([r["held"][c] for c in mine]),
                                                  np.array([r["tuner"][c] for c in mine]),
                                                  np.array([r["exhaustive"][c] for c in mine]),
                                                  figure5_n_index(g))} for r in runs]
            per_alg[alg] = _pooled(sub, mine, C, k)
            per_alg[alg]["references"] = {name: _reference_scores(g, runs, mine, name) for name in REFERENCES}
    out["per_algorithm"] = per_alg
    out["references"] = {name: _reference_scores(g, runs, cells, name) for name in REFERENCES}
    return out


def _reference_scores(g, runs: list, cells, name: str) -> dict:
    """The yardstick (regret mean and 95th percentile over cells and splits, Figure 5 error, within
    0.02) of the reference rule ``name`` over the same splits and cells as the tuner."""
    regret, fig5 = [], []
    for r in runs:
        choice = np.array([r["references"][name][c] for c in cells])
        held = np.array([r["held"][c] for c in cells])
        ex = np.array([r["exhaustive"][c] for c in cells])
        regret.append(regrets(held, choice, ex))
        fig5.append(figure5_error(cells, held, choice, ex, figure5_n_index(g))["error"])
    regret = np.concatenate(regret)
    return {"rule": REFERENCES[name], "regret_mean": float(regret.mean()),
            "regret_p95": float(np.percentile(regret, 95)), "figure5_error": float(np.mean(fig5)),
            "within_0_02": float(np.mean(regret <= 0.02))}


def format_replay(s: dict) -> str:
    """The replay summary as a few lines of text."""
    part = (f" (partial: {s['cells']} of the grid's {s['grid_cells']} cells finished)"
            if s["partial"] else "")
    lines = [f"{s['grid']} replayed on {s['store']}: {s['cells']} cells{part}, {s['splits']} seed "
             f"split(s); split 0 tunes on seeds {s['tuning_seeds']}, holds out {s['held_out_seeds']}",
             f"  budget {s['budget']:.1%} of the exhaustive simulations on the tuning seeds "
             f"({s['simulations']} of {s['exhaustive_simulations']}; {s['store_share']:.1%} of the "
             f"store's {s['store_simulations']})",
             f"  held-out regret over every cell of every split: mean {s['regret_mean']:.4f}, "
             f"95% {s['regret_p95']:.3f}, median {s['regret_median']:.3f}, max {s['regret_max']:.3f}",
             f"  Figure 5 error (N = {s['figure5_n_agents']}, {s['figure5_points']} points, held out): "
             f"{s['figure5_error']:.4f} on average over the splits, {s['figure5_error_worst_split']:.4f} "
             f"in the worst",
             f"  old yardstick: within 0.02 of the exhaustive choice in {s['within_0_02']:.1%} "
             f"({s['within_0_02_min']:.1%} to {s['within_0_02_max']:.1%} over the splits; a c_r "
             f"picked at random: {s['random_within_0_02']:.0%}); same c_r in {s['same_choice']:.0%}"]
    for name, ref in s["references"].items():
        lines.append(f"  reference {name:>11}: regret mean {ref['regret_mean']:.4f}, 95% "
                     f"{ref['regret_p95']:.3f}, Figure 5 error {ref['figure5_error']:.4f}, within 0.02 "
                     f"{ref['within_0_02']:.0%} ({ref['rule']})")
    for alg, a in s["per_algorithm"].items():
        lines.append(f"  {alg:>9}: {a['cells']:3d} cells, regret mean {a['regret_mean']:.4f}, 95% "
                     f"{a['regret_p95']:.3f}, Figure 5 error {a['figure5_error']:.4f}, within 0.02 "
                     f"{a['within_0_02']:.0%}, budget {a['budget']:.1%}")
    return "\n".join(lines)
