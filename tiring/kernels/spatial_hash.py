"""The spatial hash: a grid per swarm, its cell walk, and neighbour sets (SPEC 2.1) through it.

O(N) per swarm and step; ``tiring.kernels.collisions.hash_pass`` is the collision pass (SPEC 2.5)
through the same grid.

One thread per swarm, as everywhere in the engine. Per swarm and step the agents are binned into a
uniform grid that follows the swarm:

* cell size h = max(l_r, 2 r) * (1 + 1/64), fixed per swarm (the margin makes the 3x3 search exact
  under rounding, see below); if l_r = r = 0 no grid is needed (no neighbours, no collisions);
* cells count from the swarm's bounding-box lower-left corner: cx = floor((x - x_min) / h), so a
  swarm that drifts or whose respawns pile up in the lower left keeps working (no world box);
* cell (cx, cy) has the key cx + cy * gx and goes to bucket key mod T (``SwarmState.T``, a power
  of two >= 2N). When the gx * gy cells fit in T, every cell has its own bucket; otherwise cells
  whose keys differ by a multiple of T share one, and their agents fail the key test (every agent
  carries its key, so none is seen twice). The three cells of a grid row are consecutive buckets,
  hence one contiguous range of the bucket-ordered arrays (two when it wraps around T);
* counting sort: count per bucket, prefix sum, scatter in descending agent index, so that every
  bucket lists its agents in ascending index; the scatter also copies positions and keys into
  bucket order (``grid_pos``, ``grid_bucket``), so scans read memory nearly in sequence. There is
  no per-cell capacity to overflow: a dense clump just makes its buckets long (the search degrades
  towards all-pairs, results stay exact).

The cell walk (``walk_part``, ``in_walk``), written once for every scan: the full walk covers the
3x3 cells around a cell (three row ranges), the half walk the own cell, the next one in its row and
the three cells of the next row, so that walking it from every agent meets each pair of agents in
neighbouring cells once.

Neighbour sets: agents are visited in bucket order; agent i walks the 3x3 cells around its own,
keeps j != i with |p_i - p_j|^2 <= l_r^2 (the very test of
``neighbours.all_pairs``, on a copy of the same positions) and insertion-sorts them into
``state.nbr[s, i, :]`` ascending, so every method sees the same list as with all pairs, in the same
order. The count beyond capacity K is recorded in ``state.nbr_need[s]``; the engine grows K and redoes
the batch (or stops with an error when the lists would pass TIRING_MAX_NEIGHBOUR_MB).

Collisions (``tiring.kernels.collisions``): one pass in bucket order along the half walk, on the
positions after the move. It tracks the minimum distance and collects the pairs closer than 2r (up to
``grid_pairs_cap``). Those are sorted by (i, j) and handled as SPEC 2.5 says: a pair is skipped if
either agent already respawned in this step, else both respawn. The positions of agents that have
not respawned have not moved, so the pairs collected beforehand are exactly the ones all-pairs
would meet. If more pairs collide than the buffer holds, an ordered scan through the grid (for i
ascending, the first j > i with neither respawned and d^2 < 4 r^2) does the same. Respawns use
the all-pairs pass's ``respawn_pair`` and ``lower_left``, so r_safe covers all agents. The pass also
builds the next step's neighbour lists from the pairs it meets (``start_pair_lists``, ``add_pair``,
``cap_lists``, ``finish_pair_lists``).

min_distance: all-pairs records, at every step, the closest pair after the move and before any
respawn. The hash records the same minimum over the pairs it is guaranteed to see, those with
d < max(l_r, 2 r). The result equals the all-pairs value whenever
that is below max(l_r, 2 r); when no pair ever came that close it is ``inf`` ("no pair closer than
max(l_r, 2 r) was seen") where all-pairs reports the larger true value.

Rounding: a pair that passes the computed distance test can have cells that differ by more than one
only if the computed (x - x_min) / h values err by more than the margin; the cell count per axis is
capped at MAX_CELLS (the cell grows for a widely scattered swarm), so the error is at most about
4 * eps * MAX_CELLS = 0.007 cells in f32 (and ~1e-11 in f64), below the 1/64 margin.

Reuse: the collision pass leaves ``state.grid_tag[s] = k + 2`` when no agent respawned, and the next
step's neighbour search then reuses its grid (the positions have not changed in between).
"""

import taichi as ti


MARGIN = 1.0 + 1.0 / 64.0
MAX_CELLS = 30000  # cells per axis at most (keys cx + cy * gx stay below 2^31)
FULL_WALK = 6  # parts of the walk over the 3x3 cells around a cell (``walk_part``)
HALF_WALK = 4  # parts of the walk over the own cell, the next in its row and the next row


@ti.func
def base_cell(state: ti.template(), s):
    """max(l_r, 2r): every neighbour pair and every colliding pair is closer than this."""
    return ti.max(state.sensing[s], 2.0 * state.radius[s])


@ti.func
def build_grid(state: ti.template(), s):
    """Bin the current positions of swarm s (counting sort of cell keys modulo T)."""
    N = ti.static(state.N)
    T = ti.static(state.T)
    mask = ti.static(state.T - 1)
    lo = state.pos[s, 0]
    hi = state.pos[s, 0]
    for i in range(1, N):
        p = state.pos[s, i]
        lo = ti.min(lo, p)
        hi = ti.max(hi, p)
    grid_shape(state, s, lo, hi)
    used = used_buckets(state, s)
    for b in range(used):
        state.grid_start[s, b] = 0
    for i in range(N):
        key = cell_key(state, s, state.pos[s, i])
        state.grid_key[s, i] = key
        state.grid_start[s, key & mask] += 1
    bucket_ends(state, s, used)
    for ii in range(N):
        bin_agent(state, s, N - 1 - ii)


@ti.func
def grid_shape(state: ti.template(), s, lo, hi):
    """Swarm s's grid for positions in the box [lo, hi]: its corner, 1/cell, size and whether
    every cell has its own bucket."""
    ext = hi - lo
    w = ti.max(ext[0], ext[1])
    inv = 1.0 / (base_cell(state, s) * MARGIN)
    if w * inv > MAX_CELLS:
        inv = MAX_CELLS / w
    # clamps keep every index inside the table even for a non-finite (failing) state
    gx = ti.min(ti.max(ti.cast(ti.floor(ext[0] * inv), ti.i32), 0), MAX_CELLS) + 1
    gy = ti.min(ti.max(ti.cast(ti.floor(ext[1] * inv), ti.i32), 0), MAX_CELLS) + 1
    state.grid_corner[s] = lo
    state.grid_inv[s] = inv
    state.grid_gx[s] = gx
    state.grid_gy[s] = gy
    state.grid_direct[s] = 1 if gx * gy <= ti.static(state.T) else 0


@ti.func
def cell_key(state: ti.template(), s, p):
    """The key cx + cy * gx of the cell of position p in swarm s's grid (clamped into it)."""
    gx = state.grid_gx[s]
    q = (p - state.grid_corner[s]) * state.grid_inv[s]
    cx = ti.min(ti.max(ti.cast(ti.floor(q[0]), ti.i32), 0), gx - 1)
    cy = ti.min(ti.max(ti.cast(ti.floor(q[1]), ti.i32), 0), state.grid_gy[s] - 1)
    return cx + cy * gx


@ti.func
def used_buckets(state: ti.template(), s):
    """The buckets [0, used) that swarm s's grid (``grid_shape``'s) fills: the gx * gy cells'
    own when every cell has one (keys, hence buckets, are below gx * gy), else all T. Nothing
    reads grid_start[s, b] for b > used: a row of cells ends at bucket khi < used, and
    ``key_range``'s wrap-around piece (which reads bucket T) exists only when cells share
    buckets. So the clear and the prefix sum skip the rest (benchmarks/split_serial_pieces.py:
    2.3 us over 4 624 used buckets of T = 16 384 against 6.6 us over all T, N = 5 000)."""
    used = ti.cast(ti.static(state.T), ti.i32)
    if state.grid_direct[s] != 0:
        used = state.grid_gx[s] * state.grid_gy[s]
    return used


@ti.func
def bucket_ends(state: ti.template(), s, used):
    """grid_start[s, b] = the end of bucket b for b < used (``used_buckets``), from the
    per-bucket counts in it; grid_start[s, used] = N."""
    total = 0
    for b in range(used):
        total += state.grid_start[s, b]
        state.grid_start[s, b] = total
    state.grid_start[s, used] = state.N


@ti.func
def bin_agent(state: ti.template(), s, i):
    """Agent i into the last free place of its bucket (grid_start[s, b] ends at the bucket's
    start): agents binned in descending index leave every bucket ascending."""
    key = state.grid_key[s, i]
    b = key & ti.static(state.T - 1)
    at = state.grid_start[s, b] - 1
    state.grid_start[s, b] = at
    state.grid_sorted[s, at] = i
    state.grid_pos[s, at] = state.pos[s, i]
    state.grid_bucket[s, at] = key


@ti.func
def key_range(state: ti.template(), s, klo, khi, part):
    """Index range [lo, hi) of the bucket-ordered arrays that holds every agent with a cell key in
    [klo, khi] (consecutive cells of one row, so consecutive buckets; part 1 is the second piece
    when the buckets wrap around T, else empty). Other cells' agents in it fail the key test."""
    mask = ti.static(state.T - 1)
    lo = 0
    hi = 0
    if klo <= khi:
        blo = klo & mask
        bhi = khi & mask
        if blo <= bhi:
            if part == 0:
                lo = state.grid_start[s, blo]
                hi = state.grid_start[s, bhi + 1]
        else:
            if part == 0:
                lo = state.grid_start[s, blo]
                hi = state.grid_start[s, ti.static(state.T)]
            else:
                lo = state.grid_start[s, 0]
                hi = state.grid_start[s, bhi + 1]
    return ti.math.ivec2(lo, hi)


@ti.func
def row_keys(cx, cy, dy, gx, gy):
    """Keys [klo, khi] of the cells (cx - 1 .. cx + 1, cy + dy) inside the grid (klo > khi: none)."""
    ny = cy + dy
    klo = 0
    khi = -1
    if ny >= 0 and ny < gy:
        klo = ny * gx + ti.max(cx - 1, 0)
        khi = ny * gx + ti.min(cx + 1, gx - 1)
    return ti.math.ivec2(klo, khi)


@ti.func
def cell_xy(state: ti.template(), s, key):
    """The cell (cx, cy) of cell key ``key`` (key = cx + cy * gx)."""
    gx = state.grid_gx[s]
    return ti.math.ivec2(key % gx, key // gx)


@ti.func
def walk_part(state: ti.template(), s, key, cell, c, half: ti.template()):
    """Part c of the cell walk around the cell ``cell`` = (cx, cy) with key ``key``: ivec4(lo, hi,
    klo, khi), the index range [lo, hi) of the bucket-ordered arrays and the cell keys [klo, khi]
    it covers (entries of other cells in the range fail ``in_walk``).

    The full walk (half = False, parts 0 .. FULL_WALK - 1) covers the 3x3 cells: rows cy - 1, cy,
    cy + 1, two parts per row (the second is the piece after the buckets wrap around T, usually
    empty). The half walk (half = True, parts 0 .. HALF_WALK - 1) covers the own cell and the next
    one in its row, then the three cells of the next row: with ``in_walk`` it meets every pair of
    agents in neighbouring cells once."""
    dy = c // 2 - 1
    if ti.static(half):
        dy = c // 2
    keys = row_keys(cell[0], cell[1], dy, state.grid_gx[s], state.grid_gy[s])
    if ti.static(half):
        if c < 2:
            keys[0] = key
    rng = key_range(state, s, keys[0], keys[1], c % 2)
    return ti.math.ivec4(rng[0], rng[1], keys[0], keys[1])


@ti.func
def in_walk(part, key, a, kj, idx, half: ti.template()):
    """Whether the bucket-ordered entry idx (cell key kj) is in the walk's ``part``: its cell is
    one the part covers and, in the half walk from entry a (cell key ``key``), the pair (a, idx)
    is not the one also met from idx's side."""
    ok = kj >= part[2] and kj <= part[3]
    if ti.static(half):
        ok = ok and (kj != key or idx > a)
    return ok


@ti.func
def insert_sorted(state: ti.template(), s, i, count, j):
    """Insert j into the ascending list state.nbr[s, i, :count] (count < K)."""
    m = count
    while m > 0:
        prev = state.nbr[s, i, m - 1]
        if prev < j:
            break
        state.nbr[s, i, m] = prev
        m -= 1
    state.nbr[s, i, m] = j


@ti.func
def prepare_grid(state: ti.template(), s):
    """Bin the state at the start of the step unless the last collision pass left its grid."""
    if state.grid_tag[s] != state.step[s] + 1:
        build_grid(state, s)
    state.grid_tag[s] = 0


@ti.func
def query_entry(state: ti.template(), s, a, l_r2):
    """The neighbour list of the agent at bucket-ordered entry a (i = grid_sorted[s, a]) into
    state.nbr[s, i, :] (ascending), state.nbr_count[s, i] capped at K; returns the uncapped count.
    Reads only the grid and writes only agent i's list: entries can be queried in any order."""
    K = ti.static(state.K)
    i = state.grid_sorted[s, a]
    p = state.grid_pos[s, a]
    key = state.grid_bucket[s, a]
    cell = cell_xy(state, s, key)
    count = 0
    for c in range(FULL_WALK):
        part = walk_part(state, s, key, cell, c, False)
        for idx in range(part[0], part[1]):
            dp = p - state.grid_pos[s, idx]
            if dp.dot(dp) <= l_r2:
                if in_walk(part, key, a, state.grid_bucket[s, idx], idx, False) and idx != a:
                    if count < K:
                        insert_sorted(state, s, i, count, state.grid_sorted[s, idx])
                    count += 1
    state.nbr_count[s, i] = ti.min(count, K)
    return count


@ti.func
def neighbours(state: ti.template(), s):
    """state.nbr[s, i, :] = { j != i : |p_i - p_j| <= l_r } ascending, as ``neighbours.all_pairs``.

    Agents are visited in bucket order (each list is independent of the others) and candidates
    come from the bucket-ordered copies, so that memory is read nearly in sequence."""
    N = ti.static(state.N)
    l_r = state.sensing[s]
    l_r2 = l_r * l_r
    need = state.nbr_need[s]
    k = state.step[s]
    state.grid_nbr_want[s] = k + 1
    if l_r > 0 and state.grid_nbr_tag[s] == k + 1:
        state.grid_nbr_tag[s] = 0  # the collision pass of the last step built them (need counted)
    elif l_r > 0:
        prepare_grid(state, s)
        for a in range(N):
            need = ti.max(need, query_entry(state, s, a, l_r2))
    else:
        for i in range(N):
            state.nbr_count[s, i] = 0
    state.nbr_need[s] = need


@ti.func
def start_pair_lists(state: ti.template(), s, k):
    """Whether the collision pass of step k builds the next step's neighbour lists (the search ran
    in this step); if so, empties them. The pass then calls ``add_pair`` for every pair it meets
    within l_r, ``cap_lists`` and ``finish_pair_lists`` at its end."""
    lists = state.sensing[s] > 0 and state.grid_nbr_want[s] == k + 1
    if lists:
        for i in range(ti.static(state.N)):
            state.nbr_count[s, i] = 0
    return lists


@ti.func
def add_neighbour(state: ti.template(), s, i, j):
    """Put j in agent i's ascending list; state.nbr_count holds the raw count meanwhile."""
    c = state.nbr_count[s, i]
    if c < ti.static(state.K):
        insert_sorted(state, s, i, c, j)
    state.nbr_count[s, i] = c + 1


@ti.func
def add_pair(state: ti.template(), s, i, j):
    """i and j are within l_r of each other: each goes into the other's list."""
    add_neighbour(state, s, i, j)
    add_neighbour(state, s, j, i)


@ti.func
def cap_list(state: ti.template(), s, i):
    """Agent i's finished list: its count capped at K. Returns the raw count."""
    c = state.nbr_count[s, i]
    state.nbr_count[s, i] = ti.min(c, ti.static(state.K))
    return c


@ti.func
def cap_lists(state: ti.template(), s):
    """Every agent's finished list capped at K (``cap_list``). Returns the largest raw count."""
    need = 0
    for i in range(ti.static(state.N)):
        need = ti.max(need, cap_list(state, s, i))
    return need


@ti.func
def finish_pair_lists(state: ti.template(), s, k, lists, respawns, need):
    """End of the collision pass of step k, after ``cap_lists`` (or ``cap_list`` per agent: the
    split step's blocks) capped the lists, ``need`` their largest raw count: unless agents
    respawned (then the lists are stale and the next step builds them again), count the need
    and mark the lists valid for step k + 1."""
    if lists and not respawns:
        state.nbr_need[s] = ti.max(state.nbr_need[s], need)
    state.grid_nbr_tag[s] = k + 2 if lists and not respawns else 0
