"""The ring controller, except that swarm 1's agent 0 is pushed by 1e308 (length/s^2) from step
3 on, so its state overflows to infinity a few steps later: for the engine's non-finite check
under CBC's held-swarm loop (tests/test_cbc.py)."""
import taichi as ti

import tiring
from tiring.kernels.common import desired_inputs


@ti.func
def desired(state: ti.template(), s, k):
    desired_inputs(state, s, k)
    if s == 1 and k >= 3:
        state.ustar[s, 0] = ti.Vector([1e308, 0.0])


PLUGINS = [tiring.Rule(name="blowup", desired=desired, label="Ring, swarm 1 blows up")]
