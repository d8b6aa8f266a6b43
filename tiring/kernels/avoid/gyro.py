"""Gyroscopic steering (SPEC 4): F = u* + R90(v_i/|v_i|) sgnz(cross(p_j* - p_i, v_i)) U(d*).

j* is the nearest neighbour (the first in ascending index on ties), R90(x, y) = (-y, x),
sgnz(0) = +1 (steer left head-on). No term when N_i is empty or |v_i| = 0.
"""
import taichi as ti

from ..common import vec2, cross

NEEDS_NEIGHBOURS = True


@ti.func
def avoid(state: ti.template(), s, i, u_star):
    out = u_star
    count = state.nbr_count[s, i]
    v = state.vel[s, i]
    speed2 = v.dot(v)
    if count > 0 and speed2 > 0:
        p = state.pos[s, i]
        nearest = state.nbr[s, i, 0]
        dp = state.pos[s, nearest] - p
        best = dp.dot(dp)
        for k in range(1, count):
            j = state.nbr[s, i, k]
            dq = state.pos[s, j] - p
            d2 = dq.dot(dq)
            if d2 < best:
                best = d2
                nearest = j
                dp = dq
        l_r = state.sensing[s]
        d = ti.sqrt(best)
        magnitude = 2.0 * state.caut[s] / l_r * ti.exp(-2.0 * d / l_r)
        side = 1.0 if cross(dp, v) >= 0 else -1.0
        heading = v / ti.sqrt(speed2)
        out += vec2(-heading[1], heading[0]) * side * magnitude
    return out
