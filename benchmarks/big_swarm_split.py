"""One big swarm (hash path) on every core: can a step's per-agent phases run over (swarm, agent)?

    TIRING_CPU_THREADS=2 python benchmarks/big_swarm_split.py [--agents 10000] [--steps 200]

Issue 23 item 3. The engine runs one thread per swarm, the time loop inside one launch, so one
swarm uses one core. Taichi parallelises only a kernel's outermost loops, so a swarm's agents can
only be spread over threads by a launch (at least) per step whose phases are outermost loops over
(swarm, agent). This measures the phase that would carry most of such a split step, the
neighbour search through the grid (``spatial_hash.query_entry``: it reads only the grid and writes
only its own agent's list, so entries can go to any thread), on the state of the issue's
workload (potential, N agents, r = 0.01, l_r = 0.1, after ``--settle`` seconds):
  engine: the engine's whole step (``step.make_run_kernel``), one launch for all the steps;
  serial: the search, one launch per step, one thread per swarm (as the engine would run it);
  agents: the search, one launch per step, ``for s, a in ti.ndrange(S, N)`` (Taichi hands
          iterations to its threads in blocks of 32, default_cpu_block_dim; runtime.py);
  blocks: the search, one launch per step, the agents in as many contiguous blocks as threads.
Wall and CPU seconds of the process (CPU per wall: how many cores it kept busy), ns per
agent-step; the lists of every variant are compared with the serial search's.
"""

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import tiring  # noqa: E402
from tiring import engine, runtime  # noqa: E402


def kernels(blocks):
    import taichi as ti

    from tiring.kernels import spatial_hash as grid

    @ti.kernel
    def prepare(state: ti.template()):
        for s in range(state.S):
            grid.build_grid(state, s)

    @ti.kernel
    def serial(state: ti.template()):
        for s in range(state.S):
            l_r = state.sensing[s]
            for a in range(state.N):
                grid.query_entry(state, s, a, l_r * l_r)

    @ti.kernel
    def agents(state: ti.template()):
        for s, a in ti.ndrange(state.S, state.N):
            l_r = state.sensing[s]
            grid.query_entry(state, s, a, l_r * l_r)

    @ti.kernel
    def in_blocks(state: ti.template()):
        for s, b in ti.ndrange(state.S, blocks):
            l_r = state.sensing[s]
            size = (state.N + blocks - 1) // blocks
            for a in range(b * size, ti.min((b + 1) * size, state.N)):
                grid.query_entry(state, s, a, l_r * l_r)

    return prepare, {"serial": serial, "agents": agents, "blocks": in_blocks}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--agents", type=int, default=10000)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--settle", type=float, default=20.0)
    ap.add_argument("--rounds", type=int, default=3)
    a = ap.parse_args()
    import taichi as ti

    from tiring.kernels import step
    from tiring.kernels.state import BatchShape
    from tiring import registry

    p = tiring.Params(algorithm="potential", n_agents=a.agents, radius=0.01, sensing=0.1,
                      t_end=a.settle, window=a.settle / 2)
    tiring.simulate(p, [0], precision="f64")
    state = engine.swarm_state(BatchShape(engine.padded_size(1, p.n_agents), p.n_agents,
                                          engine.history_slots(p.delay_steps),
                                          engine.neighbour_list_start(p), 1, True), p)
    threads = runtime.cpu_threads() or os.cpu_count()
    prepare, search = kernels(max(1, threads))
    run = step.make_run_kernel(registry.get("potential"), "hash", registry.get_rule("ring"))
    snap = {f: getattr(state, f).to_numpy() for f in ("pos", "vel", "hist", "step", "u", "ustar",
                                                      "min_d2", "scan_d", "travel")}
    longer = p.replace(t_end=a.settle + 10 * a.steps * p.time_step + 100.0)
    engine.load_swarm_data(state, [longer] * state.S, np.float64, active=1)

    def reload():
        for f, v in snap.items():
            getattr(state, f).from_numpy(v)

    prepare(state)
    lists = {}
    for name, kern in search.items():  # compile, and the lists to compare
        state.nbr_count.fill(0)
        kern(state)
        lists[name] = (state.nbr.to_numpy()[:1], state.nbr_count.to_numpy()[:1])
    same = all(np.array_equal(lists[k][1], lists["serial"][1])
               and all(np.array_equal(lists[k][0][0, i, :c], lists["serial"][0][0, i, :c])
                       for i, c in enumerate(lists["serial"][1][0]))
               for k in lists)
    reload()
    run(state, 2, 0, 0)
    best = {}
    for _ in range(a.rounds):
        reload()
        ti.sync()
        w0, c0 = time.perf_counter(), time.process_time()
        run(state, a.steps, 0, 0)
        ti.sync()
        t = (time.perf_counter() - w0, time.process_time() - c0)
        best["engine"] = min(best.get("engine", t), t)
        for name, kern in search.items():
            ti.sync()
            w0, c0 = time.perf_counter(), time.process_time()
            for _ in range(a.steps):
                kern(state)
            ti.sync()
            t = (time.perf_counter() - w0, time.process_time() - c0)
            best[name] = min(best.get(name, t), t)
    n = p.n_agents * a.steps
    print(f"N = {p.n_agents}, {a.steps} steps, threads {threads}, load {os.getloadavg()[0]:.1f}; "
          f"lists identical to the serial search: {'yes' if same else 'NO'}")
    for name, (wall, c) in best.items():
        print(f"  {name:<7} wall {wall / n * 1e9:7.1f} ns per agent-step, CPU {c / n * 1e9:7.1f}, "
              f"CPU per wall {c / wall:.2f}")


if __name__ == "__main__":
    main()
