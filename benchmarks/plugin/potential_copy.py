"""A copy of tiring/kernels/avoid/potential.py registered from a file outside the package, for
benchmarks/plugin_speed.py (issue #20 item 7). The function body is the built-in's, byte for byte.

Potential fields (SPEC 4): F = u* + sum_{j in N_i} U(d) dp/d, U(d) = (2 c_r / l_r) exp(-2 d / l_r).

The term repels (the paper's "+ gradient" would attract). Coincident agents (d = 0) push apart
along +x for the lower index and -x for the higher.
"""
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
            direction = vec2(1.0, 0.0) if i < j else vec2(-1.0, 0.0)  # coincident agents
            if d > 0:
                direction = dp / d
            out += gain * ti.exp(-2.0 * d / l_r) * direction
    return out


PLUGINS = [tiring.Method(
    name="potential_copy", avoid=avoid, caut_min=0.0, caut_max=1.0, caut_scale="linear",
    t_end=32000.0, caut_meaning="repulsive force multiplier (a copy of potential)",
    label="Potential (plug-in copy)", caut_short="force multiplier", needs_neighbours=True)]
