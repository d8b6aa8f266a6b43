"""Spatial-hash neighbour sets (SPEC 2.1) and collision pass (SPEC 2.5): O(N) per swarm and step.

One thread per swarm, as everywhere in the engine. Per swarm and step the agents are binned into a
uniform grid that follows the swarm:

* cell size h = max(l_r, 2 r) * (1 + 1/64), fixed per swarm (the margin makes the 3x3 search exact
  under rounding, see below); if l_r = r = 0 no grid is needed (no neighbours, no collisions);
* cells count from the swarm's bounding-box lower-left corner: cx = floor((x - x_min) / h), so a
  swarm that drifts or whose respawns pile up in the lower left keeps working (no world box);
* a cell (cx, cy) goes to bucket cx + cy * gx when the gx * gy cells fit the table of T buckets
  (``SwarmState.T``, a power of two >= 2N), else to a hash of (cx, cy) modulo T; distinct cells
  sharing a bucket only add candidates that the cell-key test rejects (each agent stores its key,
  so no candidate is seen twice);
* counting sort: count per bucket, prefix sum, scatter in descending agent index, so that every
  bucket lists its agents in ascending index. There is no per-cell capacity to overflow: a dense
  clump just makes its buckets long (the search degrades towards all-pairs, results stay exact).

Neighbour sets: agents are visited in bucket order; agent i scans the 3x3 cells around its own
(one contiguous range of the bucket-ordered arrays per grid row when buckets are cell keys), keeps
j != i with |p_i - p_j|^2 <= l_r^2 (the very test of ``neighbours.all_pairs``, on a copy of the
same positions) and insertion-sorts them into ``sw.nbr[s, i, :]`` ascending, so every method sees
the same list as with all pairs. The count beyond capacity K is recorded in ``sw.nbr_need[s]``;
the engine grows K and redoes the batch.

Collisions: for i ascending, the first j > i in index order with neither agent respawned and
d^2 < 4 r^2 is the pair all-pairs would handle next (positions of agents that have not respawned
in this step have not moved, so the cells built after the move stay valid for them). Respawns use
``step.respawn_pair`` and ``step.lower_left`` unchanged, so r_safe covers all agents.

min_distance: all-pairs records, at every step, the closest pair after the move and before any
respawn. The hash records the same minimum over the pairs it is guaranteed to see, those with
d < max(l_r, 2 r) (from the binned copy of the positions, so agents respawned earlier in the step
count at their pre-respawn places, as in all-pairs). The result equals the all-pairs value whenever
that is below max(l_r, 2 r); when no pair ever came that close it is ``inf`` ("no pair closer than
max(l_r, 2 r) was seen") where all-pairs reports the larger true value.

Rounding: a pair that passes the computed distance test can have cells that differ by more than one
only if the computed (x - x_min) / h values err by more than the margin; the cell count per axis is
capped at MAX_CELLS (the cell grows for a widely scattered swarm), so the error is at most about
4 * eps * MAX_CELLS = 0.007 cells in f32 (and ~1e-11 in f64), below the 1/64 margin.

Reuse: the collision pass leaves ``sw.grid_tag[s] = k + 2`` when no agent respawned, and the next
step's neighbour search then reuses its grid (the positions have not changed in between).
"""

import taichi as ti

from .common import vec2
from .step import respawn_pair, lower_left

MARGIN = 1.0 + 1.0 / 64.0
MAX_CELLS = 30000  # cells per axis at most (keys cx + cy * gx stay below 2^31)


@ti.func
def base_cell(sw: ti.template(), s):
    """max(l_r, 2r): every neighbour pair and every colliding pair is closer than this."""
    return ti.max(sw.sensing[s], 2.0 * sw.radius[s])


@ti.func
def bucket_of(sw: ti.template(), cx, cy, gx, direct):
    b = cx + cy * gx
    if direct == 0:
        h = (ti.cast(cx, ti.u32) * ti.u32(73856093)) ^ (ti.cast(cy, ti.u32) * ti.u32(19349663))
        b = ti.cast(h & ti.u32(sw.T - 1), ti.i32)
    return b


@ti.func
def build_grid(sw: ti.template(), s):
    """Bin the current positions of swarm s (counting sort into T buckets)."""
    N = ti.static(sw.N)
    T = ti.static(sw.T)
    lo = sw.pos[s, 0]
    hi = sw.pos[s, 0]
    for i in range(1, N):
        p = sw.pos[s, i]
        lo = ti.min(lo, p)
        hi = ti.max(hi, p)
    ext = hi - lo
    w = ti.max(ext[0], ext[1])
    inv = 1.0 / (base_cell(sw, s) * MARGIN)
    if w * inv > MAX_CELLS:
        inv = MAX_CELLS / w
    # clamps keep every index inside the table even for a non-finite (failing) state
    gx = ti.min(ti.max(ti.cast(ti.floor(ext[0] * inv), ti.i32), 0), MAX_CELLS) + 1
    gy = ti.min(ti.max(ti.cast(ti.floor(ext[1] * inv), ti.i32), 0), MAX_CELLS) + 1
    direct = 1 if gx * gy <= T else 0
    sw.grid_corner[s] = lo
    sw.grid_inv[s] = inv
    sw.grid_gx[s] = gx
    sw.grid_gy[s] = gy
    sw.grid_direct[s] = direct
    for b in range(T):
        sw.grid_start[s, b] = 0
    for i in range(N):
        q = (sw.pos[s, i] - lo) * inv
        cx = ti.min(ti.max(ti.cast(ti.floor(q[0]), ti.i32), 0), gx - 1)
        cy = ti.min(ti.max(ti.cast(ti.floor(q[1]), ti.i32), 0), gy - 1)
        b = bucket_of(sw, cx, cy, gx, direct)
        sw.grid_key[s, i] = cx + cy * gx
        sw.grid_bucket[s, i] = b
        sw.grid_start[s, b] += 1
    total = 0
    for b in range(T):
        total += sw.grid_start[s, b]
        sw.grid_start[s, b] = total  # the end of bucket b for now
    sw.grid_start[s, T] = N
    for ii in range(N):
        i = N - 1 - ii
        b = sw.grid_bucket[s, i]
        at = sw.grid_start[s, b] - 1
        sw.grid_start[s, b] = at  # ends up at the start of bucket b
        sw.grid_sorted[s, at] = i
        sw.grid_pos[s, at] = sw.pos[s, i]


@ti.func
def cell_range(sw: ti.template(), s, cx, cy, c, gx, gy, direct):
    """Range [lo, hi) of ``grid_sorted`` for the c-th (0..8) of the 3x3 cells around (cx, cy), and
    the cell key its agents must have (-1: all of them are in range, no test needed). With direct
    buckets the three cells of a row are one contiguous range, returned for c = 1, 4, 7."""
    dy = c // 3 - 1
    dx = c % 3 - 1
    ny = cy + dy
    lo = 0
    hi = 0
    want = -1
    if ny >= 0 and ny < gy:
        if direct != 0:
            if dx == 0:
                a = ti.max(cx - 1, 0) + ny * gx
                b = ti.min(cx + 1, gx - 1) + ny * gx
                lo = sw.grid_start[s, a]
                hi = sw.grid_start[s, b + 1]
        else:
            nx = cx + dx
            if nx >= 0 and nx < gx:
                want = nx + ny * gx
                bkt = bucket_of(sw, nx, ny, gx, direct)
                lo = sw.grid_start[s, bkt]
                hi = sw.grid_start[s, bkt + 1]
    return ti.math.ivec3(lo, hi, want)


@ti.func
def insert_sorted(sw: ti.template(), s, i, count, j):
    """Insert j into the ascending list sw.nbr[s, i, :count] (count < K)."""
    m = count
    while m > 0:
        prev = sw.nbr[s, i, m - 1]
        if prev < j:
            break
        sw.nbr[s, i, m] = prev
        m -= 1
    sw.nbr[s, i, m] = j


@ti.func
def neighbours(sw: ti.template(), s):
    """sw.nbr[s, i, :] = { j != i : |p_i - p_j| <= l_r } ascending, as ``neighbours.all_pairs``.

    Agents are visited in bucket order (each list is independent of the others) and candidates
    come from ``grid_pos``, so that memory is read nearly in sequence."""
    N = ti.static(sw.N)
    K = ti.static(sw.K)
    l_r = sw.sensing[s]
    l_r2 = l_r * l_r
    need = sw.nbr_need[s]
    if l_r > 0:
        if sw.grid_tag[s] != sw.step[s] + 1:
            build_grid(sw, s)
        sw.grid_tag[s] = 0
        gx = sw.grid_gx[s]
        gy = sw.grid_gy[s]
        direct = sw.grid_direct[s]
        for a in range(N):
            i = sw.grid_sorted[s, a]
            p = sw.grid_pos[s, a]
            key = sw.grid_key[s, i]
            cx = key % gx
            cy = key // gx
            count = 0
            for c in range(9):
                rng = cell_range(sw, s, cx, cy, c, gx, gy, direct)
                for idx in range(rng[0], rng[1]):
                    dp = p - sw.grid_pos[s, idx]
                    if dp.dot(dp) <= l_r2:
                        j = sw.grid_sorted[s, idx]
                        if j != i and (rng[2] < 0 or sw.grid_key[s, j] == rng[2]):
                            if count < K:
                                insert_sorted(sw, s, i, count, j)
                            count += 1
            need = ti.max(need, count)
            sw.nbr_count[s, i] = ti.min(count, K)
    else:
        for i in range(N):
            sw.nbr_count[s, i] = 0
    sw.nbr_need[s] = need


@ti.func
def binned_position(sw: ti.template(), s, i):
    """Agent i's position when the grid was built (found in its bucket)."""
    b = sw.grid_bucket[s, i]
    p = sw.pos[s, i]
    for idx in range(sw.grid_start[s, b], sw.grid_start[s, b + 1]):
        if sw.grid_sorted[s, idx] == i:
            p = sw.grid_pos[s, idx]
    return p


@ti.func
def collisions(sw: ti.template(), s, k):
    """SPEC 2.5 through the grid: colliding pairs in ascending (i, j) with the all-pairs skip rule
    and respawns; the smallest distance over the pairs closer than max(l_r, 2r), after the move and
    before any respawn (as ``step.collisions_all_pairs``, whose scan sees every pair)."""
    N = ti.static(sw.N)
    r = sw.radius[s]
    if r > 0:
        build_grid(sw, s)
        limit2 = 4.0 * r * r
        base = base_cell(sw, s)
        base2 = base * base
        collide = sw.collide[s] != 0
        min_d2 = sw.min_d2[s]
        r_safe = vec2(0.0, 0.0)
        have_corner = False
        gx = sw.grid_gx[s]
        gy = sw.grid_gy[s]
        direct = sw.grid_direct[s]
        for i in range(N):
            sw.respawned[s, i] = 0
        for i in range(N):
            # grid_pos holds the positions before this step's respawns; agents that have not
            # respawned are still there
            p = sw.pos[s, i]
            alive = sw.respawned[s, i] == 0
            if not alive:
                p = binned_position(sw, s, i)
            key = sw.grid_key[s, i]
            cx = key % gx
            cy = key // gx
            jc = N  # the first partner j > i that all-pairs would respawn i with (N: none)
            for c in range(9):
                rng = cell_range(sw, s, cx, cy, c, gx, gy, direct)
                for idx in range(rng[0], rng[1]):
                    dp = p - sw.grid_pos[s, idx]
                    d2 = dp.dot(dp)
                    if d2 < base2:
                        j = sw.grid_sorted[s, idx]
                        if j > i and (rng[2] < 0 or sw.grid_key[s, j] == rng[2]):
                            min_d2 = ti.min(min_d2, d2)
                            if collide and alive and d2 < limit2 and j < jc:
                                if sw.respawned[s, j] == 0:
                                    jc = j
            if jc < N:
                if not have_corner:
                    r_safe = lower_left(sw, s)
                    have_corner = True
                r_safe = respawn_pair(sw, s, i, jc, k, r_safe)
        sw.min_d2[s] = min_d2
        # without respawns the grid still bins the state the next step starts from
        sw.grid_tag[s] = 0 if have_corner else k + 2
