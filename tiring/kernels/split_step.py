"""One swarm's steps split over every CPU thread in one launch: the split step.

The engine's kernel (``tiring.kernels.step.make_run_kernel``) runs one swarm per thread, so a
batch of fewer swarms than threads leaves threads idle; one big swarm uses one core. The split
step runs one swarm ``s`` of a state (``tiring.kernels.state``: pos, vel [S, N] vec2 in length
and length/s, u, ustar [S, N] vec2 in length/s^2, nbr [S, N, K] i32, the spatial hash's grid) for
``n_steps`` steps in one launch on ``threads`` threads, in the spatial hash's neighbour mode
(``tiring.kernels.spatial_hash``), for a method and rule without scratch fields (the choice:
``tiring.stage.split_path``).

The launch's outermost loop has one iteration per thread (``ti.loop_config(block_dim=1)``:
without it Taichi's CPU backend hands both iterations of a 2-iteration loop to one thread), and
each iteration takes tickets from a shared counter (``ti.atomic_add``) until all are taken. A
step is a fixed sequence of phases, serial ones (one ticket) and per-block ones (one ticket per
block of ``blocks`` contiguous ranges of agents or of bucket-ordered grid entries):

  start (serial: the launch's first ticket, then the end of the step before's finish): the
      step's active test; the neighbour search's decision (the lists the last collision pass
      built, or the grid binned for a search: ``spatial_hash.neighbours``); the rule's desired
      input (after the search instead when the rule reads the lists);
  inputs (per block): the search for the block's bucket-ordered entries where asked (each
      writes only its own agent's list; the need's maximum is order-free), then each agent's
      avoidance and clip (each writes only its own u); a plug-in method's avoid runs in a
      phase of its own after every list is built (it may read any agent's list);
  move (per block): ``step.move``, the block's fastest speed, and its agents' respawn marks
      cleared (read only by a scan's respawn rule, so clearing them every step is the scan's
      clear);
  bin (serial): travel; ``collisions.hash_scan_due`` (the grid of the moved agents); lists?;
  scan (per block): the engine's half walk from the block's entries (``collisions.scan_entry``:
      closest distance and colliding pairs, each pair met once, their slots from an atomic
      count); a pair within l_r goes into both agents' next-step lists when both entries are the
      block's, else into its own agent's only, and the block's entries walk the cells behind
      them for the pairs whose other entry is outside the block: every list is written by its
      own block alone, which then caps them (``spatial_hash.cap_list``);
  finish (serial): the closest pair and the lists' need (the largest raw count: order-free)
      from the blocks' results, ``collisions.hash_respawns``,
      the rule's window metrics, the delay buffer, metrics, records (``step.finish_step``),
      then the next step's start.

No deadlock: a ticket waits (spinning on the count of finished tickets) only for the tickets of
the earlier phases, which were all taken before it, by threads that are running them; so the
lowest unfinished ticket never waits, whatever the thread count (with one thread it is the serial
order). The counters are read and written only by Taichi's atomic read-modify-writes, which order
the plain reads and writes around them (x86 locked instructions). A swarm that stops (its last
step, a non-finite state) lets every waiting ticket through and ends the launch.

Bit-identical to the engine's kernel in f64 and f32: each agent's input, move and list is the
same arithmetic on the same numbers (only which thread does it changes); the search's lists are
sets in ascending order, built by the same tests (``query_entry``); the scan's lists are the same
pairs (every pair within l_r meets the half walk from one side, the walk behind from the other),
kept in ascending order; minima and maxima (closest pair, fastest move, list need) are exact in
any order; the colliding pairs are sorted before the respawns (``respawn_in_order``); the
respawns, metrics, desired input and records run serially in the engine's order. One difference
cannot reach a result: a list past its capacity K keeps its first K insertions, whose order
differs, but then ``nbr_need`` > K and the engine grows K and redoes the batch either way.
"""

import taichi as ti

from . import collisions, spatial_hash as grid, step
from .common import clip

# ctl slots: the ticket and done counters a cache line apart, then the flags of the step
TICKET, DONE, STOP, SEARCH, DUE, LISTS, RECORD_EVERY, RECORD_BASE = 0, 16, 32, 33, 34, 35, 36, 37
RELEASE = 1 << 30  # added to the done count when the swarm stops: every wait ends


def phases(method, rule):
    """The phases of one step after its start (module docstring), in order: (name, serial)
    pairs. The start is the first ticket of a launch and the end of ``finish`` otherwise (two
    serial parts in one ticket: one wait fewer per step)."""
    needs = method.needs_neighbours or rule.needs_neighbours
    fused = method.origin == "builtin"  # a built-in avoid reads only its own agent's list
    out = []
    if needs and (rule.needs_neighbours or not fused):
        out.append(("search", False))
        if rule.needs_neighbours:
            out.append(("desired", True))
        out.append(("avoid", False))
    else:
        out.append(("inputs", False))
    return out + [("move", False), ("bin", True), ("scan", False), ("finish", True)]


@ti.data_oriented
class Control:
    """The split step's shared fields: ``ctl`` [48] i32 (counters and flags: the slots above)
    and per block ``block_f`` [2, blocks] f64 (fastest |v|^2, length^2/s^2; closest d^2,
    length^2) and ``block_need`` [blocks] i32 (the largest raw list count of its agents)."""

    def __init__(self, blocks: int):
        self.blocks = blocks
        self.ctl = ti.field(ti.i32, shape=48)
        self.block_f = ti.field(ti.f64, shape=(2, blocks))
        self.block_need = ti.field(ti.i32, shape=blocks)


@ti.func
def block_range(state: ti.template(), sp: ti.template(), b):
    """Block b's range [lo, hi) of agent indices or bucket-ordered entries."""
    size = (ti.static(state.N) + ti.static(sp.blocks) - 1) // ti.static(sp.blocks)
    lo = b * size
    return lo, ti.min(lo + size, ti.static(state.N))


@ti.func
def stop(sp: ti.template()):
    """The swarm is done: every ticket waiting or still to come ends the launch."""
    sp.ctl[STOP] = 1
    ti.atomic_add(sp.ctl[DONE], RELEASE)


@ti.func
def search_decision(state: ti.template(), sp: ti.template(), s, k):
    """``spatial_hash.neighbours`` up to its search, which the blocks do (``SEARCH``)."""
    sp.ctl[SEARCH] = 0
    l_r = state.sensing[s]
    state.grid_nbr_want[s] = k + 1
    if l_r > 0 and state.grid_nbr_tag[s] == k + 1:
        state.grid_nbr_tag[s] = 0  # the collision pass of the last step built them
    elif l_r > 0:
        grid.prepare_grid(state, s)
        sp.ctl[SEARCH] = 1
    else:
        for i in range(state.N):
            state.nbr_count[s, i] = 0


@ti.func
def search_block(state: ti.template(), sp: ti.template(), s, b):
    """Block b's bucket-ordered entries' lists (``query_entry``) when the start asked."""
    if sp.ctl[SEARCH] != 0:
        lo, hi = block_range(state, sp, b)
        l_r = state.sensing[s]
        need = 0
        for a in range(lo, hi):
            need = ti.max(need, grid.query_entry(state, s, a, l_r * l_r))
        ti.atomic_max(state.nbr_need[s], need)


@ti.func
def move_block(state: ti.template(), sp: ti.template(), s, k, b):
    """Block b moves (``step.integrate``'s per-agent part) and clears its respawn marks."""
    lo, hi = block_range(state, sp, b)
    fastest2 = 0.0
    for i in range(lo, hi):
        fastest2 = ti.max(fastest2, step.move(state, s, i, k))
        state.respawned[s, i] = 0
    sp.block_f[0, b] = fastest2


@ti.func
def bin_moved(state: ti.template(), sp: ti.template(), s, k):
    """Serial: travel (``step.integrate``'s), then ``collisions.hash_pass``'s start."""
    fastest2 = 0.0
    for b in range(ti.static(sp.blocks)):
        fastest2 = ti.max(fastest2, sp.block_f[0, b])
    state.travel[s] += state.dt[s] * ti.sqrt(fastest2)
    due = collisions.hash_scan_due(state, s, False)  # the move blocks cleared the marks
    sp.ctl[DUE] = 1 if due else 0
    sp.ctl[LISTS] = 0
    state.grid_pair_count[s] = 0
    if due and state.sensing[s] > 0 and state.grid_nbr_want[s] == k + 1:
        sp.ctl[LISTS] = 1


@ti.func
def scan_block(state: ti.template(), sp: ti.template(), s, b):
    """Block b of the grid scan (module docstring): closest d^2, colliding pairs, lists."""
    if sp.ctl[DUE] != 0:
        lo, hi = block_range(state, sp, b)
        lists = sp.ctl[LISTS] != 0
        if lists:
            for a in range(lo, hi):
                state.nbr_count[s, state.grid_sorted[s, a]] = 0
        closest = collisions.scan_limits(state, s)[1]
        for a in range(lo, hi):
            closest = collisions.scan_entry(state, s, a, ti.math.ivec3(lo, hi, ti.cast(lists, ti.i32)),
                                            closest)
            if lists:
                scan_behind(state, s, a, lo, hi)
        sp.block_f[1, b] = closest
        if lists:  # the block's lists are complete (no other block writes them)
            need = 0
            for a in range(lo, hi):
                need = ti.max(need, grid.cap_list(state, s, state.grid_sorted[s, a]))
            sp.block_need[b] = need


@ti.func
def scan_behind(state: ti.template(), s, a, lo, hi):
    """Entry a's list gets the pairs within l_r that the half walk met from the other entry's
    side when that entry is outside the block [lo, hi): the full walk's cells that are not in
    a's half walk (row cy - 1, cell cx - 1, and the own cell's entries up to a)."""
    l_r2 = collisions.scan_limits(state, s)[2]
    i = state.grid_sorted[s, a]
    p = state.grid_pos[s, a]
    key = state.grid_bucket[s, a]
    cell = grid.cell_xy(state, s, key)
    own = grid.row_keys(cell[0], cell[1], 0, state.grid_gx[s], state.grid_gy[s])
    for c in range(4):  # the full walk's parts of rows cy - 1 and cy
        part = grid.walk_part(state, s, key, cell, c, False)
        if part[0] < lo or part[1] > hi:
            for idx in range(part[0], part[1]):
                kj = state.grid_bucket[s, idx]
                if (idx < lo or idx >= hi) and grid.in_walk(part, key, a, kj, idx, False):
                    ahead = kj >= key and kj <= own[1] and (kj != key or idx > a)
                    dp = p - state.grid_pos[s, idx]
                    if not ahead and dp.dot(dp) <= l_r2:
                        grid.add_neighbour(state, s, i, state.grid_sorted[s, idx])


@ti.func
def collisions_end(state: ti.template(), sp: ti.template(), s, k):
    """Serial: the closest pair and the lists' need over the blocks, then
    ``collisions.hash_respawns`` (as after the engine's scan)."""
    if sp.ctl[DUE] != 0:
        closest = sp.block_f[1, 0]
        need = sp.block_need[0]
        for b in range(1, ti.static(sp.blocks)):
            closest = ti.min(closest, sp.block_f[1, b])
            need = ti.max(need, sp.block_need[b])
        collisions.record_closest(state, s, closest)
        collisions.hash_respawns(state, s, k, sp.ctl[LISTS] != 0, state.grid_pair_count[s], need)


def method_phases(method, rule, sp):
    """The functions ``begin(state, s, k)`` (the start of step k) and ``phase(state, s, k, b, q,
    more)`` (ticket b of phase q of ``phases`` in step k; ``more``: another step of the launch
    follows, which ``finish`` begins) of ``method`` and ``rule``."""
    avoid = method.avoid_func()
    desired = rule.desired_func()
    sample_rule = rule.sample_func()
    has_sample = sample_rule is not None
    needs = method.needs_neighbours or rule.needs_neighbours
    names = [name for name, _ in phases(method, rule)]

    @ti.func
    def inputs(state: ti.template(), s, lo, hi, bucket_order: ti.template()):
        for x in range(lo, hi):
            i = state.grid_sorted[s, x] if ti.static(bucket_order) else x
            state.u[s, i] = clip(avoid(state, s, i, state.ustar[s, i]), state.a_max[s])

    @ti.func
    def begin(state: ti.template(), s, k):
        """Serial: stop when step k is not active, else the search's decision and desired."""
        if k < state.n_steps[s] and state.failed_step[s] < 0:
            if ti.static(needs):
                search_decision(state, sp, s, k)
            if ti.static(not rule.needs_neighbours):
                desired(state, s, k)
        else:
            stop(sp)

    @ti.func
    def phase(state: ti.template(), s, k, b, q: ti.template(), more):
        lo, hi = block_range(state, sp, b)
        if ti.static(names[q] == "inputs"):  # the search's entries, each agent's input after its list
            search_block(state, sp, s, b)
            if sp.ctl[SEARCH] != 0:
                inputs(state, s, lo, hi, True)
            else:
                inputs(state, s, lo, hi, False)
        elif ti.static(names[q] == "search"):
            search_block(state, sp, s, b)
        elif ti.static(names[q] == "desired"):
            desired(state, s, k)
        elif ti.static(names[q] == "avoid"):
            inputs(state, s, lo, hi, False)
        elif ti.static(names[q] == "move"):
            move_block(state, sp, s, k, b)
        elif ti.static(names[q] == "bin"):
            bin_moved(state, sp, s, k)
        elif ti.static(names[q] == "scan"):
            scan_block(state, sp, s, b)
        else:
            collisions_end(state, sp, s, k)
            if ti.static(has_sample):
                if step.in_window(state, s, k):
                    sample_rule(state, s)
            step.finish_step(state, s, k, sp.ctl[RECORD_EVERY], sp.ctl[RECORD_BASE])
            if more:
                begin(state, s, k + 1)

    return begin, phase


def make_split_kernel(method, rule, threads: int, blocks: int):
    """Kernel ``run(state, s, n_steps, record_every, record_base)``: swarm s of ``state``
    advanced by up to ``n_steps`` steps on ``threads`` threads in ``blocks`` blocks, exactly as
    ``step.make_run_kernel``'s kernel advances it (the other arguments as that kernel's)."""
    sp = Control(blocks)
    plan = phases(method, rule)
    begin, phase = method_phases(method, rule, sp)
    starts = [1]  # ticket 0 begins the launch's first step
    for _, serial in plan:
        starts.append(starts[-1] + (1 if serial else blocks))
    per_step = starts[-1] - 1
    ctl = sp.ctl

    @ti.kernel
    def run(state: ti.template(), s: ti.i32, n_steps: ti.i32, record_every: ti.i32,
            record_base: ti.i32):
        for j in range(48):
            ctl[j] = 0
        ctl[RECORD_EVERY] = record_every
        ctl[RECORD_BASE] = record_base
        ti.loop_config(block_dim=1)  # one iteration per thread (module docstring)
        for _ in range(threads):
            total = 1 + n_steps * per_step if n_steps > 0 else 0
            while True:
                ticket = ti.atomic_add(ctl[TICKET], 1)
                if ticket >= total:
                    break
                if ticket == 0:
                    begin(state, s, state.step[s])
                else:
                    j = (ticket - 1) // per_step  # the launch's step j
                    item = ticket - j * per_step
                    q_now = 0
                    first = starts[0]
                    for q in ti.static(range(1, len(plan))):
                        if item >= starts[q]:
                            q_now = q
                            first = starts[q]
                    # wait until every ticket before this phase of step j is done
                    while ti.atomic_add(ctl[DONE], 0) < j * per_step + first:
                        pass
                    if ti.atomic_add(ctl[STOP], 0) != 0:
                        break
                    k = state.step[s]
                    for q in ti.static(range(len(plan))):
                        if q_now == q:
                            phase(state, s, k, item - first, q, j + 1 < n_steps)
                ti.atomic_add(ctl[DONE], 1)

    return run
