"""The engine: the one runner of every method (``simulate``, ``run_batch``, ``control``: SPEC 7).

``run_batch`` advances S independent swarms that share an algorithm and N but may differ in every
other parameter (per-swarm data, so one compiled kernel serves a whole sweep). The engine
validates the batch, pads it to a shared size (``padded_size``), allocates and loads its state,
grows the neighbour lists when one overflows (``grow_neighbour_capacity``, capped by
TIRING_MAX_NEIGHBOUR_MB), runs it in chunks of about CHUNK_SECONDS and assembles the results.
What happens inside a chunk is the method's stage (``tiring.stage``, named in
``tiring.registry``): the default one runs ``tiring.kernels.step``'s kernel, CBC's answers the
agents its kernel holds with OSQP (``tiring.cbc_stage``).
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable, Iterable, Sequence

import numpy as np

from . import runtime, registry, signals
from .errors import ConfigError, SimulationError
from .initial import initial_state
from .memory import (HASH_CROSSOVER, check_batch, history_slots, neighbour_list_bytes,  # noqa: F401
                     neighbour_list_start, neighbour_mode, swarm_bytes)
from .params import Params
from .result import Result

CHUNK_MAX = 8192  # steps per launch at most; Python returns between launches (progress, Ctrl-C)
CHUNK_SECONDS = 0.4  # aim for launches of about this long
CHUNK_FIRST = 2**18  # agent-steps of the first launch (a few milliseconds at any measured rate)

MAX_NEIGHBOUR_MB = 4096  # default cap on the neighbour lists [S, N, K] i32 (TIRING_MAX_NEIGHBOUR_MB)


def grow_neighbour_capacity(K: int, N: int, S: int) -> int:
    """The capacity after a neighbour list overflowed K: 2K (at most N - 1). Raises
    SimulationError, saying what to raise, when the lists of S swarms would pass the cap."""
    from . import env

    new = min(N - 1, 2 * K)
    limit = env.value("TIRING_MAX_NEIGHBOUR_MB")
    mib = padded_size(S, N) * neighbour_list_bytes(N, new) / 2**20
    if mib > limit:
        raise SimulationError(
            f"neighbour lists: an agent has more than {K} neighbours; {S} swarms x {N} agents x "
            f"{new} entries would take {mib:.0f} MiB, over TIRING_MAX_NEIGHBOUR_MB = {limit:g}. "
            f"Raise TIRING_MAX_NEIGHBOUR_MB, run fewer seeds per batch or lower the sensing radius")
    return new


def check_seeds(seeds) -> list[int]:
    """The seeds (an integer or an iterable of them) as a list of ints >= 0, or ConfigError."""
    if isinstance(seeds, (int, np.integer)):
        seeds = [int(seeds)]
    try:
        out = [int(s) for s in seeds]
    except (TypeError, ValueError):
        raise ConfigError(f"seeds: expected integers, got {seeds!r}") from None
    if not out:
        raise ConfigError("seeds: at least one seed is needed")
    if any(s < 0 for s in out):
        raise ConfigError(f"seeds: must be >= 0, got {min(out)}")
    return out


def _check_initial(name: str, arr, S: int, N: int) -> np.ndarray:
    a = np.asarray(arr, dtype=np.float64)
    if a.shape != (S, N, 2):
        raise ConfigError(f"{name}: expected shape [{S}, {N}, 2] (seeds, n_agents, 2), got {list(a.shape)}")
    if not np.all(np.isfinite(a)):
        raise ConfigError(f"{name}: contains NaN or infinite values")
    return a


@dataclass
class Batch:
    """One engine batch: swarm s runs ``params[s]`` from ``pos0[s]``, ``vel0[s]`` ([S, N, 2]
    float64, length and length/s) with seed ``seeds[s]``; ``mode``: its neighbour mode."""

    params: list
    seeds: list
    pos0: np.ndarray
    vel0: np.ndarray
    mode: str


@dataclass
class RunSettings:
    """How a batch runs: "f64" or "f32", states recorded every ``record_every`` steps (None:
    none), ``progress(done, total)`` between launches."""

    precision: str
    record_every: int | None = None
    progress: Callable[[int, int], None] | None = None


def swarm_state(shape, params: Params):
    """The state (``tiring.kernels.state.SwarmState``) of ``shape`` (``BatchShape``) for the
    method and rule of ``params``, reused for the same shape, method and rule once no run uses
    it."""
    from .kernels import cache
    from .kernels.state import SwarmState

    method, rule = registry.get(params.algorithm), registry.get_rule(params.rule)
    key = ("state", shape, method.name, method.origin, rule.name, rule.origin)
    slot = 0
    while True:
        # a state that a run still uses (``busy``: runs interleaved, ``run_steps``) is not
        # handed to another: the next slot of the same shape is
        state = cache.state(key + (slot,), lambda: SwarmState(shape, method, rule))
        if not state.busy:
            return state
        slot += 1


def _stage(params: Params):
    """The class of the method's stage (``tiring.stage``)."""
    return registry.get(params.algorithm).stage_class()


def swarm_values(state, params_list: Sequence[Params], float_type, active: int | None = None) -> dict:
    """The start of every per-swarm field ``load_swarm_data`` loads, name -> [S] array:
    the per-swarm data, zeroed counters and accumulators (the method's and rule's too), the
    collision scan's start and the pair lists' (``tiring.kernels.pairs.values``); swarms from
    index ``active`` on are padding (n_steps = 0: no steps)."""
    from .kernels import pairs

    S = len(params_list)
    values = {
        "radius": [p.radius for p in params_list],
        "sensing": [p.sensing for p in params_list],
        "caut": [p.cautiousness for p in params_list],
        "dt": [p.time_step for p in params_list],
        "alpha": [p.alpha for p in params_list],
        "beta": [p.beta for p in params_list],
        "v0": [p.v0 for p in params_list],
        "a_max": [p.a_max for p in params_list],
        "delay_steps": [p.delay_steps for p in params_list],
        "n_steps": [p.n_steps for p in params_list],
        "win_first": [p.n_steps - p.window_steps + 1 for p in params_list],
        "sample_every": [p.sample_every for p in params_list],
        "collide": [int(p.collisions) for p in params_list],
    }
    if active is not None:
        values["n_steps"][active:] = [0] * (S - active)
    zero = np.zeros(S)
    for name in state.COUNTERS + ("nbr_need", "nbr_tag") + state.LOAD_F64:
        values[name] = zero
    values["failed_step"] = np.full(S, -1)
    values["min_d2"] = np.full(S, np.finfo(float_type).max, dtype=float_type)
    values["scan_d"] = zero  # 0: scan at the first step
    values["travel"] = zero
    values.update(pairs.values(state, params_list))  # no pair list survives from an earlier batch
    return values


def load_swarm_data(state, params_list: Sequence[Params], float_type, active: int | None = None,
                    agents: Sequence[np.ndarray] = ()):
    """Load a batch's start into ``state`` in one kernel launch (``tiring.kernels.state``'s
    ``load``): the per-swarm fields of ``swarm_values`` and, where given, ``agents``: the
    first of pos [S, N, 2] (length units; the delay buffer too), vel [S, N, 2] (length/s) and
    ustar [S, N, 2] (length/s^2), float64 or the run's type. ``float_type``: numpy's type of
    the run's precision."""
    from .kernels import cache
    from .kernels.state import make_load_kernel

    values = swarm_values(state, params_list, float_type, active)
    S = len(params_list)
    tables = [np.empty((S, len(names)), dtype=dtype) for names, dtype in _groups(state, float_type)]
    for table, (names, _) in zip(tables, _groups(state, float_type)):
        for j, name in enumerate(names):
            table[:, j] = np.asarray(values[name]).astype(table.dtype)
    if agents:
        stacked = np.ascontiguousarray(np.stack([np.asarray(a).astype(float_type) for a in agents], axis=2))
    else:
        stacked = np.zeros((1, 1, 1, 2), dtype=float_type)
    cache.kernel(("load",), make_load_kernel)(state, *tables, stacked, len(agents))


def swarm_fields(state) -> dict:
    """Every per-swarm field of ``state`` that ``load_swarm_data`` loads, read back in one
    kernel launch (``tiring.kernels.state``'s ``unload``): name -> [S] array (the state's float
    type, i32 or f64, as the field)."""
    from .kernels import cache
    from .kernels.state import make_unload_kernel

    groups = _groups(state, np.float64 if state.is64 else np.float32)
    tables = [np.empty((state.S, len(names)), dtype=dtype) for names, dtype in groups]
    cache.kernel(("unload",), make_unload_kernel)(state, *tables)
    return {name: table[:, j] for (names, _), table in zip(groups, tables)
            for j, name in enumerate(names)}


def _groups(state, float_type):
    """(names, numpy dtype) of the state's three groups of per-swarm fields (``LOAD_*``)."""
    return ((state.LOAD_FLOAT, float_type), (state.LOAD_INT, np.int32), (state.LOAD_F64, np.float64))


def validate_batch(swarm_params: Sequence[Params]):
    if not swarm_params:
        raise ConfigError("batch: no parameter sets")
    p0 = swarm_params[0]
    for p in swarm_params:
        if not isinstance(p, Params):
            raise ConfigError(f"params: expected tiring.Params, got {type(p).__name__}")
        for name in ("algorithm", "n_agents", "neighbours", "cbc_solver", "rule"):
            if getattr(p, name) != getattr(p0, name):
                raise ConfigError(f"{name}: every swarm of one batch must share it "
                                  f"({getattr(p0, name)!r} and {getattr(p, name)!r})")


@dataclass
class Checked:
    """A run's inputs after their one validation pass (``check_run`` for ``run_batch``,
    ``check_simulation`` for ``simulate`` and ``tiring run``), what ``run_checked`` runs without
    checking again: S = len(params) parameter sets sharing algorithm and N, their seeds [S] (ints
    >= 0), the resolved arch and precision, states recorded every ``record_every`` steps (None:
    none), and the SPEC 5 start replaced by ``initial_positions`` / ``initial_velocities``
    ([S, N, 2] float64, length and length/s) where given."""

    params: list
    seeds: list
    arch: str
    precision: str
    record_every: int | None = None
    initial_positions: np.ndarray | None = None
    initial_velocities: np.ndarray | None = None


def _check_options(run: Checked, record_every, initial_positions, initial_velocities) -> Checked:
    """``run`` with its options checked: record_every an integer >= 1 (every swarm sharing dt and
    t_end), the initial arrays [S, N, 2] finite."""
    S, N = len(run.params), run.params[0].n_agents
    if initial_positions is not None:
        run.initial_positions = _check_initial("initial_positions", initial_positions, S, N)
    if initial_velocities is not None:
        run.initial_velocities = _check_initial("initial_velocities", initial_velocities, S, N)
    if record_every is not None:
        if isinstance(record_every, bool) or not isinstance(record_every, (int, np.integer)) or record_every < 1:
            raise ConfigError(f"record_every: expected an integer >= 1, got {record_every!r}")
        if len({(p.n_steps, p.time_step) for p in run.params}) != 1:
            raise ConfigError("record_every: every swarm of the batch must share dt and t_end")
        run.record_every = int(record_every)
    return run


def check_run(swarm_params: Sequence[Params], seeds: Sequence[int], *, arch=None, precision=None,
              record_every: int | None = None, initial_positions=None,
              initial_velocities=None) -> Checked:
    """``run_batch``'s validation pass (its arguments); ConfigError on the first bad one."""
    validate_batch(swarm_params)
    seeds = check_seeds(seeds)
    if len(seeds) != len(swarm_params):
        raise ConfigError(f"seeds: {len(seeds)} seeds for {len(swarm_params)} parameter sets")
    arch, precision = runtime.check(arch, precision)
    largest = max(swarm_params, key=lambda p: swarm_bytes(p, precision))
    check_batch(largest, len(swarm_params), precision, field="seeds")
    return _check_options(Checked(list(swarm_params), seeds, arch, precision), record_every,
                          initial_positions, initial_velocities)


def check_simulation(params: Params, seeds, *, arch=None, precision=None, record_every=None,
                     initial_positions=None, initial_velocities=None) -> Checked:
    """``simulate``'s validation pass (its arguments; ``tiring run`` makes it before its progress
    starts): one swarm must fit in memory (else the error names n_agents), then all of them (it
    names seeds), counted before the seeds are listed: range(10**12) is refused at once."""
    if not isinstance(params, Params):
        raise ConfigError(f"params: expected tiring.Params, got {type(params).__name__}")
    arch, precision = runtime.check(arch, precision)
    check_batch(params, 1, precision, field="n_agents")
    sized = hasattr(seeds, "__len__")
    if sized:
        check_batch(params, len(seeds), precision, field="seeds")
    seeds = check_seeds(seeds)
    if not sized:
        check_batch(params, len(seeds), precision, field="seeds")
    return _check_options(Checked([params] * len(seeds), seeds, arch, precision), record_every,
                          initial_positions, initial_velocities)


def run_batch(swarm_params: Sequence[Params], seeds: Sequence[int], *, arch=None, precision=None,
              record_every: int | None = None, initial_positions=None, initial_velocities=None,
              progress: Callable[[int, int], None] | None = None) -> dict:
    """Run S = len(swarm_params) swarms; swarm s uses ``swarm_params[s]`` and ``seeds[s]``.

    Returns a dict of numpy arrays [S] (every name in ``tiring.result.METRICS``) plus ``dt``,
    ``delay_steps``, ``max_neighbours`` (int: the largest neighbour count any agent had at any
    step, 0 when none ever had one) and, with ``record_every``, ``times [T]``, ``positions [S, T, N, 2]`` and
    ``velocities [S, T, N, 2]``. ``progress(done, total)`` is called between launches with the
    steps done by the longest swarm.
    """
    return run_checked(check_run(swarm_params, seeds, arch=arch, precision=precision,
                                 record_every=record_every, initial_positions=initial_positions,
                                 initial_velocities=initial_velocities), progress)


def run_checked(run: Checked, progress: Callable[[int, int], None] | None = None) -> dict:
    """``run_batch``'s results for a checked run (``check_run``, ``check_simulation``)."""
    return run_to_end(run_steps(run, progress))


def run_to_end(steps):
    """The value of ``steps`` (a generator of ``run_steps``), run to its end in this thread:
    where it yields a wait, wait."""
    try:
        while True:
            wait = next(steps)
            if wait is not None:
                wait(None)
    except StopIteration as stop:
        return stop.value


def run_steps(run: Checked, progress: Callable[[int, int], None] | None = None):
    """``run_checked`` as a generator, so that one thread can interleave several runs
    (``tiring.sweep`` does, in-process): it yields None after every chunk, and a callable
    ``wait(timeout)`` where the method's stage waits for work outside this process (CBC's OSQP
    answers, ``tiring.stage``: ``advance_steps``); ``wait`` returns once the run can go on, or
    after ``timeout`` seconds (None: no limit). Resume it with ``next`` in either case; it
    returns ``run_checked``'s results. A run's results do not depend on what runs beside it or
    when it is resumed: its state is its own (``swarm_state``) and so are its OSQP problems."""
    swarm_params, seeds, precision = run.params, run.seeds, run.precision
    S, N = len(swarm_params), swarm_params[0].n_agents
    pos0 = np.empty((S, N, 2))
    vel0 = np.empty((S, N, 2))
    for s, (p, seed) in enumerate(zip(swarm_params, seeds)):
        pos0[s], vel0[s] = initial_state(N, p.radius, p.sensing, p.v0, seed)
    if run.initial_positions is not None:
        pos0 = run.initial_positions
    if run.initial_velocities is not None:
        vel0 = run.initial_velocities

    runtime.ensure(run.arch, precision)
    first = swarm_params[0]
    if first.algorithm not in registry.BUILTIN or first.rule not in registry.BUILTIN:
        check_plugins([first.algorithm], [first.rule], arch=run.arch, precision=precision)
    mode = neighbour_mode(swarm_params[0])
    K = max(neighbour_list_start(p) for p in swarm_params)  # swarms may differ in r and l_r
    batch = Batch(list(swarm_params), seeds, pos0, vel0, mode)
    settings = RunSettings(precision, run.record_every, progress)
    while True:
        out = yield from _run(batch, K, settings)
        if out is not None:
            return out
        K = grow_neighbour_capacity(K, N, S)  # a neighbour list overflowed: grow, redo the batch


def padded_size(S: int, N: int) -> int:
    """Swarm slots allocated for S swarms: S rounded up to one of 8 sizes per octave.

    A state's shape is part of its compiled kernel (about 3-10 s to build), so batches of nearby
    sizes share one; the extra slots never step.
    """
    if S <= 16:
        # small batches share one size; for large swarms (where a slot costs megabytes) only
        # powers of two, so one N = 10000 swarm is not allocated 16 times
        return 16 if N <= 256 else 1 << (S - 1).bit_length()
    step = 1 << max(0, S.bit_length() - 4)
    return -(-S // step) * step


def _pad(swarm_params, arrays, S):
    """Extend the batch to S slots with copies of swarm 0 (they are loaded with n_steps = 0)."""
    extra = S - len(swarm_params)
    if extra <= 0:
        return list(swarm_params), arrays
    return (list(swarm_params) + [swarm_params[0]] * extra,
            [np.concatenate([a, np.repeat(a[:1], extra, axis=0)]) for a in arrays])


def _prepare(batch: Batch, K: int, settings: RunSettings):
    """Pad the batch, allocate (or reuse) its state and load it. Returns (state, padded params,
    numpy float type, S_real)."""
    from .kernels.state import BatchShape

    pos0, vel0, record_every = batch.pos0, batch.vel0, settings.record_every
    S_real, N = pos0.shape[0], pos0.shape[1]
    S = padded_size(S_real, N)
    swarm_params, (pos0, vel0) = _pad(batch.params, [pos0, vel0], S)
    is64 = settings.precision == "f64"
    float_type = np.float64 if is64 else np.float32
    D = max(p.delay_steps for p in swarm_params)
    H = history_slots(D)
    R = (CHUNK_MAX // record_every + 2) if record_every else 1
    state = swarm_state(BatchShape(S, N, H, K, R, is64), swarm_params[0])
    load_swarm_data(state, swarm_params, float_type, active=S_real, agents=(pos0, vel0))
    return state, swarm_params, float_type, S_real


def _after_launch(state, batch: Batch, K: int, launched: range, record_every, records) -> bool:
    """Checks after a launch that covered the steps ``launched`` (done .. done+n-1): False when
    a neighbour list overflowed (the batch must be redone with more capacity); SimulationError
    for a non-finite state; appends the launch's recorded states to ``records`` ([positions],
    [velocities])."""
    swarm_params, seeds = batch.params, batch.seeds
    done, n = launched.start, len(launched)
    N = state.N
    fields = swarm_fields(state)
    if K < N - 1 and int(fields["nbr_need"].max()) > K:
        return False
    failed = fields["failed_step"]
    if np.any(failed >= 0):
        s = int(np.argmax(failed >= 0))
        k = int(failed[s])
        raise SimulationError(
            f"non-finite state in swarm {s} (seed {seeds[s]}) at step {k} "
            f"(t = {(k + 1) * swarm_params[s].time_step:.6g} s)")
    if record_every:
        count = (done + n) // record_every - (done // record_every)
        if count:
            real = records[0][0].shape[0]  # the first record is the unpadded initial state
            records[0].append(state.rec_pos.to_numpy()[:real, :count].astype(np.float64))
            records[1].append(state.rec_vel.to_numpy()[:real, :count].astype(np.float64))
    return True


def first_chunk(S: int, N: int) -> int:
    """Steps of a batch's first launch: about CHUNK_FIRST agent-steps for S swarms of N agents,
    a power of two from 16 to CHUNK_MAX (a small batch starts with launches long enough to wake
    every thread)."""
    n = max(1, CHUNK_FIRST // max(S * N, 1))
    return max(16, min(CHUNK_MAX, 1 << (n.bit_length() - 1)))


def next_chunk(chunk: int, elapsed: float) -> int:
    """Steps for the next launch, aiming at launches of about CHUNK_SECONDS: a launch that took
    under half of it grows by the power of two (2, 4 or 8) that keeps the next one within it;
    one that took over twice as long halves."""
    if elapsed < CHUNK_SECONDS / 2:
        room = CHUNK_SECONDS / max(elapsed, 1e-9)
        grow = 8 if room >= 8 else 4 if room >= 4 else 2
        return min(CHUNK_MAX, chunk * grow)
    if elapsed > CHUNK_SECONDS * 2 and chunk > 16:
        return chunk // 2
    return chunk


def _results(state, swarm_params, float_type, S_real, record_every, records, **extra) -> dict:
    """The run_batch dict from a finished state, padding slots dropped: the SPEC 3 metrics,
    every counter of ``registry.counters_of`` for the method (0 where the method does not
    declare it) and the rule's window metrics."""
    fields = swarm_fields(state)
    n_samples = np.maximum(fields["n_samples"], 1)
    fat = fields["sum_phi"] / n_samples
    tan = fields["sum_tau"] / n_samples
    radii = np.array([p.radius for p in swarm_params])
    min_d2 = fields["min_d2"]
    min_d = np.sqrt(min_d2.astype(np.float64))
    min_d[min_d2 >= np.finfo(float_type).max] = np.inf  # hash: no pair closer than max(l_r, 2r) seen
    min_d[radii == 0] = np.nan
    out = {
        "lam": 1.0 - np.maximum(fat, tan),
        "fatness": fat,
        "tangentness": tan,
        "collisions": fields["collisions"].astype(np.int64),
        "collisions_window": fields["collisions_window"].astype(np.int64),
        "min_distance": min_d,
        "ring_radius": fields["sum_radius"] / n_samples,
        "speed": fields["sum_speed"] / n_samples,
        "dt": np.array([p.time_step for p in swarm_params]),
        "delay_steps": np.array([p.delay_steps for p in swarm_params]),
        # the largest neighbour count any agent had at any step (0: no agent ever had one;
        # tiring.twins relies on it)
        "max_neighbours": fields["nbr_need"].astype(np.int64),
    }
    declared = set(state.COUNTERS)
    for name in registry.counters_of([state.method]):
        out[name] = (fields[name].astype(np.int64) if name in declared
                     else np.zeros(len(swarm_params), dtype=np.int64))
    for name in state.WINDOW_METRICS:
        out[name] = fields[name] / n_samples
    for key, value in out.items():  # drop the padding slots
        out[key] = value[:S_real]
    out.update(extra)
    if record_every:
        out["positions"] = np.concatenate(records[0], axis=1)
        out["velocities"] = np.concatenate(records[1], axis=1)
        out["times"] = (np.arange(out["positions"].shape[1]) * record_every
                        * swarm_params[0].time_step)
    return out


def _run(batch: Batch, K: int, settings: RunSettings):
    """One attempt at the batch with neighbour capacity K, a generator (``run_steps``): returns
    the results, or None when a list overflowed K."""
    pos0, vel0, mode = batch.pos0, batch.vel0, batch.mode
    precision, record_every, progress = settings.precision, settings.record_every, settings.progress
    # Taichi's kernel decorators swallow any exception (a bare except in
    # taichi.lang.kernel_impl._inside_class), so a Ctrl-C raised while kernels are defined
    # would be lost: hold it until they are built (tiring.signals)
    with signals.protected():
        state, swarm_params, float_type, S_real = _prepare(batch, K, settings)
        stage = _stage(swarm_params[0])(state, swarm_params, mode, precision, float_type)
    total = max(p.n_steps for p in swarm_params)
    records = ([pos0.copy()[:, None]], [vel0.copy()[:, None]])
    done, chunk = 0, stage.chunk or first_chunk(S_real, state.N)
    t_start = time.perf_counter()
    state.busy = True
    try:
        while done < total:
            n = min(chunk, total - done, CHUNK_MAX)
            # a launch covers steps done .. done+n-1, recording states (done, done+n]
            base = done // record_every + 1 if record_every else 0
            elapsed = yield from _advance(stage, n, done + n, record_every or 0, base)
            t0 = time.perf_counter()
            if not _after_launch(state, batch, K, range(done, done + n), record_every, records):
                return None
            elapsed += time.perf_counter() - t0
            done += n
            if progress is not None:
                progress(done, total)
            if stage.chunk is None:
                chunk = next_chunk(chunk, elapsed)
            yield None
        return _results(state, swarm_params, float_type, S_real, record_every, records,
                        wall_seconds=time.perf_counter() - t_start, neighbour_mode=mode,
                        neighbour_capacity=K, **stage.extra(S_real))
    finally:
        state.busy = False


def _advance(stage, n: int, target: int, record_every: int, record_base: int):
    """The stage's ``advance`` of one chunk as a generator: its ``advance_steps`` where it has
    one (yielding its waits), else ``advance``. Returns the seconds spent in the stage, waits
    left out (what ``next_chunk`` sizes launches by)."""
    steps = getattr(stage, "advance_steps", None)
    t0 = time.perf_counter()
    if steps is None:
        stage.advance(n, target, record_every, record_base)
        return time.perf_counter() - t0
    spent = 0.0
    for wait in steps(n, target, record_every, record_base):
        spent += time.perf_counter() - t0
        yield wait
        t0 = time.perf_counter()
    return spent + time.perf_counter() - t0


def simulate(params: Params, seeds: Iterable[int], *, arch=None, precision=None, record_every=None,
             initial_positions=None, initial_velocities=None, progress=None) -> Result:
    """Run ``params`` once per seed, all seeds in one batch. See SPEC section 7.

    initial_positions, initial_velocities: [len(seeds), N, 2] float, replacing the SPEC 5 start.
    """
    return simulate_checked(check_simulation(params, seeds, arch=arch, precision=precision,
                                             record_every=record_every,
                                             initial_positions=initial_positions,
                                             initial_velocities=initial_velocities), progress)


def simulate_checked(run: Checked, progress=None) -> Result:
    """``simulate``'s Result for a run checked by ``check_simulation``."""
    out = run_checked(run, progress)
    params, seeds = run.params[0], run.seeds
    res = Result.from_metrics(params=params, seeds=np.asarray(seeds), values=out,
                 dt=params.time_step, delay_steps=params.delay_steps,
                 effective_delay=params.effective_delay, precision=run.precision,
                 arch=runtime.actual_arch() or run.arch, wall_seconds=float(out["wall_seconds"]))
    if run.record_every:
        res.times, res.positions, res.velocities = out["times"], out["positions"], out["velocities"]
    res.extra = {k: out[k] for k in ("neighbour_mode", "neighbour_capacity", "cbc_safe") if k in out}
    return res


def control_stage(params: Params, positions, velocities, u_desired, *, dt=None, arch=None,
                  precision="f64"):
    """The method's stage (``tiring.stage``) on B states loaded (padded) for one application of
    F, and the checked float64 inputs (pos, vel, u*) [B, N, 2]: ``control`` calls the stage's
    ``control`` with them; diagnostics may call the stage's own functions. Arguments as
    ``control``."""
    if not isinstance(params, Params):
        raise ConfigError(f"params: expected tiring.Params, got {type(params).__name__}")
    pos = np.asarray(positions, dtype=np.float64)
    if pos.ndim != 3 or pos.shape[2] != 2:
        raise ConfigError(f"positions: expected shape [B, N, 2], got {list(pos.shape)}")
    B, N = pos.shape[0], pos.shape[1]
    if N != params.n_agents:
        raise ConfigError(f"positions: {N} agents but params.n_agents = {params.n_agents}")
    pos = _check_initial("positions", pos, B, N)
    vel = _check_initial("velocities", velocities, B, N)
    ustar = _check_initial("u_desired", u_desired, B, N)
    if dt is not None:
        params = params.replace(dt=float(dt))
    arch, precision = runtime.check(arch, precision)
    runtime.ensure(arch, precision)
    float_type = np.float64 if precision == "f64" else np.float32
    S = padded_size(B, N)
    swarm_params, padded = _pad([params] * B, [pos, vel, ustar], S)
    from .kernels.state import BatchShape

    state = swarm_state(BatchShape(S, N, 1, N - 1, 1, precision == "f64"), params)
    load_swarm_data(state, swarm_params, float_type, agents=padded)
    stage = _stage(params)(state, swarm_params, neighbour_mode(params), precision, float_type)
    return stage, (pos, vel, ustar)


def control(params: Params, positions, velocities, u_desired, *, dt=None, arch=None,
            precision="f64") -> np.ndarray:
    """One application of F and the clip to B swarms sharing ``params``.

    positions [B, N, 2] length, velocities [B, N, 2] length/s, u_desired [B, N, 2] length/s^2;
    returns u [B, N, 2] float64, length/s^2. ``dt`` (seconds) defaults to ``params.time_step``.
    """
    stage, inputs = control_stage(params, positions, velocities, u_desired, dt=dt, arch=arch,
                                  precision=precision)
    return stage.control(*inputs)


# ---------------------------------------------------------------- plug-ins checked before a run

_checked: set = set()  # (name, origin) of the plug-ins checked in this process


def check_plugins(algorithms, rules, *, arch=None, precision=None) -> None:
    """Compile and run every plug-in among ``algorithms`` and ``rules`` once on a small state
    before a run (after ``runtime.ensure``): ConfigError with Taichi's message cut to the
    plug-in's file and line when it does not compile, when its source writes the agents' state
    (``plugins.check_source``) or when its ``avoid`` changed that state in the probe step
    (compared before and after). Each (name, origin) is checked once per process; built-ins are
    not."""
    from . import plugins

    for obj in plugins.used_plugins(algorithms, rules):
        key = (obj.name, obj.origin)
        if key in _checked:
            continue
        plugins.check_source(obj)
        _checked.add(key)  # now: the probe's own run must not probe again
        kind = "method" if isinstance(obj, registry.Method) else "rule"
        func = obj.avoid_func() if kind == "method" else obj.desired_func()
        found = plugins.source_of(func)
        path = found[0] if found else None
        try:
            if kind == "method":
                _probe_method(obj, arch, precision)
            else:
                p = Params(rule=obj.name, n_agents=4, t_end=0.1, window=0.05, dt=0.01)
                simulate(p, [0], arch=arch, precision=precision)
        except ConfigError:
            _checked.discard(key)
            raise
        except Exception as e:  # noqa: BLE001 - Taichi's compile errors, cut to one line
            _checked.discard(key)
            if type(e).__module__.startswith("taichi"):
                raise ConfigError(f"{kind} {obj.name!r}: Taichi cannot compile it: "
                                  f"{plugins.taichi_message(e, path)}") from None
            raise


def _probe_method(method, arch, precision):
    """One control step of ``method`` on 4 agents within each other's sensing radius; the
    state must be the same after it."""
    caut = method.caut_min if np.isfinite(method.caut_min) else 0.0
    if method.caut_scale == "log" or not np.isfinite(method.caut_max):
        caut = method.caut_min if np.isfinite(method.caut_min) else 1.0
    p = Params(algorithm=method.name, n_agents=4, radius=0.05, sensing=1.0, cautiousness=caut)
    pos = np.array([[[0.0, 0.0], [0.3, 0.0], [0.0, 0.3], [0.25, 0.25]]])
    vel = np.array([[[0.1, 0.0], [-0.1, 0.0], [0.0, -0.1], [0.05, 0.05]]])
    ustar = np.full((1, 4, 2), 0.01)
    stage, inputs = control_stage(p, pos, vel, ustar, arch=arch,
                                         precision=precision or "f64")
    stage.control(*inputs)
    state = stage.state
    after_pos = state.pos.to_numpy()[:1].astype(np.float64)
    after_vel = state.vel.to_numpy()[:1].astype(np.float64)
    after_ustar = state.ustar.to_numpy()[:1].astype(np.float64)
    for name, before, after in (("pos", pos, after_pos), ("vel", vel, after_vel),
                                ("ustar", ustar, after_ustar)):
        if not np.allclose(before, after, rtol=1e-6, atol=1e-7):
            raise ConfigError(f"method {method.name!r}: avoid changed the agents' state, field {name}, "
                              f"in a control step (it may write only its own scratch fields and "
                              f"counters, docs/METHODS.md)")
