"""The wide path: the agents of a swarm in parallel, one kernel launch per step.

``tiring.kernels.step`` gives each swarm to one thread for many steps, which leaves cores idle when
a batch has fewer swarms than threads (one N = 10 000 swarm runs on one core). Here a launch
advances every swarm by one step in phases; each phase is a top-level loop of the kernel, which
Taichi runs as its own parallel task, the phases in order, so each sees what the last one wrote:

  1. per swarm: whether it takes the step (``wide_active``), whether its agents query their
     neighbour lists (not when the last collision scan built them) and the grid they query (hash
     mode; the pair-list lists in the all-pairs mode with pair lists), the delayed sum of positions;
  2. per block of agents: each agent's neighbour list where due (its own query through the grid,
     or over all agents), then its desired input, the method's avoid and the clip (an agent's
     input needs only its own list: no phase in between);
  3. per block: the move; the largest speed (a max, exact in any order);
  4. per swarm: whether the collision scan is due; for the hash, its grid is then binned in five
     phases (bounding box and bucket counts per block, the buckets' ends per swarm, agents
     placed per block; ``_grid_phases``);
  5. per block: the scan from each agent (closest pair: a min; colliding pairs: a shared count;
     in hash mode also the next step's neighbour lists, as the default path's scan builds them);
  6. per swarm: the respawn rule in (i, j) order, delay buffer, metrics, records, step counter.

A block is a run of consecutive agents (bucket-ordered grid entries where agents query the grid),
``blocks`` (``sw.blocks``) per swarm; a method whose ``avoid`` needs scratch rows (ORCA's
``avoid_lane``) gets row s * blocks + b for block b, so blocks never share one. Per agent the
arithmetic is the default path's (the same functions); what depends on order (the sums of delayed
positions and of metrics, the respawns) stays serial in the same order, and the parallel
reductions are max, min and integer counts. So results are bit-identical to the default path (tests/test_wide.py).

The hash's collision scan builds the next step's neighbour lists where the default path's does,
along the half walk, adding each pair to both agents' lists: there each insertion keeps the list
sorted; here the blocks append at places taken atomically and each agent sorts its own list before
its input (the same list).
"""

import taichi as ti

from .common import clip, delay_slot, delayed_sum, desired_input
from . import collisions, neighbours, pairs, spatial_hash
from .step import move, finish_step

BLOCK = 64  # agents per block at least
MAX_BLOCKS = 256  # blocks per swarm at most (scratch rows of ORCA: blocks x N marks)


def blocks_for(N: int) -> int:
    """Blocks per swarm for N agents: ceil(N / BLOCK), at most MAX_BLOCKS."""
    return max(1, min(-(-N // BLOCK), MAX_BLOCKS))


@ti.func
def block_range(sw: ti.template(), b):
    """Agents (or grid entries) [lo, hi) of block b."""
    width = ti.static(-(-sw.N // sw.blocks))
    lo = b * width
    return ti.math.ivec2(lo, ti.min(lo + width, ti.static(sw.N)))


def _lane_avoid(module):
    """The method's avoid with a scratch row argument: ``avoid_lane(sw, s, i, u_star, lane)``."""
    if hasattr(module, "avoid_lane"):
        return module.avoid_lane
    plain = module.avoid

    @ti.func
    def avoid_lane(sw: ti.template(), s, i, u_star, lane):
        return plain(sw, s, i, u_star)

    return avoid_lane


@ti.func
def lists_due(sw: ti.template(), s, k):
    """Hash mode, phase 1 of step k: whether the agents query their neighbour lists (the last
    step's collision scan did not leave them: ``grid_nbr_tag``), binning the state if needed;
    as ``spatial_hash.neighbours``."""
    query = True
    sw.grid_nbr_want[s] = k + 1
    if sw.sensing[s] > 0 and sw.grid_nbr_tag[s] == k + 1:
        sw.grid_nbr_tag[s] = 0  # the collision scan of the last step built them (need counted)
        query = False
    elif sw.sensing[s] > 0:
        spatial_hash.prepare_grid(sw, s)
    return query


def _agent_phases(mode: str, avoid_lane, needs_neighbours: bool):
    """Phases 1-3 of a step: ``begin(sw, s)``, ``inputs(sw, s, b)``, ``moves(sw, s, b)``."""
    grid = mode == "hash"

    @ti.func
    def begin(sw: ti.template(), s):
        k = sw.step[s]
        active = k < sw.n_steps[s] and sw.failed_step[s] < 0
        sw.wide_active[s] = 1 if active else 0
        if active:
            query = needs_neighbours
            if ti.static(needs_neighbours and grid):
                query = lists_due(sw, s, k)
            if ti.static(needs_neighbours and not grid and sw.pair_lists):
                pairs.neighbours(sw, s)
                query = False
            sw.wide_query[s] = 1 if query else 0
            sw.wide_sum[s] = delayed_sum(sw, s, delay_slot(sw, s, k))
            sw.wide_fast2[s] = 0.0

    @ti.func
    def inputs(sw: ti.template(), s, b):
        rng = block_range(sw, b)
        l_r = sw.sensing[s]
        l_r2 = l_r * l_r
        slot = delay_slot(sw, s, sw.step[s])
        total = sw.wide_sum[s]
        lane = s * ti.static(sw.blocks) + b
        query = sw.wide_query[s] != 0
        need = 0
        for a in range(rng[0], rng[1]):
            i = a
            if ti.static(needs_neighbours and grid):
                if query and l_r > 0:
                    i = sw.grid_sorted[s, a]  # the query goes by grid entry (the grid is valid)
            if query:
                if l_r > 0:
                    if ti.static(grid):
                        need = ti.max(need, spatial_hash.query_entry(sw, s, a, l_r2))
                    else:
                        need = ti.max(need, neighbours.all_pairs_agent(sw, s, a, l_r2))
                else:
                    sw.nbr_count[s, a] = 0
            elif ti.static(needs_neighbours and grid):
                if l_r > 0:
                    spatial_hash.sort_list(sw, s, i)  # the last scan filled it in parallel
            desired_input(sw, s, i, slot, total)
            sw.u[s, i] = clip(avoid_lane(sw, s, i, sw.ustar[s, i], lane), sw.a_max[s])
        if query:
            ti.atomic_max(sw.nbr_need[s], need)

    @ti.func
    def moves(sw: ti.template(), s, b):
        rng = block_range(sw, b)
        k = sw.step[s]
        fastest2 = 0.0
        for i in range(rng[0], rng[1]):
            fastest2 = ti.max(fastest2, move(sw, s, i, k))
        ti.atomic_max(sw.wide_fast2[s], fastest2)

    return begin, inputs, moves


def _scan_phases(mode: str, collide):
    """Phases 4-6's collision parts: ``scan_begin(sw, s)``, ``scan_block(sw, s, b)``,
    ``scan_end(sw, s, k)``. ``collide``: the default pass (the pair-list mode runs it whole)."""
    grid = mode == "hash"

    @ti.func
    def scan_begin(sw: ti.template(), s):
        """Whether the collision scan of this step runs in blocks (``wide_scan``)."""
        scan = False
        lists = False
        if ti.static(grid):
            scan = sw.radius[s] > 0 and collisions.scan_due(sw, s)
            if scan:  # the grid of the moved agents is binned by the blocks (``grid_phases``)
                collisions.clear_respawned(sw, s)
                p = sw.pos[s, 0]
                sw.wide_box[s] = ti.math.vec4(p[0], p[1], p[0], p[1])
            if scan:
                lists = spatial_hash.start_pair_lists(sw, s, sw.step[s])
            base = spatial_hash.base_cell(sw, s)
            sw.wide_closest[s] = base * base
        elif ti.static(sw.pair_lists):
            collide(sw, s, sw.step[s])
        else:
            scan = sw.radius[s] > 0 and collisions.scan_due(sw, s)
            sw.wide_closest[s] = 1e300 if ti.static(sw.is64) else 1e38
        sw.wide_pairs[s] = 0
        sw.wide_scan[s] = 2 if lists else (1 if scan else 0)

    @ti.func
    def scan_block(sw: ti.template(), s, b):
        """The collision scan from the agents (grid entries) of block b."""
        rng = block_range(sw, b)
        closest = sw.wide_closest[s]
        n_pairs = 0
        lists = sw.wide_scan[s] == 2
        for a in range(rng[0], rng[1]):
            if ti.static(grid):
                closest, n_pairs = collisions.scan_entry(sw, s, a, lists, closest, n_pairs, True)
            else:
                closest = collisions.closest_after(sw, s, a, closest)
        ti.atomic_min(sw.wide_closest[s], closest)

    @ti.func
    def scan_end(sw: ti.template(), s, k):
        """min_distance, the scan's bound and the respawns, from what the blocks found."""
        if ti.static(grid):
            collisions.record_closest(sw, s, sw.wide_closest[s])
            collisions.hash_respawns(sw, s, k, sw.wide_scan[s] == 2, sw.wide_pairs[s])
        else:
            collisions.all_pairs_respawns(sw, s, k, sw.wide_closest[s])

    return scan_begin, scan_block, scan_end


def _grid_phases():
    """The hash's grid of the moved agents, binned in parallel for the collision scan (as
    ``spatial_hash.build_grid``, agents in any order within a bucket): ``box(sw, s, b)`` the
    bounding box, ``shape(sw, s)``, ``count(sw, s, b)`` the agents per bucket, ``ends(sw, s)``,
    ``place(sw, s, b)``; each phase for the swarms whose scan runs."""

    @ti.func
    def box(sw: ti.template(), s, b):
        rng = block_range(sw, b)
        lo = sw.pos[s, rng[0]]
        hi = lo
        for i in range(rng[0] + 1, rng[1]):
            lo = ti.min(lo, sw.pos[s, i])
            hi = ti.max(hi, sw.pos[s, i])
        for c in ti.static(range(2)):
            ti.atomic_min(sw.wide_box[s][c], lo[c])
            ti.atomic_max(sw.wide_box[s][c + 2], hi[c])

    @ti.func
    def shape(sw: ti.template(), s):
        q = sw.wide_box[s]
        spatial_hash.grid_shape(sw, s, ti.math.vec2(q[0], q[1]), ti.math.vec2(q[2], q[3]))
        for b in range(ti.static(sw.T)):
            sw.grid_start[s, b] = 0

    @ti.func
    def count(sw: ti.template(), s, b):
        rng = block_range(sw, b)
        for i in range(rng[0], rng[1]):
            key = spatial_hash.cell_key(sw, s, sw.pos[s, i])
            sw.grid_key[s, i] = key
            ti.atomic_add(sw.grid_start[s, key & ti.static(sw.T - 1)], 1)

    @ti.func
    def place(sw: ti.template(), s, b):
        rng = block_range(sw, b)
        for i in range(rng[0], rng[1]):
            spatial_hash.bin_agent(sw, s, i, True)

    return box, shape, count, spatial_hash.bucket_ends, place


def make_step_kernel(algorithm: str, mode: str):
    """Kernel ``step(sw, record_every, record_base)``: every unfinished swarm advances one step
    (records as ``tiring.kernels.step.make_run_kernel``'s)."""
    from tiring import registry

    module = registry.get(algorithm).module()
    needs_neighbours = module.NEEDS_NEIGHBOURS
    begin, inputs, moves = _agent_phases(mode, _lane_avoid(module), needs_neighbours)
    box, shape, count, ends, place = _grid_phases()
    scan_begin, scan_block, scan_end = _scan_phases(
        mode, collisions.for_mode(mode, needs_neighbours))

    @ti.kernel
    def step(sw: ti.template(), record_every: ti.i32, record_base: ti.i32):
        for s in range(sw.S):
            begin(sw, s)
        for s, b in ti.ndrange(sw.S, sw.blocks):
            if sw.wide_active[s] != 0:
                inputs(sw, s, b)
        for s, b in ti.ndrange(sw.S, sw.blocks):
            if sw.wide_active[s] != 0:
                moves(sw, s, b)
        for s in range(sw.S):
            if sw.wide_active[s] != 0:
                sw.travel[s] += sw.dt[s] * ti.sqrt(sw.wide_fast2[s])
                scan_begin(sw, s)
        if ti.static(mode == "hash"):
            for s, b in ti.ndrange(sw.S, sw.blocks):
                if sw.wide_active[s] != 0 and sw.wide_scan[s] != 0:
                    box(sw, s, b)
            for s in range(sw.S):
                if sw.wide_active[s] != 0 and sw.wide_scan[s] != 0:
                    shape(sw, s)
            for s, b in ti.ndrange(sw.S, sw.blocks):
                if sw.wide_active[s] != 0 and sw.wide_scan[s] != 0:
                    count(sw, s, b)
            for s in range(sw.S):
                if sw.wide_active[s] != 0 and sw.wide_scan[s] != 0:
                    ends(sw, s)
            for s, b in ti.ndrange(sw.S, sw.blocks):
                if sw.wide_active[s] != 0 and sw.wide_scan[s] != 0:
                    place(sw, s, b)
        for s, b in ti.ndrange(sw.S, sw.blocks):
            if sw.wide_active[s] != 0 and sw.wide_scan[s] != 0:
                scan_block(sw, s, b)
        for s in range(sw.S):
            if sw.wide_active[s] != 0:
                k = sw.step[s]
                if sw.wide_scan[s] != 0:
                    scan_end(sw, s, k)
                finish_step(sw, s, k, record_every, record_base)

    return step
