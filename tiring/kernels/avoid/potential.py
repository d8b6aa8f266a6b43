"""Potential fields (SPEC 4): F = u* + sum_{j in N_i} U(d) dp/d, U(d) = (2 c_r / l_r) exp(-2 d / l_r).

The term repels (the paper's "+ gradient" would attract). Coincident agents (d = 0) push apart
along +x for the lower index and -x for the higher.
"""
import taichi as ti

from ..common import vec2

NEEDS_NEIGHBOURS = True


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
