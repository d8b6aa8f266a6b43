"""How a method's batch advances: the stage the engine drives, and the default stage.

``tiring.engine`` validates a batch, pads it, allocates and loads its state, grows the neighbour
lists, chunks the run and assembles the results; what happens inside one chunk belongs to the
method's stage, named in ``tiring.registry`` (``Method.stage``). A stage is made for one loaded
state and has:

    chunk: int | None    steps per launch (None: the engine adapts them to the launch time)
    advance(n, target, record_every, record_base)   run the steps done .. target - 1 (n of them)
    advance_steps(n, target, record_every, record_base)   optional: ``advance`` as a generator
                             that yields ``wait(timeout)`` (a callable that returns once the
                             stage can go on, or after ``timeout`` seconds; None: no limit)
                             wherever it would wait for work outside this process, so the
                             engine can run other batches meanwhile (``engine.run_steps``)
    extra(S_real) -> dict    entries the stage adds to the results ([S_real] arrays or scalars)
    control(pos, vel, ustar) -> u [B, N, 2] float64   one application of F and the clip to the
                             B swarms loaded first (pos, vel, ustar: those, float64)

``KernelStage`` (the default: every built-in but CBC) runs ``tiring.kernels.step.make_run_kernel``:
many steps per launch, nothing on the host in between, one thread per swarm; for a batch of fewer
swarms than CPU threads it runs ``tiring.kernels.split_step`` instead, one swarm at a time over
every thread (``split_path`` is the rule). CBC's stage is ``tiring.cbc_stage.CBCStage``.
"""
from __future__ import annotations

import numpy as np


def kernel(kind: str, method, mode: str, rule):
    """The compiled ``run`` or ``control`` kernel of ``tiring.kernels.step`` for ``method`` and
    ``rule`` (``tiring.registry``), cached by their names and origins."""
    from .kernels import cache, step

    build = {"run": step.make_run_kernel, "control": step.make_control_kernel}[kind]
    key = (kind, method.name, method.origin, mode, rule.name, rule.origin)
    return cache.kernel(key, lambda: build(method, mode, rule))


SPLIT_MIN_AGENTS = 1000  # the split step's smallest swarm under TIRING_SPLIT_STEP=auto
BLOCKS_PER_THREAD = 4  # the split step's blocks of agents per thread


def split_path(method, rule, mode: str, n_agents: int, swarms: int) -> int:
    """The one rule for the split step (``tiring.kernels.split_step``): the threads it runs on,
    or 0 for the one-thread-per-swarm kernel. It serves the spatial hash's mode on the CPU
    backend, for a method without scratch fields there (``hash_scratch``) and a rule without
    any (potential, gyro, none and such plug-ins; ORCA's and CBC's scratch is one per swarm,
    and CBC has a stage of its own).
    TIRING_SPLIT_STEP=auto (the default) takes it for batches of ``swarms`` < threads (real
    swarms, padding not counted) of at least SPLIT_MIN_AGENTS agents when there are 2 threads or
    more: one swarm at a time gets every thread (a batch of several such swarms runs them one
    after another, each on every thread), and ``SplitRunner`` falls back to the one-thread
    kernel while that is faster; ``on`` takes it wherever it serves, always (any thread count,
    batch size and N: for tests and measurements), ``off`` never."""
    from . import env, runtime

    setting = env.value("TIRING_SPLIT_STEP")
    threads = runtime.cpu_thread_count()
    if setting == "off" or mode != "hash" or not threads or hash_scratch(method) or rule.scratch:
        return 0
    if setting == "on":
        return threads
    return threads if threads > 1 and swarms < threads and n_agents >= SPLIT_MIN_AGENTS else 0


PAIR_PASS_SCRATCH = ("close_pairs", "close_count")  # the pair pass's (tiring.kernels.pairs)


def hash_scratch(method) -> tuple:
    """The scratch fields ``method`` may use in the spatial hash's mode: every one it declares
    but, for a built-in, the pair pass's flat pairs, which only the all-pairs mode's pair lists
    fill and only its ``listed_inputs`` reads (potential's, ORCA's)."""
    skip = PAIR_PASS_SCRATCH if method.origin == "builtin" else ()
    return tuple(f for f in method.scratch if f.name not in skip)


def split_kernel(method, rule, threads: int):
    """The compiled split step (``tiring.kernels.split_step``) for ``threads`` threads."""
    from .kernels import cache, split_step

    blocks = BLOCKS_PER_THREAD * threads
    key = ("split", method.name, method.origin, rule.name, rule.origin, threads, blocks)
    return cache.kernel(key, lambda: split_step.make_split_kernel(method, rule, threads, blocks))


PROBE_EVERY = 8  # under TIRING_SPLIT_STEP=auto, every 8th launch times the other path too,
PROBE_MOST = 64  # the interval doubling up to every 64th while the other path keeps losing,
PROBE_PART = 16  # on 1/16 of its steps
PROBE_DRIFT = 1.25  # and the next launch probes when the chosen path's step is 25% slower


class SplitRunner:
    """The split step on ``swarms`` (indices, one after another) over ``threads`` threads, or,
    with ``adaptive``, whichever of it and the one-thread-per-swarm kernel is faster now.

    Both leave the state bit for bit the same after every step (``tiring.kernels.split_step``),
    so any launch may take either. The split step's threads spin while they wait for each
    other: where other processes hold the cores, a descheduled thread stalls the rest, and the
    one-thread kernel can be many times faster. So a run starts on the one-thread kernel; the
    first two launches, then one in PROBE_EVERY, run 1/PROBE_PART of their steps on the other
    path (a probe), and a probe's launch takes the path of the smaller wall time per step in
    it (the second probe times the split step without its compile); launches between probes
    keep that path. Each probe the other path loses doubles the launches to the next, up to
    PROBE_MOST; a launch whose step is PROBE_DRIFT times slower than at the last probe (a
    stalled split step, or a swarm whose steps grow dearer: from the SPEC start a step costs
    2x more after 3 000 steps than in the first 1 000) makes the next launch a probe. (Until
    2026-12-22 every launch compared its own time with the other path's last probe, which in a
    growing swarm was an early, cheaper step: runs flipped to the one-thread kernel and back,
    36% of a 3 000-step run of N = 5 000 on one thread.)"""

    def __init__(self, stage, swarms, threads: int, adaptive: bool):
        self.stage, self.swarms, self.adaptive = stage, swarms, adaptive
        self.run_split = split_kernel(stage.method, stage.rule, threads)
        self.seconds = {"split": None, "swarm": None}  # wall seconds per step, last measured
        self.current = "swarm" if adaptive else "split"
        self.launches = 0
        self.every = PROBE_EVERY  # launches between probes
        self.next_probe = 0
        self.chosen = None  # the chosen path's wall seconds per step at the last probe

    def _launch(self, path: str, n: int, record_every: int, record_base: int):
        import time

        t0 = time.perf_counter()
        if path == "split":
            for s in self.swarms:
                self.run_split(self.stage.state, s, n, record_every, record_base)
        else:
            self.stage.run_kernel()(self.stage.state, n, record_every, record_base)
        self.seconds[path] = (time.perf_counter() - t0) / n

    def advance(self, n: int, record_every: int, record_base: int):
        other = "swarm" if self.current == "split" else "split"
        probe = self.adaptive and n >= 2 and (self.launches < 2 or self.launches >= self.next_probe)
        self.launches += 1
        m = max(1, n // PROBE_PART) if probe else 0
        if m:
            self._launch(other, m, record_every, record_base)
        self._launch(self.current, n - m, record_every, record_base)
        if probe and None not in self.seconds.values():
            best = min(self.seconds, key=self.seconds.get)
            if self.launches > 1:  # (not after the first: it compiled both)
                self.every = PROBE_EVERY if best != self.current else min(2 * self.every, PROBE_MOST)
                self.next_probe = self.launches + self.every
            self.current = best
            self.chosen = self.seconds[best]
        elif self.chosen is not None and self.seconds[self.current] > PROBE_DRIFT * self.chosen:
            self.next_probe = self.launches  # measure both again in the next launch


class KernelStage:
    """The default stage: the method's ``avoid`` inside ``step.make_run_kernel``, or the split
    step (``split_path``, ``SplitRunner``)."""

    chunk = None

    def __init__(self, state, swarm_params, mode: str, precision: str, float_type):
        from . import registry

        self.state = state
        self.method = registry.get(swarm_params[0].algorithm)
        self.rule = registry.get_rule(swarm_params[0].rule)
        self.mode = mode
        self.split = None  # the SplitRunner, or False: chosen at the first advance

    def run_kernel(self):
        return kernel("run", self.method, self.mode, self.rule)

    def advance(self, n: int, target: int, record_every: int, record_base: int):
        if self.split is None:
            self.split = self._split_runner()
        if self.split:
            self.split.advance(n, record_every, record_base)
        else:
            self.run_kernel()(self.state, n, record_every, record_base)

    def _split_runner(self):
        """The SplitRunner where ``split_path`` takes the split step, else False: the swarms
        are those loaded with steps to run (padding has none)."""
        from . import env

        state = self.state
        if not split_path(self.method, self.rule, self.mode, state.N, 1):
            return False  # not even for one swarm: no need to count them
        swarms = [int(s) for s in np.flatnonzero(state.n_steps.to_numpy() > 0)]
        threads = split_path(self.method, self.rule, self.mode, state.N, len(swarms))
        adaptive = env.value("TIRING_SPLIT_STEP") == "auto"
        return SplitRunner(self, swarms, threads, adaptive) if threads else False

    def extra(self, S_real: int) -> dict:
        return {}

    def control(self, pos, vel, ustar) -> np.ndarray:
        kernel("control", self.method, self.mode, self.rule)(self.state)
        return self.state.u.to_numpy().astype(np.float64)[:pos.shape[0]]
