"""The tune store and the real tuning run: the method's requests simulated by the engine.

The tune store is a tiring store of kind "tune" (``tiring.store``: built beside its path and
renamed into place, UTC stamps). Besides the grid's coordinates it holds ``lam_eval`` [algorithm,
n_agents, radius, sensing, caut_index, seed] (lambda of every simulation the tuner ran, NaN
elsewhere) and beside it every other metric of a sweep store as ``<metric>_eval`` of the same
shape and units (``per_sim``; so the figures and claims that read more than lambda at the tuned
c_r can be drawn from a tune store), the per-cell answer (``best_cautiousness``, ``best_caut_index``, ``best_lam``,
``best_lam_std``, ``best_seeds``, ``simulations``) and ``done`` (the cell's answer is final;
an algorithm's answers are written when its whole search has ended, since each depends on every
evaluation of the algorithm). Attribute ``tuning_seeds``: the tune ran the grid's first that many
seeds only.
Every round's evaluations are written before the next round is planned, and the method is a pure
function of them, so a tune killed at any moment resumes exactly.
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass

import numpy as np

from .. import env
from ..errors import ConfigError, SimulationError
from . import method

KIND = "tune"
LAM = "lam_eval"
EVAL = "_eval"  # a sweep metric's name + EVAL: the tune store's array of it


def per_sim(g) -> dict:
    """{name: (units, long_name)} of a tune store's per-simulation arrays for grid ``g``: every
    metric of the grid's sweep store (``store.grid_metrics``) as ``<metric>_eval``, lambda's
    first (``lam_eval``: the tuner's input; NaN where not run)."""
    from ..store import grid_metrics

    return {m + EVAL: (units, f"{long_name}, of every simulation the tuner ran (NaN: not run)")
            for m, (units, long_name) in grid_metrics(g).items()}

CELL_ARRAYS = {
    "best_cautiousness": ("float64", np.nan, {"long_name": "best cautiousness c_r found",
                                              "units": "per algorithm"}),
    "best_caut_index": ("float64", np.nan, {"long_name": "index of the best c_r", "units": "1"}),
    "best_lam": ("float64", np.nan, {"long_name": "estimated mean lambda over the tuning seeds at "
                                                  "the best c_r (the seeds run, the rest from the "
                                                  "surrogate)", "units": "1"}),
    "best_lam_std": ("float64", np.nan, {"long_name": "standard deviation over those seeds",
                                         "units": "1"}),
    "best_seeds": ("float64", np.nan, {"long_name": "seeds run at the best c_r", "units": "1"}),
    "simulations": ("float64", np.nan, {"long_name": "simulations the tuner ran for the cell",
                                        "units": "1"}),
}


@dataclass
class Problem:
    """One algorithm's share of a grid: its cells (grid index tuples (a, m, r, l)) and their
    integer grid positions ``coords [K, 3]`` (indices of N, r and l_r)."""
    algorithm: str
    cells: list
    coords: np.ndarray


def problems(g) -> list[Problem]:
    """The grid's algorithms as separate tuning problems (c_r means something else in each)."""
    out = []
    for a, alg in enumerate(g.algorithms):
        cells = [c for c in g.cells() if c[0] == a]
        if cells:
            out.append(Problem(alg, cells, np.array([c[1:] for c in cells], dtype=np.int64)))
    return out


def check_budget(budget) -> float:
    if isinstance(budget, bool) or not isinstance(budget, (int, float)) or not (0 < budget <= 1):
        raise ConfigError(f"budget: must be in (0, 1], got {budget!r}")
    return float(budget)


def cap(problem: Problem, C: int, Z: int, budget: float) -> int:
    """Simulations the method may spend on one algorithm: ``budget`` of its exhaustive count."""
    return cap_for(len(problem.cells), C, Z, budget)


def cap_for(cells: int, C: int, Z: int, budget: float) -> int:
    """``cap`` for an algorithm of ``cells`` cells."""
    return int(budget * cells * C * Z + 1e-9)


def search(problem: Problem, ev: np.ndarray, evaluate, s: method.Setting, limit: int) -> tuple:
    """Drive the method on one algorithm to the end.

    ev: [K, C, Z] lambda so far (NaN: not run), filled in place; evaluate(requests) -> values for
    [(cell, c, seed)]. Returns each cell's answer: (index of c_r [K] int, its estimated mean
    lambda over the Z seeds [K] float). Every answer depends on the whole algorithm's
    evaluations (the surrogate), so answers exist only once the algorithm's search has ended.
    """
    rounds = method.Rounds(ev.shape)
    while True:
        want, _ = rounds.next(ev, problem.coords, s, limit)
        if not want:
            return method.answers(ev, problem.coords, s)
        for q, v in zip(want, evaluate(want)):
            if not np.isfinite(v):  # the method would ask for it again forever
                k, c, z = q
                raise SimulationError(f"tune: lambda is {v} for {problem.algorithm} cell "
                                      f"{problem.cells[k][1:]} at c_r index {c}, seed index {z}")
            ev[q] = v


# ---------------------------------------------------------------- the real run

class _Run:
    """Simulates requests with the engine and keeps the tune store up to date."""

    def __init__(self, g, grp, arch, precision, bar, report=None):
        self.g, self.grp, self.arch, self.precision, self.bar = g, grp, arch, precision, bar
        self.report = report  # report(n) after each round of n simulations (a worker process)
        self.ran = 0

    def evaluate(self, problem: Problem, ev: np.ndarray, want: list) -> list:
        from .. import registry, signals
        from ..engine import run_batch
        from ..sweep import store_values

        g = self.g
        values = [np.nan] * len(want)
        other = {m: [np.nan] * len(want) for m in g.metric_names if m + EVAL != LAM}
        by_n = {}
        seconds = {}  # cell index k -> engine wall seconds of its simulations (a launch's share)
        for i, (k, c, z) in enumerate(want):
            by_n.setdefault(problem.cells[k][1], []).append(i)
        for m, idx in by_n.items():
            swarm_params, seeds = [], []
            for i in idx:
                k, c, z = want[i]
                a, _, r, l = problem.cells[k]
                swarm_params.append(g.base_params(problem.algorithm, int(g.n_agents[m]),
                                                  float(g.radius[r]), float(g.sensing[l]),
                                                  float(g.cautiousness[a, c])))
                seeds.append(int(g.seeds[z]))
            out = run_batch(swarm_params, seeds, arch=self.arch, precision=self.precision)
            res = store_values(out, g.metric_names, registry.counters_of(g.algorithms), len(idx))
            for i in idx:
                k = want[i][0]
                seconds[k] = seconds.get(k, 0.0) + float(out["wall_seconds"]) / len(idx)
            for j, i in enumerate(idx):
                values[i] = float(res["lam"][j])
                for m in other:
                    other[m][i] = res[m][j]
        for (k, c, z), v in zip(want, values):
            ev[k, c, z] = v
        Z = ev.shape[2]
        with signals.protected():  # a chunk is never cut in two by Ctrl-C or a terminating driver
            for k in sorted({q[0] for q in want}):  # one chunk per cell, one writer per algorithm
                at = problem.cells[k] + (slice(None), slice(0, Z))
                mine = [(i, q) for i, q in enumerate(want) if q[0] == k]
                for m, v in other.items():  # lambda last: a value in lam_eval marks a simulation done
                    row = self.grp[m + EVAL][at]
                    for i, (_, c, z) in mine:
                        row[c, z] = v[i]
                    self.grp[m + EVAL][at] = row
                self.grp[LAM][at] = ev[k]
                spent = self.grp["task_seconds"][problem.cells[k]]
                self.grp["task_seconds"][problem.cells[k]] = (0.0 if np.isnan(spent) else spent) + seconds[k]
        self.ran += len(want)
        if self.bar is not None:
            self.bar.update(self.bar.completed + len(want))
        if self.report is not None:
            self.report(len(want))
        return values

    def finish(self, problem: Problem, ev: np.ndarray, best: np.ndarray, est: np.ndarray) -> None:
        """Write the answers of an algorithm whose search has ended (each cell's ``done`` last)."""
        done = self.grp["done"]
        for k, cell in enumerate(problem.cells):
            if not done[cell]:
                write_answer(self.grp, self.g, cell, ev[k], int(best[k]), float(est[k]))


def write_answer(grp, g, cell, evk: np.ndarray, best: int, estimate: float) -> None:
    """One cell's answer into the tune store; ``done`` is set last."""
    lam = evk[best][~np.isnan(evk[best])]
    grp["best_cautiousness"][cell] = g.cautiousness[cell[0], best]
    grp["best_caut_index"][cell] = best
    grp["best_lam"][cell] = estimate
    grp["best_lam_std"][cell] = float(np.std(lam)) if len(lam) else np.nan
    grp["best_seeds"][cell] = len(lam)
    grp["simulations"][cell] = float(np.sum(~np.isnan(evk)))
    grp["finished_at"][cell] = time.time()
    grp["done"][cell] = True


def tuning_seed_count(g, tuning_seeds) -> int:
    """How many of the grid's seeds (the first ones) a tune uses: all unless told."""
    Z = len(g.seeds)
    k = Z if tuning_seeds is None else tuning_seeds
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 1 <= k <= Z:
        raise ConfigError(f"tuning_seeds: must be an integer in [1, {Z}] (the grid's seeds), got "
                          f"{tuning_seeds!r}")
    return int(k)


def _open(out, g, budget, Z, *, overwrite, arch, precision):
    """The tune store at ``out`` for grid ``g`` (created, replaced or resumed) as an open zarr
    group, and the (arch, precision) to run with. Checks everything before touching anything."""
    import zarr

    from .. import store

    plan = store.choose_action(out, g, overwrite=overwrite, arch=arch, precision=precision,
                               kind=KIND, metrics=per_sim(g))
    C = g.n_caut
    settings = {a: method.setting_for(C, Z, budget).as_dict() for a in g.algorithms}
    if plan["action"] == "resume":
        store.record_resume(out, g, plan)
        attrs = store.read_attrs(os.fspath(out))
        if attrs.get("tuning_seeds", len(g.seeds)) != Z:
            raise ConfigError(f"tuning_seeds: the store was tuned on the first "
                              f"{attrs.get('tuning_seeds', len(g.seeds))} seeds; resuming with {Z} "
                              f"would change its answers (use --overwrite)")
        if attrs.get("budget") != budget:
            raise ConfigError(f"budget: the store was tuned with budget {attrs.get('budget')}; "
                              f"resuming with {budget} would change its answers (use --budget "
                              f"{attrs.get('budget')} or --overwrite)")
        if attrs.get("settings") != settings:
            raise ConfigError(f"out: {os.fspath(out)!r} was tuned by another version of the method; "
                              f"use --overwrite")
    else:
        store.create(out, g, arch=plan["arch"], precision=plan["precision"],
                     replace=plan["action"] == "replace", kind=KIND, metrics=per_sim(g),
                     cell_arrays=CELL_ARRAYS, attributes={"budget": budget, "settings": settings,
                                                              "tuning_seeds": Z})
    return zarr.open_group(os.fspath(out), mode="r+"), plan["arch"], plan["precision"]


def search_algorithm(run: "_Run", p: Problem, lam_eval: np.ndarray, C: int, Z: int, budget: float, *,
                     confirm: bool = False) -> None:
    """One algorithm's whole search, from the evaluations already in the store (``lam_eval``, the
    store's array), its answers written at the end; with ``confirm``, then ``confirm_answers``."""
    ev = np.stack([lam_eval[c][:, :Z] for c in p.cells])
    best, est = search(p, ev, lambda want: run.evaluate(p, ev, want), method.setting_for(C, Z, budget),
                       cap(p, C, Z, budget))
    run.finish(p, ev, best, est)
    if confirm:
        confirm_answers(run, p, ev)


def confirm_answers(run: "_Run", p: Problem, ev: np.ndarray) -> int:
    """Run every answered cell's answer on the tuning seeds it was not run on, beyond the budget
    (at most Z - 1 simulations a cell), so that its ``best_lam`` is its measured mean over every
    tuning seed, not an estimate: an answer is often a value run on a few seeds or none (the
    surrogate put it first). The answers do not change; ``simulations`` keeps counting the
    search's simulations only (a cell's confirmation is its ``lam_eval`` count minus that).
    ``ev [K, C, Z]``: the algorithm's evaluations, filled in place. Idempotent: a cell is
    confirmed once its ``best_seeds`` is Z, which is written after its simulations. Returns the
    simulations run."""
    from .. import signals

    Z = ev.shape[2]
    grp = run.grp
    left, best = unconfirmed(grp, Z), np.asarray(grp["best_caut_index"][...])
    todo = [(k, int(best[cell])) for k, cell in enumerate(p.cells) if left[cell]]
    want = [(k, c, z) for k, c in todo for z in range(Z) if np.isnan(ev[k, c, z])]
    if want:
        run.evaluate(p, ev, want)
    with signals.protected():
        for k, c in todo:
            lam = ev[k, c]
            cell = p.cells[k]
            grp["best_lam"][cell] = float(np.mean(lam))
            grp["best_lam_std"][cell] = float(np.std(lam))
            grp["best_seeds"][cell] = Z
    return len(want)


def unconfirmed(grp, Z: int) -> np.ndarray:
    """Cells answered but not yet confirmed on all Z tuning seeds (``confirm_answers``): [A, M, R, L]
    bool."""
    return np.asarray(grp["done"][...], bool) & (np.asarray(grp["best_seeds"][...]) < Z)


def _worker_count(g, todo: list, workers) -> int:
    """Processes for the algorithms still to tune: one per algorithm, at most ``workers`` (default:
    the cores); 1 (this process) when a plug-in was registered from Python here and cannot be
    loaded by another process."""
    from .. import plugins, runtime

    specs = plugins.payload(g.algorithms, g.rules)
    if any(spec["kind"] == "python" for spec in specs):
        return 1
    return min(len(todo), workers or runtime.cores())


def _worker(job: dict, queue) -> None:
    """A worker process: one algorithm's search (``search_algorithm``) on the tune store, each
    round's simulations reported to the driver as ("ran", n); an error as ("error", text); an
    interruption ends it quietly (the driver reports it)."""
    import zarr

    from .. import grid as grid_mod, plugins, signals
    from ..errors import Interrupted

    try:
        with signals.raising():
            plugins.ensure(job["plugins"])
            g = grid_mod.load(job["grid"])
            p = next(q for q in problems(g) if q.algorithm == job["algorithm"])
            grp = zarr.open_group(job["out"], mode="r+")
            run = _Run(g, grp, job["arch"], job["precision"], None, report=lambda n: queue.put(("ran", n)))
            search_algorithm(run, p, grp[LAM][...], g.n_caut, job["Z"], job["budget"],
                             confirm=job["confirm"])
    except (Interrupted, KeyboardInterrupt):
        signals.settle()  # let zarr's background writes land before the interpreter exits
        raise SystemExit(130)
    except BaseException as e:  # noqa: BLE001 - the driver shows it and stops
        queue.put(("error", f"{job['algorithm']}: {e}"))
        raise SystemExit(1)


def _jobs(grid_or_path, g, todo: list, common: dict) -> list[dict]:
    """One worker's job per algorithm of ``todo``: the grid as given (or the loaded grid), the
    algorithm, its plug-ins, and ``common`` (out, Z, budget, arch, precision, confirm)."""
    from .. import plugins

    source = grid_or_path if isinstance(grid_or_path, (str, os.PathLike, dict)) else g
    source = os.fspath(source) if isinstance(source, os.PathLike) else source
    return [{"grid": source, "algorithm": p.algorithm, "plugins": plugins.payload([p.algorithm], g.rules),
             **common} for p in todo]


def _in_workers(jobs: list, workers: int, bar) -> int:
    """The searches of ``jobs`` (``_jobs``) in ``workers`` processes at a time, one algorithm each.
    The algorithms are independent problems and each writes only its own cells' chunks
    (``lam_eval`` and the metrics per cell, the answers one chunk per algorithm), so the store and
    its answers are the ones one process would make. Returns the simulations run."""
    import multiprocessing as mp
    import queue as queue_mod

    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    pending, running, ran, error = list(jobs), [], 0, None
    try:
        while (pending or running) and error is None:
            while pending and len(running) < workers:
                proc = ctx.Process(target=_worker, args=(pending.pop(0), queue), daemon=True)
                proc.start()
                running.append(proc)
            try:
                kind, value = queue.get(timeout=0.5)
                if kind == "ran":
                    ran += value
                    bar.update(bar.completed + value)
                else:
                    error = value
            except queue_mod.Empty:  # look at the processes
                pass
            for proc in [q for q in running if not q.is_alive()]:
                running.remove(proc)
                if proc.exitcode != 0 and error is None:
                    error = f"a worker process ended with exit code {proc.exitcode}"
        while not queue.empty():  # the last rounds' counts, and a worker's own error message
            kind, value = queue.get()
            if kind == "ran":
                ran += value
                bar.update(bar.completed + value)
            elif error is None or error.startswith("a worker process ended"):
                error = value
    finally:
        for proc in running:
            proc.terminate()
        for proc in running:
            proc.join()
    if error is not None:
        raise SimulationError(f"tune: {error}")
    return ran


def tune(grid_or_path, out, *, budget: float = 0.1, tuning_seeds=None, overwrite: bool = False,
         arch=None, precision=None, progress: bool = True, workers: int | None = None,
         confirm: bool = False) -> dict:
    """Tune every cell of a grid into the tune store ``out`` (resumable) on the grid's first
    ``tuning_seeds`` seeds (all by default; the rest stay unrun, held out for judging the tune
    against an exhaustive sweep). Returns a summary. With ``confirm``, every answer is then run on
    the tuning seeds it lacks (``confirm_answers``: beyond the budget, answers unchanged), also in
    a store tuned before without it.

    The grid's algorithms are separate problems: with several cores each is searched in its own
    process (``workers`` at a time, default one per core; 1: all in this process), with the same
    simulations and answers as one process."""
    from .. import grid as grid_mod
    from ..progress import Progress

    env.check_all()
    g = grid_mod.load(grid_or_path)
    budget = check_budget(budget)
    if "none" in g.algorithms:
        raise ConfigError("algorithms: 'none' has no cautiousness to tune")
    if out is None or not os.fspath(out):
        raise ConfigError("out: give the tune store's path (--out), or --replay STORE")
    Z = tuning_seed_count(g, tuning_seeds)
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ConfigError(f"workers: must be an integer >= 1, got {workers!r}")
    grp, arch, precision = _open(out, g, budget, Z, overwrite=overwrite, arch=arch,
                                     precision=precision)
    C = g.n_caut
    probs = problems(g)
    lam_eval = grp[LAM][...]
    spent0 = int(np.sum(~np.isnan(lam_eval)))
    total = sum(cap(p, C, Z, budget) for p in probs)  # at most
    t0 = time.perf_counter()
    done = np.asarray(grp["done"][...], bool)
    left = unconfirmed(grp, Z) if confirm else np.zeros_like(done)
    todo = [p for p in probs for idx in [tuple(np.array(p.cells).T)]
            if not done[idx].all() or left[idx].any()]
    if confirm:
        total += sum(len(p.cells) * (Z - 1) for p in probs)  # at most
    workers = _worker_count(g, todo, workers)
    with Progress(f"tune {g.name}", total, done=spent0, enabled=progress) as bar:
        if workers <= 1:
            run = _Run(g, grp, arch, precision, bar)
            for p in todo:
                search_algorithm(run, p, lam_eval, C, Z, budget, confirm=confirm)
            ran = run.ran
        else:
            jobs = _jobs(grid_or_path, g, todo, {"out": os.fspath(out), "Z": Z, "budget": budget,
                                                 "arch": arch, "precision": precision,
                                                 "confirm": confirm})
            ran = _in_workers(jobs, workers, bar)
    return {"store": os.fspath(out), "grid": g.name, "cells": len(g.cells()), "simulations_run": ran,
            "simulations": int(np.sum(~np.isnan(grp[LAM][...]))), "seconds": time.perf_counter() - t0,
            "exhaustive_simulations": len(g.cells()) * C * Z, "budget": budget, "tuning_seeds": Z}


def open_tune(path):
    """A tune store as an ``xarray.Dataset`` (``tiring.store.open_results``, the one opener)."""
    from ..store import open_results

    return open_results(path)
