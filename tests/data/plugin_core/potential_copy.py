"""A copy of the built-in potential method as a plug-in file (tests/test_plugin_registry.py),
with a counter of avoid calls and a per-agent scratch field."""
import taichi as ti

import tiring
from tiring.kernels.common import vec2


@ti.func
def avoid(state: ti.template(), s, i, u_star):
    out = u_star
    l_r = state.sensing[s]
    count = state.nbr_count[s, i]
    if count > 0:
        gain = 2.0 * state.caut[s] / l_r
        p = state.pos[s, i]
        for k in range(count):
            j = state.nbr[s, i, k]
            dp = p - state.pos[s, j]
            d = ti.sqrt(dp.dot(dp))
            direction = vec2(1.0, 0.0) if i < j else vec2(-1.0, 0.0)
            if d > 0:
                direction = dp / d
            out += gain * ti.exp(-2.0 * d / l_r) * direction
    state.potcopy_calls[s] += 1
    state.potcopy_count[s, i] = count
    return out


PLUGINS = [tiring.Method(
    name="potcopy", avoid=avoid, caut_min=0.0, caut_max=1.0, caut_scale="linear",
    caut_meaning="repulsive force multiplier", caut_short="force multiplier",
    label="Potential (plug-in copy)", t_end=32000.0, needs_neighbours=True,
    scratch=(tiring.Scratch("potcopy_count", "i32", ("S", "N"), "neighbours at the last call"),),
    counters=(tiring.Counter("potcopy_calls", "avoid calls (agent-steps)"),))]
