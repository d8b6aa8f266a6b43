"""Potential fields (SPEC 4): F = u* + sum_{j in N_i} U(d) dp/d, U(d) = (2 c_r / l_r) exp(-2 d / l_r).

The term repels (the paper's "+ gradient" would attract). Coincident agents (d = 0) push apart
along +x for the lower index and -x for the higher.

With the pair pass's lists (the all-pairs mode with pair lists) the engine calls
``listed_inputs`` instead of ``avoid`` per agent: each neighbour pair's term once (its square
root, division and exponential), added to both agents, the same F bit for bit (its doc).
"""
import taichi as ti

from ..common import vec2, clip
from ..pairs import close_pair

NEEDS_NEIGHBOURS = True


@ti.func
def term(state: ti.template(), s, i, j, gain, l_r):
    """Neighbour j's term U(d) dp/d in agent i's F (dp = p_i - p_j)."""
    dp = state.pos[s, i] - state.pos[s, j]
    d = ti.sqrt(dp.dot(dp))
    direction = vec2(1.0, 0.0) if i < j else vec2(-1.0, 0.0)  # coincident agents
    if d > 0:
        direction = dp / d
    return gain * ti.exp(-2.0 * d / l_r) * direction


@ti.func
def avoid(state: ti.template(), s, i, u_star):
    out = u_star
    l_r = state.sensing[s]
    count = state.nbr_count[s, i]
    if count > 0:
        gain = 2.0 * state.caut[s] / l_r
        for k in range(count):
            out += term(state, s, i, state.nbr[s, i, k], gain, l_r)
    return out


@ti.func
def listed_inputs(state: ti.template(), s):
    """Every agent's clipped F (``avoid``'s, bit for bit) into state.u, for neighbour lists built
    by the pair pass (tiring.kernels.pairs: the all-pairs mode with pair lists), which also lists
    their pairs flat (``close_pairs``, in (i, j) order).

    Each pair's term once, by its lower agent i, added to u_i and its negation to u_j. Exact:
    (1) j's term for i is the exact negation of i's for j: fl(p_j - p_i) = -fl(p_i - p_j), so
    dp.dp and d are the same, dp/d is exactly negated (division is odd), the coincident
    direction is +x for the lower index and -x for the higher, and gain * e * (-x) = -(gain * e
    * x) (round-to-nearest is symmetric); adding -t is subtracting t, bit for bit. (2) Each
    agent gets its terms in its list's order, after u*: the pair pass appends to agent m's list
    the j < m ascending (met as pairs (j, m)) and then the j > m ascending (pairs (m, j)), the
    order in which these pairs come in the flat list, which is sorted by (i, j). So every u_i
    is u*_i + t_1 + t_2 + ... in the same order as avoid's, then the same clip."""
    l_r = state.sensing[s]
    gain = 2.0 * state.caut[s] / l_r
    for i in range(state.N):
        state.u[s, i] = state.ustar[s, i]
    for m in range(state.close_count[s]):
        i, j, ci, cj = close_pair(state, s, m)
        t = term(state, s, i, j, gain, l_r)
        state.u[s, i] += t
        state.u[s, j] -= t
    a_max = state.a_max[s]
    for i in range(state.N):
        state.u[s, i] = clip(state.u[s, i], a_max)
