"""Sweeps: run a grid into a resumable zarr store, in-process or on a Dask cluster.

``run_grid`` validates everything (the grid, the options, the target path) before it creates or
touches anything, then runs every task whose cells are not yet ``done``. A task is whole cells of
one algorithm and N (``tiring.grid.Grid.tasks``: a pure function of the grid), the unit of
claims, writes and resume; in-process, consecutive tasks of one algorithm and N are merged into
one engine batch (a launch group, ``launch_swarms``), on Dask each task is one batch. Executors:

- in-process (default): Taichi in this process uses every core; consecutive tasks of one
  algorithm and N share a launch until it holds LAUNCH_SWARMS_PER_THREAD swarms per thread
  (``launch_swarms``), so small tasks still fill a many-core machine, and until its swarm blocks
  share out evenly over the threads (``_launch_groups``); the heaviest tasks run
  first, and a launch that only waits for OSQP answers lets the next run beside it
  (``_run_in_process``);
- ``workers=K``: a Dask ``LocalCluster`` of K single-threaded, spawned process workers, each with
  ``TIRING_CPU_THREADS = cores // K`` (read by ``tiring.runtime``); each worker starts Taichi once,
  lazily, at its first task;
- ``scheduler=ADDRESS``: an existing Dask scheduler (e.g. dask-jobqueue's ``SLURMCluster``).

Workers only compute: they return a task's metrics to the driver, which writes the task's chunks
and then marks its cells done, so a worker lost mid-task costs only that task (Dask reruns it
elsewhere). Several drivers may fill one store at once (a SLURM job array): each claims a task
before running it (``tiring.claims``), so none runs twice, and waits for the tasks others hold.
Rerunning the same command resumes; a cell that is done is never recomputed, a cell whose chunks
are damaged is (``tiring.integrity``), and since a task's values do not depend on which other
tasks ran before it, a resumed store equals an uninterrupted one exactly.
"""
from __future__ import annotations

import os
import socket
import sys
import time
import uuid

import numpy as np

from . import grid as grid_mod
from . import runtime, store as store_mod
from .errors import ConfigError, SimulationError, interruption_name
from .progress import Progress
from .result import METRICS


# ---------------------------------------------------------------- one task (runs in a worker)

def task_payload(g, task, arch: str, precision: str) -> dict:
    """Everything a worker needs for one task, as plain data: the task's plug-ins
    (``tiring.plugins.payload``), the store's metrics and which of them are counters."""
    from . import plugins, registry

    alg = task.algorithm
    return {
        "index": task.index,
        "plugins": plugins.payload([alg], [g.params[alg].get("rule", "ring")]),
        "metrics": list(g.metric_names),
        "counters": list(registry.counters_of(g.algorithms)),  # 0 where a method lacks one
        "algorithm": alg,
        "n_agents": int(g.n_agents[task.m]),
        "cells": [(float(g.radius[r]), float(g.sensing[l])) for r, l in task.cells],
        "cautiousness": None if alg == "none" else g.cautiousness[task.a].tolist(),
        "seeds": g.seeds.tolist(),
        "params": dict(g.params[alg]),
        "arch": arch,
        "precision": precision,
    }


def store_values(out: dict, metrics, counters, swarms: int) -> dict:
    """The store's per-simulation values of one launch: {metric: [swarms] float64} for every name
    in ``metrics``, from ``out`` (``engine.run_batch``'s metrics); a counter of another method
    (in ``counters``) is 0 where the launch's method lacks it, any other metric it lacks NaN."""
    counters = set(counters)
    return {m: (np.asarray(out[m], dtype=np.float64) if m in out
                else np.full(swarms, 0.0 if m in counters else np.nan)) for m in metrics}


def run_task(payload: dict, progress=None) -> dict:
    """Simulate one task; returns metrics [cells, C, Z] (C = 1 for 'none', broadcast later): every
    metric the store has (NaN for a rule's window metric this task's rule does not have). The
    task's plug-ins are loaded first (``tiring.plugins.ensure``: a worker process)."""
    from .engine import run_to_end

    return run_to_end(task_steps(payload, progress))


def task_runs(payload: dict) -> tuple[list, list]:
    """(Params, seed) of each of a task's runs, in store order (cell, c_r, seed): two lists."""
    from .params import Params

    alg = payload["algorithm"]
    seeds = payload["seeds"]
    swarm_params, swarm_seeds = [], []
    for radius, sensing in payload["cells"]:
        for c in payload["cautiousness"] or [None]:
            kw = dict(payload["params"])
            if c is not None:
                kw["cautiousness"] = c
            p = Params(algorithm=alg, n_agents=payload["n_agents"], radius=radius, sensing=sensing, **kw)
            swarm_params.extend([p] * len(seeds))
            swarm_seeds.extend(seeds)
    return swarm_params, swarm_seeds


def task_steps(payload: dict, progress=None):
    """``run_task`` as a generator of ``engine.run_steps``'s yields (``_run_in_process``
    interleaves launches with them); returns ``run_task``'s dict."""
    from . import plugins, runtime, twins
    from .engine import check_run, run_steps

    plugins.ensure(payload.get("plugins"))
    seeds = payload["seeds"]
    cauts = payload["cautiousness"] or [None]
    swarm_params, swarm_seeds = task_runs(payload)
    t0 = time.perf_counter()
    metrics, counters = payload.get("metrics", METRICS), payload.get("counters", ())

    def simulated(runs):
        run = check_run([swarm_params[i] for i in runs], [swarm_seeds[i] for i in runs],
                        arch=payload["arch"], precision=payload["precision"])
        out = yield from run_steps(run, progress)
        return out, store_values(out, metrics, counters, len(runs))

    first, twin = twins.distinct(swarm_params, swarm_seeds)  # twins run once (tiring.twins)
    out, values = yield from simulated(first)
    values = {m: v[twin] for m, v in values.items()}
    redo = twins.unconfirmed(swarm_params, first, twin, out["max_neighbours"])
    if redo:  # twins whose first run met a neighbour after all: simulated themselves
        _, again = yield from simulated(redo)
        for m, v in again.items():
            values[m][redo] = v
    wall = time.perf_counter() - t0
    shape = (len(payload["cells"]), len(cauts), len(seeds))
    return {
        "index": payload["index"],
        "values": {m: v.reshape(shape) for m, v in values.items()},
        "seconds": wall,
        "backend": runtime.actual_arch(),
        "provenance": runtime.provenance(payload["precision"]),
        "host": socket.gethostname(),
        "pid": os.getpid(),
    }


# ---------------------------------------------------------------- driver

def _check_options(workers, scheduler):
    if workers is not None and scheduler is not None:
        raise ConfigError("workers: give --workers or --scheduler, not both")
    if workers is not None:
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ConfigError(f"workers: expected an integer >= 1, got {workers!r}")
    if scheduler is not None:
        from . import checks

        checks.scheduler_address(scheduler)
    if workers is not None or scheduler is not None:
        try:
            import distributed  # noqa: F401
        except ImportError:
            raise ConfigError("workers: Dask is not installed (pip install 'tiring[cluster]')") from None


def _connect(workers, scheduler):
    """(client, cluster) for the Dask executors; (None, None) in-process."""
    if workers is None and scheduler is None:
        return None, None
    import logging

    import dask
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout="30s")
        except (OSError, TimeoutError) as e:
            raise ConfigError(f"scheduler: cannot connect to {scheduler!r}: {e}") from None
        return client, None
    threads = max(1, runtime.cores() // workers)
    with dask.config.set({"distributed.worker.multiprocessing-method": "spawn",
                          "distributed.scheduler.allowed-failures": 3}):
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address=None,
                               silence_logs=logging.ERROR,
                               env={"TIRING_CPU_THREADS": str(threads),
                                    "ENABLE_TAICHI_HEADER_PRINT": "0"})
        client = Client(cluster)
    return client, cluster


def run_grid(grid_or_path, out, *, workers: int | None = None, scheduler: str | None = None,
             overwrite: bool = False, arch: str | None = None, precision: str | None = None,
             progress: bool = True) -> dict:
    """Run (or resume) the sweep ``grid_or_path`` into the zarr store ``out``.

    grid_or_path: a preset name, a TOML path, a dict in the grid schema or a ``tiring.grid.Grid``.
    With ``workers``, Dask spawns processes that re-import the calling script: call this under
    ``if __name__ == "__main__":`` in a script.
    Returns a summary dict (store, grid, fingerprint, tasks_run, simulations_run, seconds, complete).
    Raises ConfigError (nothing created or changed) for bad input, SimulationError when tasks
    failed (the store keeps every finished task; rerun to retry the rest).
    """
    from . import env

    env.check_all()
    g = grid_mod.load(grid_or_path)
    _check_options(workers, scheduler)
    if workers is not None or scheduler is not None:
        from . import plugins

        plugins.check_shippable(g.algorithms, g.rules)
    out = os.fspath(out)
    action = store_mod.choose_action(out, g, overwrite=overwrite, arch=arch, precision=precision)
    arch, precision = action["arch"], action["precision"]
    _check_plugins(g, arch, precision)
    client, cluster = _connect(workers, scheduler)
    if action["action"] == "resume":
        store_mod.record_resume(out, g, action)
    try:
        if action["action"] in ("create", "replace"):
            store_mod.create(out, g, arch=arch, precision=precision,
                             replace=action["action"] == "replace")
        st = store_mod.Store(out)
        return _drive(g, st, client, arch=arch, precision=precision, progress=progress,
                      executor=("in-process" if client is None else
                                f"dask LocalCluster x{workers}" if cluster is not None else
                                f"dask {scheduler}"))
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()


def _check_plugins(g, arch, precision) -> None:
    """Compile and probe the grid's plug-ins here before the store is touched
    (``tiring.engine.check_plugins``; starts Taichi in this process when there are any)."""
    from . import registry, runtime
    from .engine import check_plugins

    if all(a in registry.BUILTIN for a in g.algorithms) and all(r in registry.BUILTIN for r in g.rules):
        return
    runtime.ensure(arch, precision)
    check_plugins(g.algorithms, g.rules, arch=arch, precision=precision)


def _pending(g, st, done=None):
    """The tasks with cells not yet done, each restricted to those cells."""
    done = st.done() if done is None else done
    pending = []
    for task in g.tasks():
        cells = [(r, l) for r, l in task.cells if not done[task.a, task.m, r, l]]
        if cells:
            per = g.cell_simulations(task.a)
            pending.append(grid_mod.Task(task.index, task.algorithm, task.a, task.m, cells, per * len(cells)))
    return pending


def _done_simulations(g, done) -> int:
    counts = (done & g.selected).sum(axis=(1, 2, 3))
    return int(sum(int(counts[a]) * g.cell_simulations(a) for a in range(len(g.algorithms))))


class _Writer:
    """This process's share of filling a store: claims tasks, writes their results, marks them
    done, releases them, and counts what it did."""

    def __init__(self, g, st, claims, bar):
        self.g, self.st, self.claims, self.bar = g, st, claims, bar
        self.tasks_run = self.simulations_run = 0
        self.failures = []
        self.live = []  # in-process launches running (_Live), oldest first
        self.done_sims = 0  # simulations done in the store when the last task was written
        self.backend_known = st.attrs.get("backend") is not None

    def label(self, t) -> str:
        return f"{self.g.name}: {t.algorithm} N={int(self.g.n_agents[t.m])}"

    def show(self, label: str) -> None:
        """The display at the store's simulations done plus the live launches' progress."""
        self.bar.update(self.done_sims + sum(r.moved for r in self.live), label)

    def claim(self, t):
        """``t`` restricted to its cells still not done, claimed; None when another writer holds
        it or nothing is left of it."""
        if not self.claims.try_claim(t.index):
            return None
        mine = [u for u in _pending(self.g, self.st) if u.index == t.index]
        if not mine:  # finished by another writer before this one claimed it
            self.claims.release(t.index)
            return None
        return mine[0]

    def finish(self, t, res) -> None:
        g, st = self.g, self.st
        vals = res["values"]
        if t.algorithm == "none":  # 'none' ignores c_r: the same values at every index
            vals = {k: np.broadcast_to(v, (v.shape[0], g.n_caut, v.shape[2])) for k, v in vals.items()}
        st.write_results(t.a, t.m, t.cells, vals)
        st.mark_done(t.a, t.m, t.cells, res["seconds"] / len(t.cells), time.time(),
                     provenance=res.get("provenance"), task=t.index)
        self.claims.release(t.index)
        if not self.backend_known and res.get("backend"):
            st.update_attrs(backend=res["backend"])
            self.backend_known = True
        self.tasks_run += 1
        self.simulations_run += t.simulations
        self.done_sims = _done_simulations(g, st.done())
        self.bar.mark(self.done_sims + sum(r.moved for r in self.live), self.label(t))

    def fail(self, t, error) -> None:
        self.failures.append((t, error))
        self.claims.release(t.index)


LAUNCH_SWARMS_PER_THREAD = 8  # in-process launches gather tasks until every thread has this many


def launch_swarms() -> int:
    """Swarms an in-process launch should hold to keep every CPU thread busy: the engine hands
    swarms to threads in blocks that give every thread at least two (``runtime.swarm_block``);
    ``_launch_groups`` then gathers more where the blocks would not share out evenly."""
    return LAUNCH_SWARMS_PER_THREAD * launch_threads()


def launch_threads() -> int:
    """The CPU threads an in-process launch runs on (TIRING_CPU_THREADS, else every core)."""
    return runtime.cpu_threads() or runtime.cores()


def _fits(g, t, swarms: int) -> bool:
    """Whether a launch of ``swarms`` swarms of task ``t``'s algorithm and N fits in memory (a
    choice of launch size, not a check: the grid's own tasks were checked when it loaded)."""
    from .memory import fits

    return fits(_launch_params(g, t), swarms)


def _launch_params(g, t):
    """The Params a launch of task ``t``'s algorithm and N is sized by (memory): the grid's first
    r and l_r."""
    return g.base_params(t.algorithm, int(g.n_agents[t.m]), float(g.radius[0]), float(g.sensing[0]))


LAUNCH_IDLE_MAX = 1 / 32  # a launch's swarm blocks may leave at most this share of the threads idle
LAUNCH_GROW_MAX = 4  # ... else it gathers up to this many times the swarms that reached its target


def _launch_groups(w, tasks, target: int, threads: int):
    """Claimed tasks in launch groups: consecutive tasks of one algorithm and N are gathered (each
    still claimed, written and marked done on its own) until a group holds ``target`` swarms and
    its swarm blocks share out evenly over the ``threads`` CPU threads (``runtime.idle_share`` at
    most LAUNCH_IDLE_MAX: quick-paper's cells of 240 swarms go two to a launch on 2 threads), or
    it holds LAUNCH_GROW_MAX times the swarms that reached the target, or the next task would not
    pass the memory check. Tasks stay the grid's partition: only launches grow with the core
    count, and a swarm's values do not depend on the batch it runs in."""
    from .engine import padded_size

    def full(swarms: int, reached: int, n_agents: int) -> bool:
        return reached > 0 and (
            swarms >= LAUNCH_GROW_MAX * reached
            or runtime.idle_share(swarms, padded_size(swarms, n_agents), threads) <= LAUNCH_IDLE_MAX)

    group: list = []
    swarms = reached = 0  # reached: the swarms when the group first held ``target``
    for t in tasks:
        n_agents = int(w.g.n_agents[t.m])
        if group and ((t.a, t.m) != (group[0].a, group[0].m) or full(swarms, reached, n_agents)
                      or not _fits(w.g, t, swarms + t.simulations)):
            yield group
            group, swarms, reached = [], 0, 0
        t = w.claim(t)
        if t is not None:
            group.append(t)
            swarms += t.simulations
            if not reached and swarms >= target:
                reached = swarms
    if group:
        yield group


def _split(group, res) -> list[dict]:
    """The results of a group's launch cut into one result per task (cells in group order; the
    wall time shared by simulations)."""
    out, first = [], 0
    total = sum(t.simulations for t in group)
    for t in group:
        cut = slice(first, first + len(t.cells))
        first += len(t.cells)
        part = dict(res, index=t.index, seconds=res["seconds"] * t.simulations / total)
        part["values"] = {k: v[cut] for k, v in res["values"].items()}
        out.append(part)
    return out


LIVE_LAUNCHES = 4  # in-process launches alive at once at most (one runs, the others wait)
WAIT_TURN_SECONDS = 0.005  # with several launches waiting, the wait on each in turn


def _heaviest_first(g, tasks) -> list:
    """``tasks`` with the algorithm and N of the most work per simulation first (N^2 x steps,
    the crowded all-pairs cost), the grid's order kept within one algorithm and N and between
    equals: a long task that ends waiting on answers (CBC's held swarms) then has the rest of
    the sweep to run beside it (``_run_in_process``)."""
    heaviest: dict = {}
    for t in tasks:
        N = int(g.n_agents[t.m])
        steps = max(g.base_params(t.algorithm, N, float(g.radius[r]), float(g.sensing[l])).n_steps
                    for r, l in t.cells)
        heaviest[(t.a, t.m)] = max(heaviest.get((t.a, t.m), 0), N * N * steps)
    return sorted(tasks, key=lambda t: -heaviest[(t.a, t.m)])


class _Live:
    """One launch group running in this process: its claimed tasks, its run (``task_steps``),
    the wait it yielded last (None: it can go on), the seconds spent in it, its results."""

    def __init__(self, w, group, arch, precision):
        from .memory import swarm_bytes

        t0 = group[0]
        self.group = group
        self.label = w.label(t0)
        self.first, self.moved = t0.simulations, 0.0
        launch = grid_mod.Task(t0.index, t0.algorithm, t0.a, t0.m, [c for t in group for c in t.cells],
                               sum(t.simulations for t in group))
        self.params, self.swarms = _launch_params(w.g, t0), launch.simulations
        self.bytes = launch.simulations * swarm_bytes(self.params, precision)
        self.steps = task_steps(task_payload(w.g, launch, arch, precision), progress=self._moved)
        self.wait, self.result, self.seconds = None, None, 0.0
        self.w = w

    def _moved(self, done: int, total: int) -> None:
        # the display moves through a launch's first task only: each task's end (written,
        # marked done) then has its own line, in order
        self.moved = self.first * done / max(total, 1)
        self.w.show(self.label)

    def step(self) -> None:
        """Resume the run until its next yield, or its end (``result``)."""
        t0 = time.perf_counter()
        try:
            self.wait = next(self.steps)
        except StopIteration as stop:
            self.wait, self.result = None, stop.value
        finally:
            self.seconds += time.perf_counter() - t0
        if self.result is not None:
            self.result["seconds"] = self.seconds

    def pause(self, timeout: float | None) -> None:
        """Wait (the wait it yielded) for at most ``timeout`` seconds, counted as its own."""
        t0 = time.perf_counter()
        self.wait(timeout)
        self.seconds += time.perf_counter() - t0

    def release(self) -> None:
        self.steps.close()
        for t in self.group:
            self.w.claims.release(t.index)


def _run_in_process(w, tasks, arch, precision) -> int:
    """Claim and run ``tasks`` in this process, a launch group at a time, the heaviest first
    (``_heaviest_first``); returns how many ran. While every launch that runs waits for answers
    from outside this process (CBC's held swarms near a run's end, ``tiring.cbc_stage``), the
    next group starts beside them (up to LIVE_LAUNCHES at once, as memory allows), and they
    take turns, a chunk at a time: the cores the waiting leaves idle go on with the sweep. A
    launch's results do not depend on what runs beside it (``engine.run_steps``). The seconds
    stored for a task are those spent in its own launch, waits while nothing else could run
    included."""
    from .memory import fits

    groups = _launch_groups(w, _heaviest_first(w.g, tasks), launch_swarms(), launch_threads())
    live: list[_Live] = w.live
    queued = None  # the next group, claimed, when it did not fit beside the live ones
    more, ran = True, 0
    w.done_sims = _done_simulations(w.g, w.st.done())
    try:
        while live or more or queued:
            for r in live:
                if r.wait is not None:
                    r.step()  # goes on where its answers are back, else yields its wait again
            going = [r for r in live if r.wait is None and r.result is None]
            if going:
                going[0].step()
            elif (queued or more) and len(live) < LIVE_LAUNCHES:
                if queued is None:
                    group = next(groups, None)
                    more = group is not None
                    queued = _Live(w, group, arch, precision) if more else None
                if queued is not None and (not live or fits(queued.params, queued.swarms,
                                                            precision, sum(r.bytes for r in live))):
                    live.append(queued)
                    w.show(queued.label)
                    queued = None
                elif queued is not None:
                    _wait_any(live)
            elif live:
                _wait_any(live)
            for r in [r for r in live if r.result is not None]:
                live.remove(r)
                for t, part in zip(r.group, _split(r.group, r.result)):
                    w.finish(t, part)
                ran += len(r.group)
    except BaseException:
        for r in live + ([queued] if queued is not None else []):
            r.release()
        live.clear()
        raise
    return ran


def _wait_any(live) -> None:
    """Wait until one of the live launches, all waiting, may go on (the only one: as long as it
    takes; several: a short wait on each in turn)."""
    waiting = [r for r in live if r.wait is not None]
    if len(waiting) == 1:
        waiting[0].pause(None)
        return
    for r in waiting:
        r.pause(WAIT_TURN_SECONDS)


def _run_on_dask(w, tasks, client, arch, precision) -> int:
    """Claim ``tasks`` (those no other writer holds), run them on the Dask cluster; returns how
    many it claimed."""
    from distributed import as_completed

    fp = w.g.fingerprint()[:12]
    by_key = {}
    for t in tasks:
        t = w.claim(t)
        if t is None:
            continue
        fut = client.submit(run_task, task_payload(w.g, t, arch, precision),
                            key=f"tiring-{fp}-{t.index}-{uuid.uuid4().hex[:6]}", pure=False,
                            priority=-t.index)
        by_key[fut.key] = (fut, t)
    for fut in as_completed([f for f, _ in by_key.values()]):
        t = by_key[fut.key][1]
        try:
            res = fut.result()
        except Exception as e:  # a task that failed (or whose workers kept dying)
            w.fail(t, e)
            continue
        finally:
            fut.release()
        w.finish(t, res)
    return len(by_key)


def _fill(w, client, arch, precision) -> None:
    """Run every task not yet done. Tasks that other writers hold are waited for (and taken
    over when their writer is gone), so that on return every cell is done or failed here."""
    failed: set[int] = set()
    while True:
        tasks = [t for t in _pending(w.g, w.st) if t.index not in failed]
        if not tasks:
            return
        if client is None:
            ran = _run_in_process(w, tasks, arch, precision)
        else:
            ran = _run_on_dask(w, tasks, client, arch, precision)
        failed |= {t.index for t, _ in w.failures}
        if ran == 0:  # everything left is being computed by other writers
            time.sleep(min(2.0, w.claims.ttl / 10))


def _repair(g, st, progress: bool) -> int:
    """Find damaged chunks; make the cells they lost not done (and rewrite what the grid
    determines). Returns how many done cells were lost."""
    from . import integrity

    dmg = integrity.scan(st.group)
    if not dmg:
        return 0
    with st.lock:
        dmg = integrity.scan(st.group)  # again, now that no other writer is marking cells
        lost = integrity.repair(st.group, g, dmg, store_mod.coordinates(g)) if dmg else 0
    if progress and dmg:
        print(f"{st.path}: damaged chunks found; {lost} cells will be recomputed:", file=sys.stderr)
        for line in integrity.describe_damage(st.group, dmg):
            print(f"  {line}", file=sys.stderr)
    return lost


def _drive(g, st, client, *, arch, precision, progress, executor):
    from .claims import Claims

    started = time.time()
    repaired = _repair(g, st, progress)
    done0 = st.done()
    tasks = _pending(g, st, done0)
    session = uuid.uuid4().hex
    claims = Claims(st.path, session)
    bar = Progress(g.name, g.total_simulations, done=_done_simulations(g, done0), unit="sims",
                   enabled=progress and bool(tasks))
    w = _Writer(g, st, claims, bar)
    ended = {}  # how the session ended, when not by finishing its work
    try:
        st.add_session({"id": session, "started": started, "executor": executor,
                        "host": socket.gethostname(), "pid": os.getpid(), "tasks": len(tasks),
                        "simulations": sum(t.simulations for t in tasks),
                        "repaired_cells": repaired})
        with bar:
            _fill(w, client, arch, precision)
    except BaseException as e:
        stop = interruption_name(e)
        ended = {"interrupted": stop} if stop else {"error": f"{type(e).__name__}: {e}"[:300]}
        raise
    finally:
        claims.close()
        st.update_session(session, finished=time.time(), tasks_run=w.tasks_run,
                          simulations_run=w.simulations_run, failed=len(w.failures), **ended)
    return _summary(g, st, w, tasks, time.time() - started, progress)


def _summary(g, st, w, tasks, elapsed, progress) -> dict:
    done = st.done()
    summary = {"store": st.path, "grid": g.name, "fingerprint": g.fingerprint(),
               "tasks_run": w.tasks_run, "simulations_run": w.simulations_run,
               "tasks_failed": len(w.failures), "seconds": elapsed,
               "complete": bool(np.all(done[g.selected]))}
    if progress:
        n_sel = int(g.selected.sum())
        state = "complete" if summary["complete"] else f"{int(done[g.selected].sum())}/{n_sel} cells done"
        if w.tasks_run or w.failures:
            print(f"{st.path}: {w.simulations_run:,} simulations in {elapsed:.1f} s ({state})",
                  file=sys.stderr)
        else:
            print(f"{st.path}: nothing to do ({state})", file=sys.stderr)
    if w.failures:
        t, e = w.failures[0]
        raise SimulationError(
            f"{len(w.failures)} of {len(tasks)} tasks failed (first: {t.algorithm} "
            f"N={int(g.n_agents[t.m])} r={g.radius[t.cells[0][0]]:g}: {type(e).__name__}: {e}); "
            f"the store keeps every finished task: rerun to retry the rest")
    return summary
