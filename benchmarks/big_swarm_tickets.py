"""One big swarm on every core without a thread-pool round trip per phase: a ticket-ordered step.

    TIRING_CPU_THREADS=2 python benchmarks/big_swarm_tickets.py [--agents 10000] [--steps 300]
        [--method potential] [--blocks 0]

Issue 23 item 3. The removed wide path paid a pool round trip (the workers asleep on a condition
variable, then woken) for each of its 11 phases per step. Here one launch runs every step of one
swarm (swarm 0 of the state; ``tiring.bench.large_spec``'s workload): its outermost loop has one
iteration per thread, and each takes tickets from a shared counter (``ti.atomic_add``) until all
are taken. A step is ``3 + 3 * blocks`` tickets, in this order:
  S1 (serial): active?; the neighbour search's decision (the lists the last collision pass
      built, or the grid binned for a search: ``spatial_hash.neighbours``); the rule's desired;
  P1 (a ticket per block of entries): the search for the block's bucket-ordered entries where S1
      asked for it (each writes only its own agent's list; the need's max is order-free), then
      each agent's avoidance and clip (each writes only its own u);
  P2 (per block): the move (``step.move``), the block's fastest speed;
  S2 (serial): travel; ``collisions.hash_scan_due`` (the grid of the moved agents); lists?
  P3 (per block): the grid scan along the full walk instead of the half walk, so that each entry
      writes only its own next-step list; the pairs met from their lower entry give the block's
      closest distance and the colliding pairs (a shared slot counter; they are sorted before use);
  S3 (serial): ``collisions.hash_respawns`` and ``record_closest`` from the blocks' results, the
      rule's window metrics and ``step.finish_step``.
A ticket waits (spinning on the count of finished tickets) only for tickets of earlier phases,
which other threads already hold, so the ticket with the lowest number never waits: it cannot
deadlock whatever the thread count (with one thread it is the plain serial order). Lists are sets
in ascending order, min and max are exact in any order and the pairs are sorted, so the final
state must equal the engine's bit for bit (checked; a list past its capacity K would differ, but
then the engine grows K and redoes the batch).

A measurement, not an engine path: the ring rule, methods without per-swarm scratch (potential,
gyro; ORCA's and CBC's scratch is one per swarm, so their blocks would share it), CPU only.
Prints wall and CPU time per agent-step of the engine's kernel and of this one, interleaved, the
fastest of ``--rounds``, and whether the final states are equal.
"""

import argparse
import os
import resource
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import tiring  # noqa: E402
from tiring import bench, engine, registry, runtime  # noqa: E402

COMPARE = ("pos", "vel", "u", "ustar", "collisions", "min_d2", "nbr_count", "nbr_need", "step")


def cpu():
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def ticket_kernel(method_name, threads, blocks):
    import taichi as ti

    from tiring.kernels import collisions, spatial_hash as grid, step
    from tiring.kernels.common import clip

    method = registry.get(method_name)
    avoid = method.avoid_func()
    rule = registry.get_rule("ring")
    desired = rule.desired_func()
    sample_rule = rule.sample_func()
    has_sample = sample_rule is not None
    # next ticket, tickets done, search in P1, step active, scan due, lists in P3, pairs met
    ctl = ti.field(ti.i32, shape=8)
    block_f = ti.field(ti.f64, shape=(2, blocks))  # per block: fastest |v|^2, closest d^2
    block_need = ti.field(ti.i32, shape=blocks)
    per_step = 3 + 3 * blocks
    starts = (0, 1, 1 + blocks, 1 + 2 * blocks, 2 + 2 * blocks, 2 + 3 * blocks)

    @ti.func
    def wait_for(need):
        while ti.atomic_add(ctl[1], 0) < need:
            pass

    @ti.func
    def block_range(state: ti.template(), b):
        size = (state.N + blocks - 1) // blocks
        lo = b * size
        return lo, ti.min(lo + size, state.N)

    @ti.func
    def s1(state: ti.template(), s, k):
        """The step's start: active?, the search's decision (spatial_hash.neighbours), desired."""
        active = k < state.n_steps[s] and state.failed_step[s] < 0
        ctl[3] = 1 if active else 0
        if active:
            l_r = state.sensing[s]
            state.grid_nbr_want[s] = k + 1
            query = 0
            if l_r > 0 and state.grid_nbr_tag[s] == k + 1:
                state.grid_nbr_tag[s] = 0
            elif l_r > 0:
                grid.prepare_grid(state, s)
                query = 1
            else:
                for i in range(state.N):
                    state.nbr_count[s, i] = 0
            ctl[2] = query
            desired(state, s, k)

    @ti.func
    def p1(state: ti.template(), s, k, b):
        """Block b: the search where S1 asked for it (bucket-ordered entries), then F and clip."""
        lo, hi = block_range(state, b)
        if ctl[2] != 0:
            l_r = state.sensing[s]
            need = 0
            for a in range(lo, hi):
                need = ti.max(need, grid.query_entry(state, s, a, l_r * l_r))
                i = state.grid_sorted[s, a]
                state.u[s, i] = clip(avoid(state, s, i, state.ustar[s, i]), state.a_max[s])
            ti.atomic_max(state.nbr_need[s], need)
        else:
            for i in range(lo, hi):
                state.u[s, i] = clip(avoid(state, s, i, state.ustar[s, i]), state.a_max[s])

    @ti.func
    def p2(state: ti.template(), s, k, b):
        """Block b moves (step.integrate's per-agent part)."""
        lo, hi = block_range(state, b)
        fastest2 = 0.0
        for i in range(lo, hi):
            fastest2 = ti.max(fastest2, step.move(state, s, i, k))
        block_f[0, b] = fastest2

    @ti.func
    def s2(state: ti.template(), s, k):
        """travel (integrate's), then collisions.hash_pass's start: due?, binning, lists?"""
        fastest2 = 0.0
        for b in range(blocks):
            fastest2 = ti.max(fastest2, block_f[0, b])
        state.travel[s] += state.dt[s] * ti.sqrt(fastest2)
        due = collisions.hash_scan_due(state, s)
        ctl[4] = 1 if due else 0
        ctl[5] = 0
        ctl[6] = 0
        if due:
            lists = state.sensing[s] > 0 and state.grid_nbr_want[s] == k + 1
            ctl[5] = 1 if lists else 0

    @ti.func
    def p3(state: ti.template(), s, k, b):
        """Block b of the grid scan: the engine's half walk from each of its entries (the pairs'
        closest distance and the colliding pairs, each pair met once); with lists, a pair within
        l_r goes into both agents' next-step lists when both entries are the block's, else into
        its own agent's only, and the block's entries walk the rest of the full walk (the cells
        behind) for the pairs whose other entry lies outside the block: every list is written by
        the block that owns its entry alone."""
        if ctl[4] != 0:
            lo, hi = block_range(state, b)
            limits = collisions.scan_limits(state, s)
            limit2, base2, l_r2 = limits[0], limits[1], limits[2]
            lists = ctl[5] != 0
            if lists:
                for a in range(lo, hi):
                    state.nbr_count[s, state.grid_sorted[s, a]] = 0
            gx = state.grid_gx[s]
            gy = state.grid_gy[s]
            closest = base2
            for a in range(lo, hi):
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
                            if lists and d2 <= l_r2:
                                j = state.grid_sorted[s, idx]
                                grid.add_neighbour(state, s, i, j)
                                if idx >= lo and idx < hi:
                                    grid.add_neighbour(state, s, j, i)
                            if d2 < base2:
                                closest = ti.min(closest, d2)
                                if d2 < limit2:
                                    collisions.keep_pair(state, s, a, idx,
                                                         ti.atomic_add(ctl[6], 1))
                if lists:
                    own = grid.row_keys(cell[0], cell[1], 0, gx, gy)
                    ahead = grid.row_keys(cell[0], cell[1], 1, gx, gy)
                    for c in range(4):  # the full walk's rows cy - 1 and cy: the cells behind
                        part = grid.walk_part(state, s, key, cell, c, False)
                        if part[0] < lo or part[1] > hi:
                            for idx in range(part[0], part[1]):
                                kj = state.grid_bucket[s, idx]
                                if (idx < lo or idx >= hi) and idx != a \
                                        and grid.in_walk(part, key, a, kj, idx, False):
                                    forward = (kj >= key and kj <= own[1]
                                               and (kj != key or idx > a)) \
                                        or (kj >= ahead[0] and kj <= ahead[1])
                                    dp = p - state.grid_pos[s, idx]
                                    if not forward and dp.dot(dp) <= l_r2:
                                        grid.add_neighbour(state, s, i, state.grid_sorted[s, idx])
            need = 0
            if lists:
                for a in range(lo, hi):
                    i = state.grid_sorted[s, a]
                    c = state.nbr_count[s, i]
                    need = ti.max(need, c)
                    state.nbr_count[s, i] = ti.min(c, ti.static(state.K))
            block_f[1, b] = closest
            block_need[b] = need

    @ti.func
    def s3(state: ti.template(), s, k):
        """collisions.hash_respawns and record_closest on the blocks' results, then the rest
        of the step (the rule's window metrics, step.finish_step)."""
        if ctl[4] != 0:
            closest = block_f[1, 0]
            need = block_need[0]
            for b in range(1, blocks):
                closest = ti.min(closest, block_f[1, b])
                need = ti.max(need, block_need[b])
            collisions.record_closest(state, s, closest)
            n_pairs = ctl[6]
            lists = ctl[5] != 0
            respawns = n_pairs > 0 and state.collide[s] != 0
            if lists and not respawns:  # grid.finish_pair_lists (the counts are capped)
                state.nbr_need[s] = ti.max(state.nbr_need[s], need)
            state.grid_nbr_tag[s] = k + 2 if lists and not respawns else 0
            if respawns:
                if n_pairs <= ti.static(state.grid_pairs_cap):
                    collisions.respawn_in_order(state, s, k, n_pairs)
                else:
                    collisions.respawn_scan(state, s, k)
                state.scan_d[s] = 0.0
            state.grid_tag[s] = 0 if respawns else k + 2
        if ti.static(has_sample):
            if step.in_window(state, s, k):
                sample_rule(state, s)
        step.finish_step(state, s, k, 0, 0)

    @ti.kernel
    def run(state: ti.template(), n_steps: ti.i32):
        # one iteration per thread: Taichi's CPU backend otherwise hands a small range-for out in
        # blocks (every iteration of this 2-iteration loop to one thread: the second never ran)
        ti.loop_config(block_dim=1)
        for t in range(threads):
            s = 0
            total_tickets = n_steps * per_step
            while True:
                ticket = ti.atomic_add(ctl[0], 1)
                if ticket >= total_tickets:
                    break
                base = (ticket // per_step) * per_step
                item = ticket - base
                phase = 0
                start = 0
                for q in ti.static(range(1, 6)):
                    if item >= starts[q]:
                        phase = q
                        start = starts[q]
                wait_for(base + start)  # every ticket of the earlier phases is done
                k = state.step[s]
                if phase == 0:
                    s1(state, s, k)
                elif ctl[3] != 0:
                    if phase == 1:
                        p1(state, s, k, item - start)
                    elif phase == 2:
                        p2(state, s, k, item - start)
                    elif phase == 3:
                        s2(state, s, k)
                    elif phase == 4:
                        p3(state, s, k, item - start)
                    else:
                        s3(state, s, k)
                ti.atomic_add(ctl[1], 1)

    def launch(state, n_steps):
        ctl.fill(0)
        run(state, n_steps)

    return launch


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--agents", type=int, default=10000)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--method", default="potential")
    ap.add_argument("--blocks", type=int, default=0, help="P1 blocks per step (0: 4 per thread)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--radius", type=float, default=None, help="r instead of large_spec's")
    ap.add_argument("--sensing", type=float, default=None, help="l_r instead of large_spec's")
    a = ap.parse_args()
    import taichi as ti

    from tiring.kernels import step
    from tiring.kernels.state import BatchShape

    spec = bench.large_spec(a.method, a.steps, n_agents=a.agents)
    p = tiring.Params(**spec["params"])
    p = p.replace(**{k: v for k, v in (("radius", a.radius), ("sensing", a.sensing)) if v is not None})
    tiring.simulate(p.replace(t_end=p.time_step * 2, window=p.time_step), [0], precision="f64")  # builds the state
    state = engine.swarm_state(BatchShape(engine.padded_size(1, p.n_agents), p.n_agents,
                                          engine.history_slots(p.delay_steps),
                                          engine.neighbour_list_start(p), 1, True), p)
    longer = p.replace(t_end=p.time_step * (10 * a.steps + 100), window=p.window)
    engine.load_swarm_data(state, [longer] * state.S, np.float64, active=1)
    threads = runtime.cpu_thread_count() or 1
    blocks = a.blocks or 4 * threads
    snap = {f: getattr(state, f).to_numpy() for f in ("pos", "vel", "hist", "step", "u", "ustar",
                                                      "min_d2", "scan_d", "travel", "collisions",
                                                      "nbr", "nbr_count", "nbr_need")
            if hasattr(state, f)}

    def reload():  # the tags cleared: the first step bins and searches afresh
        for f, v in snap.items():
            getattr(state, f).from_numpy(v)
        for f in ("grid_tag", "grid_nbr_tag", "grid_nbr_want"):
            getattr(state, f).fill(0)

    engine_run = step.make_run_kernel(registry.get(a.method), "hash", registry.get_rule("ring"))
    kernels = {"engine": lambda st, n: engine_run(st, n, 0, 0),
               "tickets": ticket_kernel(a.method, threads, blocks)}
    finals = {}
    for name, kern in kernels.items():  # compile, and the final states to compare
        reload()
        kern(state, a.steps)
        ti.sync()
        finals[name] = {f: getattr(state, f).to_numpy() for f in COMPARE + ("nbr",)}
    same = all(np.array_equal(finals["engine"][f], finals["tickets"][f]) for f in COMPARE)
    counts = finals["engine"]["nbr_count"][0]
    same = same and all(np.array_equal(finals["engine"]["nbr"][0, i, :c], finals["tickets"]["nbr"][0, i, :c])
                        for i, c in enumerate(counts))
    best = {}
    for r in range(a.rounds):
        for name in (("engine", "tickets") if r % 2 == 0 else ("tickets", "engine")):
            reload()
            ti.sync()
            w0, c0 = time.perf_counter(), cpu()
            kernels[name](state, a.steps)
            ti.sync()
            t = (time.perf_counter() - w0, cpu() - c0)
            best[name] = min(best.get(name, t), t)
    n = p.n_agents * a.steps
    print(f"{a.method} N = {p.n_agents}, {a.steps} steps, threads {threads}, blocks {blocks}, "
          f"load {os.getloadavg()[0]:.1f}; final state identical to the engine's: "
          f"{'yes' if same else 'NO'} (collisions {int(finals['engine']['collisions'][0])}, "
          f"neighbours per agent {counts.mean():.1f})")
    for name, (wall, c) in best.items():
        print(f"  {name:<8} {n / wall:9.3g} agent-steps/s, wall {wall / n * 1e9:7.1f} ns per "
              f"agent-step, CPU {c / n * 1e9:7.1f}, CPU per wall {c / wall:.2f}")
    print(f"  engine / tickets wall: {best['engine'][0] / best['tickets'][0]:.2f}x")


if __name__ == "__main__":
    main()
