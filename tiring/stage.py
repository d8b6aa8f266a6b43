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
"""
from __future__ import annotations

import numpy as np


def kernel(kind: str, algorithm: str, mode: str):
    """The compiled ``run`` or ``control`` kernel of ``tiring.kernels.step``, or the ``wide``
    step kernel of ``tiring.kernels.wide`` (cached)."""
    from .kernels import cache, step

    build = {"run": step.make_run_kernel, "control": step.make_control_kernel}[kind]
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
