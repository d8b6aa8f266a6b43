"""Collisions (SPEC 2.5): the respawn rule and the collision passes that apply it.

A pair closer than 2r collides. Pairs are handled in (i, j) order, i < j ascending; a pair is
skipped when either agent already respawned in this step; otherwise both respawn at rest below
and left of every agent (``respawn_pair``), and the corner r_safe moves with them.

``listed_pass`` visits a Verlet pair list (``tiring.kernels.pairs``; the engine's choice for small
N), ``all_pairs_pass`` scans every pair (larger N in the all-pairs mode); ``hash_pass`` finds the
same pairs through the spatial hash's grid (``tiring.kernels.spatial_hash``) and builds the next
step's neighbour lists on the way. All track the smallest distance between agents after the move
and before any respawn (``state.min_d2``; the hash sees only pairs closer than max(l_r, 2r), see
spatial_hash's docstring); the scans skip work while it provably cannot change anything
(``scan_due``; the pair list leaves out pairs too far apart to matter). ``for_mode`` picks one.
"""

import taichi as ti

from .common import vec2
from . import pairs, spatial_hash as grid


def for_mode(mode: str, lists: bool = True):
    """The collision pass ``collide(state, s, k)`` for neighbour mode 'all_pairs' or 'hash'.
    ``lists``: the all-pairs mode's pass also builds the next step's neighbour lists (for the
    methods that use them) when the state has pair lists (``listed_pass``)."""
    if mode == "hash":
        return hash_pass

    @ti.func
    def collide(state: ti.template(), s, k):
        if ti.static(state.pair_lists):
            listed_pass(state, s, k, lists)
        else:
            all_pairs_pass(state, s, k)

    return collide


@ti.func
def respawn_pair(state: ti.template(), s, i, j, k, r_safe):
    """C1: p_i = r_safe - 4(r, r), p_j = r_safe - 8(r, r), both at rest. Returns the new r_safe."""
    r = state.radius[s]
    state.pos[s, i] = r_safe - 4.0 * vec2(r, r)
    state.pos[s, j] = r_safe - 8.0 * vec2(r, r)
    state.vel[s, i] = vec2(0.0, 0.0)
    state.vel[s, j] = vec2(0.0, 0.0)
    state.respawned[s, i] = 1
    state.respawned[s, j] = 1
    state.collisions[s] += 1
    if k + 1 >= state.win_first[s]:
        state.collisions_window[s] += 1
    # the new lower-left corner: both respawned agents lie below and left of every other agent
    return r_safe - 8.0 * vec2(r, r)


@ti.func
def lower_left(state: ti.template(), s):
    """The componentwise minimum of swarm s's positions (the first r_safe of a step)."""
    N = ti.static(state.N)
    corner = state.pos[s, 0]
    for i in range(1, N):
        corner = ti.min(corner, state.pos[s, i])
    return corner


@ti.func
def clear_respawned(state: ti.template(), s):
    for i in range(ti.static(state.N)):
        state.respawned[s, i] = 0


@ti.func
def scan_due(state: ti.template(), s):
    """Whether this step's collision scan can change anything.

    No pair was closer than ``scan_d`` at the last scan and, since then, agents moved at most
    ``travel`` each, so every pair is at least scan_d - 2 travel apart; while that bound stays
    above both 2r and the smallest distance seen, there is no collision and min_distance is
    unchanged (exact, not an estimate)."""
    bound = state.scan_d[s] - 2.0 * state.travel[s]
    seen = ti.sqrt(state.min_d2[s])
    return bound <= ti.max(2.0 * state.radius[s], seen) * (1.0 + 1e-6) + 1e-12


# ---- all pairs ----


@ti.func
def closest_after(state: ti.template(), s, i, best):
    """min(best, the smallest squared distance from agent i to the agents j > i)."""
    p = state.pos[s, i]
    out = best
    for j in range(i + 1, ti.static(state.N)):
        dp = p - state.pos[s, j]
        out = ti.min(out, dp.dot(dp))
    return out


@ti.func
def closest_pair_d2(state: ti.template(), s):
    """The smallest squared distance over all pairs of swarm s (before any respawn of the step)."""
    best = state.min_d2[s] * 0.0 + (1e300 if ti.static(state.is64) else 1e38)
    for i in range(ti.static(state.N)):
        best = closest_after(state, s, i, best)
    return best


@ti.func
def respawn_ordered(state: ti.template(), s, k):
    """The respawn rule over all pairs in (i, j) order; r_safe covers every agent as it is now."""
    N = ti.static(state.N)
    r = state.radius[s]
    limit2 = 4.0 * r * r
    r_safe = lower_left(state, s)
    clear_respawned(state, s)
    for i in range(N):
        for j in range(i + 1, N):
            if state.respawned[s, i] == 0 and state.respawned[s, j] == 0:
                dp = state.pos[s, i] - state.pos[s, j]
                if dp.dot(dp) < limit2:
                    r_safe = respawn_pair(state, s, i, j, k, r_safe)


@ti.func
def all_pairs_pass(state: ti.template(), s, k):
    """Collision pass over all pairs: a closest-pair scan (which also tracks the smallest distance
    seen), and the ordered respawn pass only when some pair is closer than 2r."""
    if state.radius[s] > 0:
        if scan_due(state, s):
            all_pairs_respawns(state, s, k, closest_pair_d2(state, s))


@ti.func
def all_pairs_respawns(state: ti.template(), s, k, closest):
    """After the all-pairs scan found ``closest`` (squared length): min_distance, the scan's
    bound, and the ordered respawn pass when some pair is closer than 2r."""
    r = state.radius[s]
    state.min_d2[s] = ti.min(state.min_d2[s], closest)
    state.scan_d[s] = ti.sqrt(closest)
    state.travel[s] = 0.0
    if closest < 4.0 * r * r and state.collide[s] != 0:
        respawn_ordered(state, s, k)
        state.scan_d[s] = 0.0  # agents jumped: scan again next step


@ti.func
def listed_pass(state: ti.template(), s, k, lists: ti.template()):
    """Collision pass over the swarm's Verlet pair list (``tiring.kernels.pairs``): each pair's
    distance once, for the collision test, the smallest distance seen and, with ``lists``, the
    next step's neighbour lists (valid when no agent respawned: ``nbr_tag``). Exactly what the
    all-pairs scan and ``neighbours.all_pairs`` give."""
    r = state.radius[s]
    due = r > 0
    if ti.static(lists):
        due = True
    respawns = False
    if due:
        closest = pairs.pass_pairs(state, s, lists)
        if r > 0:
            state.min_d2[s] = ti.min(state.min_d2[s], closest)
            if closest < 4.0 * r * r and state.collide[s] != 0:
                respawn_ordered(state, s, k)
                respawns = True
                state.pair_count[s] = -1  # agents jumped: list again
    state.nbr_tag[s] = k + 2 if ti.static(lists) and not respawns else 0


# ---- through the spatial hash ----


@ti.func
def scan_limits(state: ti.template(), s):
    """The grid scan's squared thresholds: (2r)^2 (collision), max(l_r, 2r)^2 (pairs the scan
    is sure to meet), l_r^2 (neighbours), as a vec3."""
    r = state.radius[s]
    base = grid.base_cell(state, s)
    l_r = state.sensing[s]
    return ti.math.vec3(4.0 * r * r, base * base, l_r * l_r)


@ti.func
def scan_entry(state: ti.template(), s, a, block, closest):
    """The half walk from bucket-ordered entry a: every pair it meets lowers ``closest`` (squared
    length, starting at max(l_r, 2r)^2; returned) and goes into ``grid_pairs`` when closer than
    2r (at the slot ``grid_pair_count`` counts out; the pairs are sorted before use). With
    lists (block = ivec3(lo, hi, lists), lists != 0) a pair within l_r goes into the next step's
    neighbour lists: both agents' when the other entry is in [lo, hi) too, else a's only (the
    split step's blocks: ``tiring.kernels.split_step``; the whole swarm here)."""
    limits = scan_limits(state, s)
    limit2, base2, l_r2 = limits[0], limits[1], limits[2]
    out = closest
    i = state.grid_sorted[s, a]
    p = state.grid_pos[s, a]
    key = state.grid_bucket[s, a]
    cell = grid.cell_xy(state, s, key)
    for c in range(grid.HALF_WALK):
        part = grid.walk_part(state, s, key, cell, c, True)
        for idx in range(part[0], part[1]):
            if grid.in_walk(part, key, a, state.grid_bucket[s, idx], idx, True):
                dp = p - state.grid_pos[s, idx]
                d2 = dp.dot(dp)
                if block[2] != 0 and d2 <= l_r2:
                    # d2 is the same number from either side: a - b = -(b - a) exactly
                    j = state.grid_sorted[s, idx]
                    grid.add_neighbour(state, s, i, j)
                    if idx >= block[0] and idx < block[1]:
                        grid.add_neighbour(state, s, j, i)
                if d2 < base2:
                    out = ti.min(out, d2)
                    if d2 < limit2:
                        keep_pair(state, s, a, idx, ti.atomic_add(state.grid_pair_count[s], 1))
    return out


@ti.func
def keep_pair(state: ti.template(), s, a, idx, slot):
    """The colliding pair of bucket-ordered entries a and idx, as (i, j) with i < j, into
    ``grid_pairs[s, slot]`` while slot is below the buffer's capacity."""
    if slot < ti.static(state.grid_pairs_cap):
        i = state.grid_sorted[s, a]
        j = state.grid_sorted[s, idx]
        state.grid_pairs[s, slot] = ti.math.ivec2(ti.min(i, j), ti.max(i, j))


@ti.func
def scan_grid(state: ti.template(), s, lists):
    """One pass over the agents in bucket order along the half walk, which meets every pair of
    agents in neighbouring cells once (``scan_entry``): keeps the minimum distance
    (``record_closest``), stores the pairs closer than 2r in ``grid_pairs`` (up to
    ``grid_pairs_cap``) and, with ``lists``, adds the pairs within l_r to the next step's
    neighbour lists. Returns the number of colliding pairs met (it may pass the cap)."""
    base = grid.base_cell(state, s)
    closest = base * base  # the closest pair of the step if closer than max(l_r, 2r)
    state.grid_pair_count[s] = 0
    block = ti.math.ivec3(0, ti.static(state.N), ti.cast(lists, ti.i32))
    for a in range(ti.static(state.N)):
        closest = scan_entry(state, s, a, block, closest)
    record_closest(state, s, closest)
    return state.grid_pair_count[s]


@ti.func
def record_closest(state: ti.template(), s, closest):
    """After the grid scan found ``closest`` (squared, max(l_r, 2r)^2 when no pair was closer):
    min_distance and the scan's bound (every pair is at least sqrt(closest) apart, since pairs
    closer than max(l_r, 2r) were all seen)."""
    base = grid.base_cell(state, s)
    if closest < base * base:
        state.min_d2[s] = ti.min(state.min_d2[s], closest)
    state.scan_d[s] = ti.sqrt(closest)
    state.travel[s] = 0.0


@ti.func
def respawn_in_order(state: ti.template(), s, k, n_pairs):
    """The respawn rule on the colliding pairs of the step: sort them by (i, j), then respawn each
    pair whose agents have not respawned yet (the positions of those have not changed, so these
    are exactly the pairs the all-pairs pass would meet)."""
    for a in range(1, n_pairs):  # insertion sort, lexicographic (i, j)
        x = state.grid_pairs[s, a]
        m = a
        while m > 0:
            y = state.grid_pairs[s, m - 1]
            if y[0] < x[0] or (y[0] == x[0] and y[1] < x[1]):
                break
            state.grid_pairs[s, m] = y
            m -= 1
        state.grid_pairs[s, m] = x
    r_safe = lower_left(state, s)
    for a in range(n_pairs):
        ij = state.grid_pairs[s, a]
        if state.respawned[s, ij[0]] == 0 and state.respawned[s, ij[1]] == 0:
            r_safe = respawn_pair(state, s, ij[0], ij[1], k, r_safe)


@ti.func
def respawn_scan(state: ti.template(), s, k):
    """The respawn rule when the pair buffer overflowed: for i ascending, the first j > i (in
    index order) with neither respawned and d^2 < 4 r^2, found through the grid."""
    N = ti.static(state.N)
    limit2 = 4.0 * state.radius[s] * state.radius[s]
    r_safe = lower_left(state, s)
    for i in range(N):
        if state.respawned[s, i] == 0:
            p = state.pos[s, i]
            key = state.grid_key[s, i]
            cell = grid.cell_xy(state, s, key)
            jc = N
            for c in range(grid.FULL_WALK):
                part = grid.walk_part(state, s, key, cell, c, False)
                for idx in range(part[0], part[1]):
                    j = state.grid_sorted[s, idx]
                    if j > i and j < jc and grid.in_walk(part, key, -1, state.grid_bucket[s, idx],
                                                         idx, False):
                        if state.respawned[s, j] == 0:
                            dp = p - state.grid_pos[s, idx]
                            if dp.dot(dp) < limit2:
                                jc = j
            if jc < N:
                r_safe = respawn_pair(state, s, i, jc, k, r_safe)


@ti.func
def hash_pass(state: ti.template(), s, k):
    """Collision pass through the grid (``scan_grid``), then the respawn rule on the pairs it
    found, in (i, j) order; if there were more than the buffer holds, an ordered scan through the
    grid finds them again (exact either way). When the scan is not due the next neighbour search
    bins the agents itself; without respawns the grid still bins the state the next step starts
    from (``grid_tag``)."""
    if hash_scan_due(state, s):
        lists = grid.start_pair_lists(state, s, k)
        n_pairs = scan_grid(state, s, lists)
        need = 0
        if lists:
            need = grid.cap_lists(state, s)
        hash_respawns(state, s, k, lists, n_pairs, need)


@ti.func
def hash_scan_due(state: ti.template(), s, clear: ti.template() = True):
    """Whether the grid scan runs in this step; if so, bins the moved agents and (``clear``)
    clears the respawn marks (the split step's move blocks clear their own agents' instead:
    nothing reads the marks outside the respawn rule of a scan)."""
    due = state.radius[s] > 0 and scan_due(state, s)
    if due:
        grid.build_grid(state, s)
        if ti.static(clear):
            clear_respawned(state, s)
    return due


@ti.func
def hash_respawns(state: ti.template(), s, k, lists, n_pairs, need):
    """After the grid scan met ``n_pairs`` colliding pairs (with ``lists``: the next step's
    lists capped, ``need`` their largest raw count, ``spatial_hash.cap_lists``): the respawn
    rule, the lists' need and tag (``finish_pair_lists``) and the grid's tag. Returns whether
    agents respawned."""
    respawns = n_pairs > 0 and state.collide[s] != 0
    grid.finish_pair_lists(state, s, k, lists, respawns, need)
    if respawns:
        if n_pairs <= ti.static(state.grid_pairs_cap):
            respawn_in_order(state, s, k, n_pairs)
        else:
            respawn_scan(state, s, k)
        state.scan_d[s] = 0.0  # agents jumped: scan again next step
    state.grid_tag[s] = 0 if respawns else k + 2
    return respawns
