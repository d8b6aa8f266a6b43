"""Exact Verlet (skin) pair lists for the all-pairs mode: each pair's distance once per step.

After the move, one pass over a swarm's candidate pairs (i < j) computes every distance once and
gives, from the same numbers, the three things a step needs from pairs:
  - the collision test (a pair closer than 2r: the exact ordered respawn pass then runs),
  - the smallest distance seen (``state.min_d2``),
  - the next step's neighbour lists (d <= l_r, SPEC 2.1), when no agent respawned.
The candidates are the pairs closer than reach = max(l_r, 2r, seen) + skin when the list was built
(``seen``: the smallest distance seen so far, which only decreases); the list is kept while every
agent stays within skin * REUSE of where it was at the build (LAMMPS ``neigh_modify check yes``,
HOOMD-blue's ``r_buff``). Any pair left out was at least reach apart, so it is still more than
max(l_r, 2r, seen) apart (with REUSE < 1/2 a margin of (1 - 2 REUSE) skin against round-off): it
is no neighbour, does not collide and cannot lower ``seen``. So the neighbour sets, the respawns
and min_distance are exactly those of the plain all-pairs scan; pairs are visited in (i, j) order,
which appends to agent m the j < m ascending, then the j > m ascending: the same lists in the
same ascending order.

Fields (``tiring.kernels.state``, where ``state.pair_lists`` is True: N <= MAX_N): ``pair_list
[S, P]`` i32 (i * 256 + j; P = N (N - 1) / 2), ``pair_count [S]`` i32 (-1: rebuild),
``pair_ref [S, N]`` vec2 (positions at the build), ``pair_skin [S]`` float (length units),
``nbr_tag [S]`` i32 (k + 1 when ``state.nbr`` holds the lists of the state at the start of step k).
The host loads ``pair_count = -1`` and the skin with every batch (``values``).
"""

import numpy as np
import taichi as ti

MAX_N = 64  # pair lists for swarms up to this size (P = N (N - 1) / 2 entries per swarm)
REUSE = 0.45  # a list is kept while every agent is within REUSE * skin of its build position
# skin = SKIN_STEPS * 2 v0 * dt: about 18 steps at twice the cruise speed per list. Any skin gives
# the same lists (module doc); 40 against 20: 1.03-1.08x on the paper's SPEC-start steps from
# t = 100 s (gyro, potential, orca; cbc 1.00x), 1.00x from t = 2 s and from the ring (a
# skin_ab harness on one state, 128 swarms, AMD EPYC family 25 model 1 (Zen 3), 2026-12-22;
# benchmarks/README.md)
SKIN_STEPS = 40


def values(state, swarm_params) -> dict:
    """Host side, loaded with every batch (name -> [S] array; none without pair lists):
    ``pair_count`` -1, so stale lists from an earlier batch are never used, and the skin."""
    if not state.pair_lists:
        return {}
    skin = np.array([SKIN_STEPS * 2.0 * p.v0 * p.time_step for p in swarm_params])
    return {"pair_count": np.full(len(swarm_params), -1),
            "pair_skin": skin.astype(np.float64 if state.is64 else np.float32)}


@ti.func
def _add(state: ti.template(), s, i, j):
    """Append j to agent i's list (counting past the capacity K: the host grows it); returns
    j's slot in it."""
    c = state.nbr_count[s, i]
    if c < ti.static(state.K):
        state.nbr[s, i, c] = j
    state.nbr_count[s, i] = c + 1
    return c


@ti.func
def _add_pair(state: ti.template(), s, i, j, m):
    """Neighbours i < j: each into the other's list and, where the state has ``close_pairs``
    (a method's scratch, e.g. CBC's), the pair as entry m of the swarm's flat list of neighbour
    pairs (``close_pair`` unpacks it). Returns the number of entries after it."""
    ci = _add(state, s, i, j)
    cj = _add(state, s, j, i)
    out = m
    if ti.static(hasattr(state, "close_pairs")):
        K = ti.static(state.K)
        if ci < K and cj < K:  # otherwise the lists overflowed: the host redoes the chunk
            state.close_pairs[s, m // K, m % K] = i | (j << 8) | (ci << 16) | (cj << 24)
            out = m + 1
    return out


@ti.func
def close_pair(state: ti.template(), s, m):
    """Entry m of ``close_pairs``: (i, j, ci, cj), i < j neighbours, j = nbr[s, i, ci] and
    i = nbr[s, j, cj]. Entries come in (i, j) order, as the lists are appended."""
    K = ti.static(state.K)
    e = state.close_pairs[s, m // K, m % K]
    return e & 255, (e >> 8) & 255, (e >> 16) & 255, (e >> 24) & 255


@ti.func
def _list_valid(state: ti.template(), s):
    N = ti.static(state.N)
    ok = state.pair_count[s] >= 0
    if ok:
        reuse = REUSE * state.pair_skin[s]
        reuse2 = reuse * reuse
        for i in range(N):
            d = state.pos[s, i] - state.pair_ref[s, i]
            if d.dot(d) >= reuse2:
                ok = False
    return ok


@ti.func
def pass_pairs(state: ti.template(), s, lists: ti.template()):
    """One pass over the candidate pairs (rebuilding the list when it is stale). With ``lists``,
    fills state.nbr / state.nbr_count / state.nbr_need with the neighbour lists of the current state.
    Returns the smallest squared distance met (an upper bound when no pair is listed)."""
    N = ti.static(state.N)
    l_r = state.sensing[s]
    l_r2 = l_r * l_r
    if l_r <= 0:
        l_r2 = -1.0  # l_r = 0: no neighbours at all (as all_pairs)
    closest = state.min_d2[s] * 0.0 + (1e300 if ti.static(state.is64) else 1e38)
    n_close = 0
    if ti.static(lists):
        for i in range(N):
            state.nbr_count[s, i] = 0
    if _list_valid(state, s):
        for q in range(state.pair_count[s]):
            ij = state.pair_list[s, q]
            i = ij >> 8
            j = ij & 255
            dp = state.pos[s, i] - state.pos[s, j]
            d2 = dp.dot(dp)
            if ti.static(lists):
                if d2 <= l_r2:
                    n_close = _add_pair(state, s, i, j, n_close)
            closest = ti.min(closest, d2)
    else:
        r = state.radius[s]
        seen = 0.0
        if r > 0:
            seen = ti.sqrt(state.min_d2[s])
        reach = ti.max(ti.max(l_r, 2.0 * r), seen) + state.pair_skin[s]
        reach2 = reach * reach
        m = 0
        for i in range(N):
            state.pair_ref[s, i] = state.pos[s, i]
        for i in range(N):
            p = state.pos[s, i]
            for j in range(i + 1, N):
                dp = p - state.pos[s, j]
                d2 = dp.dot(dp)
                if d2 < reach2:
                    state.pair_list[s, m] = i * 256 + j
                    m += 1
                if ti.static(lists):
                    if d2 <= l_r2:
                        n_close = _add_pair(state, s, i, j, n_close)
                closest = ti.min(closest, d2)
        state.pair_count[s] = m
    if ti.static(lists):
        need = state.nbr_need[s]
        for i in range(N):
            c = state.nbr_count[s, i]
            need = ti.max(need, c)
            state.nbr_count[s, i] = ti.min(c, ti.static(state.K))
        state.nbr_need[s] = need
        if ti.static(hasattr(state, "close_pairs")):
            state.close_count[s] = n_close
    return closest


@ti.func
def neighbours(state: ti.template(), s):
    """state.nbr[s, i, :] = { j != i : |p_i - p_j| <= l_r } ascending, as ``neighbours.all_pairs``:
    kept from the collision pass of the last step when it built them (``nbr_tag``)."""
    if state.nbr_tag[s] != state.step[s] + 1:
        pass_pairs(state, s, True)
