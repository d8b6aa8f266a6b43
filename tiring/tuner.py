"""``tiring tune``: each cell's best cautiousness with a fraction of the exhaustive simulations.

For every cell of a grid (algorithm, N, r, l_r) the tuner searches the grid's cautiousness values
c_0 .. c_{C-1} (already spaced on the method's linear or log scale) and the grid's seeds
z_0 .. z_{Z-1}, in three stages:

1. *coarse*: n1 values evenly spread over the whole index range, each on the first z1 seeds (a
   global look, since lambda(c_r) can have several local maxima);
2. *refine*: around the L best values so far, the midpoints towards their neighbours, halving the
   gap until it reaches one grid step (each on the same z1 seeds: common random numbers make the
   comparison sharper than the noise of the absolute level);
3. *race*: the P best values run on more and more seeds (z1, 2 z1, 4 z1, ... Z), the worse half
   dropped at each level; the survivors (1 or 2) run on all Z seeds.

The answer is the survivor with the best mean lambda over **all** Z seeds, so the reported lambda
is an honest full-seed estimate, exactly the number the exhaustive sweep gives for that c_r. The
stage sizes (z1, n1, L, P, survivors) are the richest setting whose worst-case cost fits the budget
(``budget`` x C x Z simulations per cell, 10% by default).

The planner is a pure function of the evaluations made so far (``lam_eval [C, Z]``, NaN where not
run), replayed stage by stage: the tune store keeps every evaluation, so an interrupted tune
resumes exactly where it stopped and ends with the same answer. All pending cells of one algorithm
and N are evaluated together in one engine batch per round.
"""
from __future__ import annotations

import math
import os
import shutil
import signal
import time
import uuid
from dataclasses import dataclass

import numpy as np

from .errors import ConfigError

KIND = "tune"
STORE_FORMAT = 1
CELL_DIMS = ("algorithm", "n_agents", "radius", "sensing")


@dataclass(frozen=True)
class Setting:
    z1: int  # seeds in the coarse and refine stages
    n1: int  # coarse values
    leaders: int  # values refined around per round
    pool: int  # values entering the race
    survivors: int  # values run on all seeds


def _levels(z1: int, Z: int) -> list[int]:
    out, z = [], z1
    while z < Z:
        out.append(z)
        z *= 2
    out.append(Z)
    return out


def worst_cost(s: Setting, C: int, Z: int) -> int:
    """Simulations the planner can spend at most on one cell with setting ``s``."""
    n1 = min(s.n1, C)
    cost = n1 * s.z1
    gap = (C - 1) / max(n1 - 1, 1)
    while gap > 1:
        gap /= 2
        cost += 2 * s.leaders * s.z1
    levels = _levels(s.z1, Z)
    pool = s.pool
    for prev, z in zip(levels, levels[1:]):
        pool = max(s.survivors, pool // 2) if z < Z else s.survivors
        cost += pool * (z - prev)
    return min(cost, C * Z)


def choose_setting(C: int, Z: int, budget: float) -> Setting:
    """The richest setting whose worst-case cost is within ``budget * C * Z``."""
    limit = budget * C * Z
    options = []
    for z1 in (6, 4, 3, 2, 1):
        for div in (4, 5, 6, 8, 10, 14):
            for leaders in (3, 2, 1):
                for pool, survivors in ((6, 2), (4, 2), (3, 2), (2, 2), (4, 1), (3, 1), (2, 1)):
                    n1 = max(3, int(round(C / div)))
                    options.append(Setting(min(z1, Z), min(n1, C), leaders, pool, survivors))
    # richness: two survivors on all seeds first (the final full-seed comparison is exact), then
    # coarse coverage, the race, refinement (chosen on synthetic multi-modal landscapes, see
    # tests/test_tune.py)
    def rich(s):
        return (s.survivors, min(s.n1, C) * min(s.z1, 4), s.pool, s.leaders, s.z1)

    fitting = [s for s in options if worst_cost(s, C, Z) <= limit]
    if not fitting:
        return Setting(1, min(3, C), 1, 2, 1)
    return max(fitting, key=rich)


def _mean(ev: np.ndarray, c: int, z: int) -> float:
    return float(np.mean(ev[c, :z]))


def plan(ev: np.ndarray, s: Setting):
    """Next evaluations for one cell, or the final answer.

    ev: [C, Z] lambda of every (cautiousness index, seed index) run so far, NaN elsewhere.
    Returns ("run", [(c, z), ...]) or ("done", best_index).
    """
    C, Z = ev.shape
    z1 = min(s.z1, Z)

    def missing(cands, z):
        return [(c, k) for c in cands for k in range(z) if math.isnan(ev[c, k])]

    known = sorted({int(round(x)) for x in np.linspace(0, C - 1, min(s.n1, C))})
    need = missing(known, z1)
    if need:
        return "run", need
    gap = (C - 1) / max(len(known) - 1, 1)
    while gap > 1:  # refine: replayed round by round from the candidates known at that round
        gap /= 2
        leaders = sorted(known, key=lambda c: (-_mean(ev, c, z1), c))[: s.leaders]
        new = set()
        for c in leaders:
            for nb in (int(round(c - gap)), int(round(c + gap))):
                if 0 <= nb < C and nb not in known:
                    new.add(nb)
        need = missing(sorted(new), z1)
        if need:
            return "run", need
        known = sorted(set(known) | new)
    pool = sorted(known, key=lambda c: (-_mean(ev, c, z1), c))[: s.pool]
    levels = _levels(z1, Z)
    for prev, z in zip(levels, levels[1:]):
        keep = max(s.survivors, len(pool) // 2) if z < Z else s.survivors
        pool = sorted(pool, key=lambda c: (-_mean(ev, c, prev), c))[:keep]
        need = missing(pool, z)
        if need:
            return "run", need
    best = sorted(pool, key=lambda c: (-_mean(ev, c, Z), c))[0]
    return "done", int(best)


# ---------------------------------------------------------------- the tune store

def _create(path, g, setting_for, arch, precision, budget):
    import zarr
    from . import __version__

    path = os.path.abspath(os.fspath(path))
    parent = os.path.dirname(path)
    os.makedirs(parent, exist_ok=True)
    tmp = os.path.join(parent, f".{os.path.basename(path)}.creating-{uuid.uuid4().hex[:8]}")
    A, M, R, L, C, Z = g.shape
    try:
        attrs = {"tiring_store": STORE_FORMAT, "tiring_kind": KIND, "grid": g.spec(),
                 "grid_name": g.name, "fingerprint": g.fingerprint(), "tiring_version": __version__,
                 "precision": precision, "arch": arch, "budget": budget,
                 "settings": {a: vars(setting_for(a)) for a in g.algorithms},
                 "created": time.strftime("%Y-%m-%dT%H:%M:%S")}
        grp = zarr.open_group(tmp, mode="w-", zarr_format=3, attributes=attrs)

        def arr(name, data, dims, attrs, fill=None):
            data = np.asarray(data)
            a = grp.create_array(name, shape=data.shape, dtype=data.dtype if data.dtype.kind != "U" else str,
                                 dimension_names=list(dims), attributes=attrs, fill_value=fill)
            a[...] = data

        arr("algorithm", np.array(g.algorithms, dtype=str), ["algorithm"],
            {"long_name": "collision-avoidance method F"})
        arr("n_agents", g.n_agents.astype(np.int64), ["n_agents"], {"long_name": "agents per swarm N", "units": "1"})
        arr("radius", g.radius, ["radius"], {"long_name": "agent radius r", "units": "length"})
        arr("sensing", g.sensing, ["sensing"], {"long_name": "sensing (neighbour) radius l_r", "units": "length"})
        arr("caut_index", np.arange(C, dtype=np.int64), ["caut_index"],
            {"long_name": "index of the cautiousness value within its algorithm's range", "units": "1"})
        arr("seed", g.seeds.astype(np.int64), ["seed"], {"long_name": "random seed of the initial headings", "units": "1"})
        arr("cautiousness", g.cautiousness, ["algorithm", "caut_index"],
            {"long_name": "cautiousness c_r (per algorithm)", "units": "per algorithm (orca: s; others: 1)"},
            fill=np.nan)
        grp.create_array("lam_eval", shape=(A, M, R, L, C, Z), chunks=(1, 1, 1, 1, C, Z), dtype="float64",
                         fill_value=np.nan, dimension_names=list(CELL_DIMS) + ["caut_index", "seed"],
                         attributes={"units": "1", "long_name": "lambda of every simulation the tuner ran"})
        for name, long_name, units in (
                ("best_cautiousness", "best cautiousness c_r found", "per algorithm"),
                ("best_caut_index", "index of the best c_r", "1"),
                ("best_lam", "mean lambda over all seeds at the best c_r", "1"),
                ("best_lam_std", "standard deviation over seeds of lambda at the best c_r", "1"),
                ("simulations", "simulations the tuner ran for the cell", "1")):
            grp.create_array(name, shape=(A, M, R, L), chunks=(1, M, R, L), dtype="float64",
                             fill_value=np.nan, dimension_names=list(CELL_DIMS),
                             attributes={"units": units, "long_name": long_name})
        grp.create_array("selected", shape=(A, M, R, L), chunks=(1, M, R, L), dtype="bool", fill_value=False,
                         dimension_names=list(CELL_DIMS), attributes={"long_name": "cell is part of the grid"})[...] = g.selected
        grp.create_array("done", shape=(A, M, R, L), chunks=(1, M, R, L), dtype="bool", fill_value=False,
                         dimension_names=list(CELL_DIMS), attributes={"long_name": "cell tuned"})
        os.replace(tmp, path)
    finally:
        if os.path.lexists(tmp):
            shutil.rmtree(tmp, ignore_errors=True)


def _open_checked(path, g, overwrite):
    """'create', 'resume' or 'replace' after checking that ``path`` may be used (nothing written)."""
    import json

    path = os.fspath(path)
    if not os.path.lexists(path):
        parent = os.path.dirname(os.path.abspath(path))
        probe = parent
        while not os.path.exists(probe):
            probe = os.path.dirname(probe)
        if not os.access(probe, os.W_OK):
            raise ConfigError(f"out: cannot write under {probe!r}")
        return "create"
    meta = os.path.join(path, "zarr.json")
    if not os.path.isdir(path) or not os.path.isfile(meta):
        if os.path.isdir(path) and not os.listdir(path):
            return "create"
        raise ConfigError(f"out: {path!r} exists and is not a tiring tune store")
    try:
        attrs = json.load(open(meta)).get("attributes", {})
    except (OSError, ValueError):
        raise ConfigError(f"out: {path!r} is not a tiring tune store") from None
    if attrs.get("tiring_kind") != KIND:
        raise ConfigError(f"out: {path!r} is not a tiring tune store")
    if attrs.get("fingerprint") != g.fingerprint():
        if not overwrite:
            raise ConfigError(f"out: {path!r} was made from another grid ({attrs.get('grid_name')!r}); "
                              f"use --overwrite to replace it")
        return "replace"
    return "resume"


def tune(grid_or_path, out, *, budget: float = 0.1, overwrite: bool = False, arch=None,
         precision=None, progress: bool = True) -> dict:
    """Tune every cell of a grid into the tune store ``out`` (resumable). Returns a summary."""
    import zarr
    from . import grid as grid_mod, runtime
    from .engine import run_batch

    g = grid_mod.load(grid_or_path)
    if isinstance(budget, bool) or not isinstance(budget, (int, float)) or not (0 < budget <= 1):
        raise ConfigError(f"budget: must be in (0, 1], got {budget!r}")
    arch, precision = runtime.check(arch, precision)
    A, M, R, L, C, Z = g.shape
    if "none" in g.algorithms:
        raise ConfigError("algorithms: 'none' has no cautiousness to tune")
    settings = {a: choose_setting(C, Z, budget) for a in g.algorithms}
    action = _open_checked(out, g, overwrite)
    if action == "replace":
        shutil.rmtree(out)
    if action in ("create", "replace"):
        _create(out, g, settings.get, arch, precision, budget)
    grp = zarr.open_group(os.fspath(out), mode="r+")
    done = grp["done"][...]
    cells = [c for c in g.cells() if not done[c]]
    evals = {c: grp["lam_eval"][c] for c in cells}
    expected = {a: worst_cost(settings[g.algorithms[a]], C, Z) for a in range(A)}
    total = sum(expected[c[0]] for c in g.cells())
    spent0 = sum(int(np.sum(~np.isnan(grp["lam_eval"][c]))) for c in g.cells() if done[c])
    spent0 += sum(int(np.sum(~np.isnan(v))) for v in evals.values())
    t0 = time.perf_counter()
    ran = rounds = 0
    crash_after = int(os.environ.get("TIRING_TUNE_CRASH", "0") or 0)
    bar = _bar(total, spent0, g.name) if progress else None
    try:
        groups = {}
        for c in cells:
            groups.setdefault((c[0], c[1]), []).append(c)
        for (a, m), group in groups.items():
            alg = g.algorithms[a]
            s = settings[alg]
            pending = list(group)
            while pending:
                requests, finished = [], []
                for cell in pending:
                    kind, what = plan(evals[cell], s)
                    if kind == "done":
                        finished.append((cell, what))
                    else:
                        requests.extend((cell, ci, zi) for ci, zi in what)
                for cell, best in finished:
                    _finish(grp, g, cell, evals[cell], best)
                    pending.remove(cell)
                if not requests:
                    continue
                plist, seeds = [], []
                for (a_, m_, r_, l_), ci, zi in requests:
                    plist.append(g.base_params(alg, int(g.n_agents[m_]), float(g.radius[r_]),
                                               float(g.sensing[l_]), float(g.cautiousness[a_, ci])))
                    seeds.append(int(g.seeds[zi]))
                base = ran

                def prog(d, n, base=base, k=len(requests)):
                    if bar:
                        bar.update(spent0 + base + k * d / max(n, 1))

                res = run_batch(plist, seeds, arch=arch, precision=precision, progress=prog)
                touched = set()
                for (cell, ci, zi), lam in zip(requests, res["lam"]):
                    evals[cell][ci, zi] = lam
                    touched.add(cell)
                for cell in touched:  # one chunk per cell; this process is the only writer
                    grp["lam_eval"][cell] = evals[cell]
                ran += len(requests)
                rounds += 1
                if crash_after and rounds >= crash_after:  # test hook: die like kill -9
                    os.kill(os.getpid(), signal.SIGKILL)
                if bar:
                    bar.update(spent0 + ran)
    finally:
        if bar:
            bar.close()
    return {"store": os.fspath(out), "grid": g.name, "cells": len(g.cells()), "simulations_run": ran,
            "seconds": time.perf_counter() - t0,
            "exhaustive_simulations": len(g.cells()) * C * Z,
            "settings": {a: vars(s) for a, s in settings.items()}}


def _finish(grp, g, cell, ev, best):
    lam = ev[best]
    grp["best_cautiousness"][cell] = g.cautiousness[cell[0], best]
    grp["best_caut_index"][cell] = best
    grp["best_lam"][cell] = float(np.mean(lam))
    grp["best_lam_std"][cell] = float(np.std(lam))
    grp["simulations"][cell] = float(np.sum(~np.isnan(ev)))
    grp["done"][cell] = True  # last: the cell's results are in place


class _bar:
    def __init__(self, total, done, label):
        from rich.console import Console
        from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn,
                                   TimeRemainingColumn)

        self.p = Progress(TextColumn(f"tune {label}"), BarColumn(), MofNCompleteColumn(),
                          TextColumn("sims (at most)"), TimeRemainingColumn(),
                          console=Console(stderr=True))
        self.p.start()
        self.t = self.p.add_task("tune", total=total, completed=done)

    def update(self, done):
        self.p.update(self.t, completed=done)

    def close(self):
        self.p.stop()


def open_tune(path):
    """A tune store as an ``xarray.Dataset``."""
    import xarray as xr

    return xr.open_zarr(os.fspath(path), consolidated=False)
