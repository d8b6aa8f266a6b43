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

``KernelStage`` (the default: every built-in but CBC) runs ``tiring.kernels.step.make_run_kernel``:
many steps per launch, nothing on the host in between. CBC's stage is ``tiring.cbc_stage.CBCStage``.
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


class KernelStage:
    """The default stage: the method's ``avoid`` inside ``step.make_run_kernel``."""

    chunk = None

    def __init__(self, state, swarm_params, mode: str, precision: str, float_type):
        from . import registry

        self.state = state
        self.method = registry.get(swarm_params[0].algorithm)
        self.rule = registry.get_rule(swarm_params[0].rule)
        self.mode = mode

    def advance(self, n: int, target: int, record_every: int, record_base: int):
        kernel("run", self.method, self.mode, self.rule)(self.state, n, record_every, record_base)

    def extra(self, S_real: int) -> dict:
        return {}

    def control(self, pos, vel, ustar) -> np.ndarray:
        kernel("control", self.method, self.mode, self.rule)(self.state)
        return self.state.u.to_numpy().astype(np.float64)[:pos.shape[0]]
