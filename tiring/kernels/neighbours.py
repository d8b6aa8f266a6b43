"""Neighbour sets N_i = { j != i : |p_i - p_j| <= l_r } (SPEC 2.1), in ascending j.

``all_pairs`` checks every pair: O(N^2) per swarm and step, the fastest choice for small N;
``tiring.kernels.pairs.neighbours`` gives the same lists from exact Verlet pair lists (the
all-pairs mode's choice for N <= pairs.MAX_N), ``tiring.kernels.spatial_hash.neighbours``
through a grid (``for_mode``).
The lists have capacity K per agent; a larger count is recorded in ``state.nbr_need[s]`` (the host
grows K and redoes the chunk), never silently dropped.
"""

import taichi as ti

from . import pairs, spatial_hash


def for_mode(mode: str):
    """The neighbour-set builder ``build(state, s)`` for ``mode``: 'all_pairs' or 'hash'."""
    return spatial_hash.neighbours if mode == "hash" else all_pairs_mode


@ti.func
def all_pairs_mode(state: ti.template(), s):
    """The all-pairs mode's lists: from the pair lists where the state has them."""
    if ti.static(state.pair_lists):
        pairs.neighbours(state, s)
    else:
        all_pairs(state, s)


@ti.func
def all_pairs_agent(state: ti.template(), s, i, l_r2):
    """Agent i's list by checking every other agent (l_r > 0); returns the uncapped count.
    Writes only agent i's list: agents can be listed in any order."""
    N = ti.static(state.N)
    K = ti.static(state.K)
    count = 0
    p = state.pos[s, i]
    for j in range(N):
        if j != i:
            dp = p - state.pos[s, j]
            if dp.dot(dp) <= l_r2:
                if count < K:
                    state.nbr[s, i, count] = j
                count += 1
    state.nbr_count[s, i] = ti.min(count, K)
    return count


@ti.func
def all_pairs(state: ti.template(), s):
    N = ti.static(state.N)
    l_r = state.sensing[s]
    l_r2 = l_r * l_r
    need = state.nbr_need[s]
    for i in range(N):
        if l_r > 0:
            need = ti.max(need, all_pairs_agent(state, s, i, l_r2))
        else:
            state.nbr_count[s, i] = 0
    state.nbr_need[s] = need
