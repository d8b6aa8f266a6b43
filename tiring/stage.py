"""How a method's batch advances: the stage the engine drives, and the default stage.

``tiring.engine`` validates a batch, pads it, allocates and loads its state, grows the neighbour
lists, chunks the run and assembles the results; what happens inside one chunk belongs to the
method's stage, named in ``tiring.registry`` (``Method.stage``). A stage is made for one loaded
state and has:

    chunk: int | None    steps per launch (None: the engine adapts them to the launch time)
    advance(n, target, record_every, record_base)   run the steps done .. target - 1 (n of them)
    extra(S_real) -> dict    entries the stage adds to the results ([S_real] arrays or scalars)
    control(pos, vel, ustar) -> u [B, N, 2] float64   one application of F and the clip to the
                             B swarms loaded first (pos, vel, ustar: those, float64)

``KernelStage`` (every method but CBC) runs ``tiring.kernels.step.make_run_kernel``: many steps
per launch, nothing on the host in between. CBC's stage is ``tiring.cbc_stage.CBCStage``.
``WideStage`` (the wide path, ``tiring.kernels.wide``) runs the same methods with the agents of a
swarm in parallel, one launch per step; ``stage_for`` picks it for a batch with fewer swarms than
CPU threads (at least WIDE_MIN_THREADS) and N >= WIDE_MIN_N (TIRING_WIDE = on / off / auto).
"""
from __future__ import annotations

import numpy as np


def kernel(kind: str, algorithm: str, mode: str):
    """The compiled ``run`` or ``control`` kernel of ``tiring.kernels.step`` (cached)."""
    from .kernels import cache, step

    from .kernels import wide

    build = {"run": step.make_run_kernel, "control": step.make_control_kernel,
             "wide": wide.make_step_kernel}[kind]
    return cache.kernel((kind, algorithm, mode), lambda: build(algorithm, mode))


class KernelStage:
    """The default stage: the method's ``avoid`` inside ``step.make_run_kernel``."""

    chunk = None

    def __init__(self, sw, plist, mode: str, precision: str, fdt):
        self.sw = sw
        self.algorithm = plist[0].algorithm
        self.mode = mode

    def advance(self, n: int, target: int, record_every: int, record_base: int):
        kernel("run", self.algorithm, self.mode)(self.sw, n, record_every, record_base)

    def extra(self, S_real: int) -> dict:
        return {}

    def control(self, pos, vel, ustar) -> np.ndarray:
        kernel("control", self.algorithm, self.mode)(self.sw)
        return self.sw.u.to_numpy().astype(np.float64)[:pos.shape[0]]


class WideStage(KernelStage):
    """The wide path: one launch of ``tiring.kernels.wide.make_step_kernel`` per step, the agents
    of a swarm in parallel (the state has ``blocks`` scratch rows per swarm)."""

    def advance(self, n: int, target: int, record_every: int, record_base: int):
        step = kernel("wide", self.algorithm, self.mode)
        for _ in range(n):
            step(self.sw, record_every, record_base)


# "auto" takes the wide path from this N and this many CPU threads on. Not measured where it pays
# (benchmarks/README.md, "One large swarm": on the 2-core VM it never did); chosen so that the
# estimate from the costs measured there, with the phases' synchronisation as dear as on that
# machine when it is quiet, still gives about 1.4x
WIDE_MIN_N = 10000
WIDE_MIN_THREADS = 8
WIDE_CHOICES = ("auto", "on", "off")


def wide_setting() -> str:
    """TIRING_WIDE: 'auto' (default), 'on' (the wide path wherever the method has it) or 'off'."""
    import os

    from .errors import ConfigError

    value = (os.environ.get("TIRING_WIDE") or "auto").strip().lower()
    if value not in WIDE_CHOICES:
        raise ConfigError(f"TIRING_WIDE: {value!r} is not one of {', '.join(WIDE_CHOICES)}")
    return value


def stage_for(params, n_swarms: int):
    """(stage class, scratch blocks per swarm) for a batch of ``n_swarms`` swarms of ``params``
    (after ``runtime.ensure``): ``WideStage`` with ``kernels.wide.blocks_for(N)`` blocks when the
    method runs on the default stage, the backend is the CPU with at least WIDE_MIN_THREADS
    threads, the batch has fewer swarms than threads and N >= WIDE_MIN_N (or TIRING_WIDE = on);
    else the method's stage and 1."""
    from . import registry, runtime
    from .kernels import wide

    cls = registry.get(params.algorithm).stage_class()
    setting = wide_setting()
    if cls is not KernelStage or setting == "off":
        return cls, 1
    threads = runtime.cpu_thread_count()
    auto = (threads is not None and threads >= WIDE_MIN_THREADS and n_swarms < threads
            and params.n_agents >= WIDE_MIN_N)
    if setting == "on" or auto:
        return WideStage, wide.blocks_for(params.n_agents)
    return cls, 1
