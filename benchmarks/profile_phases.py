"""Where a paper-workload step spends its time, phase by phase (one thread, f64, N = 20).

    TIRING_CPU_THREADS=1 python benchmarks/profile_phases.py [--swarms 256] [--steps 2000]

Each method x start is first simulated to ``--settle`` seconds with the engine; from that state
kernels built of growing subsets of the step's phases run ``--steps`` steps (the state reloaded
before each), and the differences of their CPU times give each phase's cost in ns per agent-step:
  neighbours: the neighbour-set build; inputs: the desired inputs; avoid: the method's F and the
  clip (frozen state); move: integrate + delay buffer; collide: the collision pass; metrics: the
  metric sampling inside the window (every step sampled here). With the pair lists the collision
  pass builds the next step's neighbour lists, so "collide" is then the pass minus the search it
  saves.
CPU time of the process, not wall time: the machine is shared.
"""

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import tiring  # noqa: E402
from tiring import bench, engine, registry, runtime  # noqa: E402

PHASES = ("neighbours", "inputs", "avoid", "move", "collide", "metrics")


def build(algorithm, phases):
    import taichi as ti

    from tiring.kernels import collisions, neighbours, step
    from tiring.kernels.avoid import cbc
    from tiring.kernels.common import clip, desired_inputs

    avoid = registry.get(algorithm).avoid_func()
    nbrs = neighbours.for_mode("all_pairs")
    collide = collisions.for_mode("all_pairs")

    @ti.kernel
    def run(sw: ti.template(), n: ti.i32):
        for s in range(sw.S):
            for _ in range(n):
                k = sw.step[s]
                if ti.static("neighbours" in phases):
                    nbrs(sw, s)
                if ti.static("inputs" in phases):
                    desired_inputs(sw, s, k)
                if ti.static("avoid" in phases):
                    if ti.static(algorithm == "cbc"):
                        # as tiring.kernels.cbc_step does: each pair's constraint once
                        cbc.pair_constraints(sw, s)
                        for i in range(sw.N):
                            sw.u[s, i] = clip(cbc.avoid_paired(sw, s, i, sw.ustar[s, i]),
                                              sw.a_max[s])
                    else:
                        for i in range(sw.N):
                            sw.u[s, i] = clip(avoid(sw, s, i, sw.ustar[s, i]), sw.a_max[s])
                if ti.static("move" in phases):
                    step.integrate(sw, s, k)
                    step.push_history(sw, s, k)
                if ti.static("collide" in phases):
                    collide(sw, s, k)
                if ti.static("metrics" in phases):
                    step.sample_metrics(sw, s, k)
                sw.step[s] = k + 1

    return run


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--swarms", type=int, default=256)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--settle", type=float, default=150.0)
    ap.add_argument("--methods", default=",".join(bench.PAPER_C_R))
    ap.add_argument("--starts", default=",".join(bench.STARTS))
    ap.add_argument("--repeats", type=int, default=2,
                    help="timed runs per kernel, interleaved over the kernels; the fastest counts")
    a = ap.parse_args()
    S = a.swarms
    print(f"ns per agent-step, one thread: {os.environ.get('TIRING_CPU_THREADS')}; {S} swarms x "
          f"{a.steps} steps from t = {a.settle:g} s")
    print(f"{'method':<10}{'start':<6}" + "".join(f"{p:>11}" for p in PHASES) + f"{'total':>9}")
    for method in a.methods.split(","):
        for start in a.starts.split(","):
            spec = bench.paper_spec(method, start, S, a.settle)
            p = tiring.Params(**spec["params"])
            init = {}
            if start == "ring":
                init["initial_positions"], init["initial_velocities"] = bench.ring_start(S, p.n_agents)
            # the settled state: rerun the engine's batch and keep its state object
            tiring.simulate(p, range(S), precision="f64", **init)
            from tiring.kernels.state import BatchShape

            sw = engine.swarm_state(BatchShape(engine.padded_size(S, p.n_agents), p.n_agents,
                                               engine.history_slots(p.delay_steps),
                                               engine.neighbour_list_start(p), 1, True), p)
            snap = {f: getattr(sw, f).to_numpy() for f in ("pos", "vel", "hist", "step", "u", "ustar")}
            long = p.replace(t_end=1e6, window=1e6)  # every step is in the window: metrics sampled
            plist = [long] * sw.S
            kernels = [build(method, PHASES[:k]) for k in range(1, len(PHASES) + 1)]
            if method == "cbc":
                from tiring import cbc_stage

                sk_d2, sk_q2 = cbc_stage.skip_thresholds(plist)
                sw.cbc_skip_d2.from_numpy(sk_d2)
                sw.cbc_skip_q2.from_numpy(sk_q2)
                sw.cbc_tol.from_numpy(np.full(sw.S, 1e-9))
            import taichi as ti

            def reload():
                for f, v in snap.items():
                    getattr(sw, f).from_numpy(v)

            engine.load_swarm_data(sw, plist, np.float64, active=S)
            if method == "cbc":
                sw.cbc_skip_d2.from_numpy(sk_d2)
                sw.cbc_skip_q2.from_numpy(sk_q2)
                sw.cbc_tol.from_numpy(np.full(sw.S, 1e-9))
            for kern in kernels:  # compile
                reload()
                kern(sw, 2)
            best = [None] * len(kernels)
            for _ in range(a.repeats):  # interleaved: every kernel sees the same load
                for q, kern in enumerate(kernels):
                    reload()
                    ti.sync()
                    t0 = time.process_time()
                    kern(sw, a.steps)
                    ti.sync()
                    t = time.process_time() - t0
                    best[q] = t if best[q] is None else min(best[q], t)
            costs, prev = {}, 0.0
            for q, t in enumerate(best):
                ns = t / (S * p.n_agents * a.steps) * 1e9
                costs[PHASES[q]] = ns - prev
                prev = ns
            print(f"{method:<10}{start:<6}" + "".join(f"{costs[q]:>11.1f}" for q in PHASES)
                  + f"{prev:>9.1f}", flush=True)


if __name__ == "__main__":
    main()
