"""A/B of one paper workload's whole step: this checkout's kernels against a variant, in one process.

    TIRING_CPU_THREADS=1 python benchmarks/ab_step.py --method orca --variant /tmp/orca_b.py \
        [--start spec] [--swarms 128] [--settle 100] [--steps 2000] [--rounds 6] \
        [--set n_agents=40 --set cautiousness=1.35]

The workload (tiring.bench.paper_spec: N = 20, r = 0.15, l_r = 1, f64, the all-pairs mode with its
pair lists; ``--set`` overrides a Params field) is first simulated to ``--settle`` seconds with the engine; from that state two
kernels run ``--steps`` whole steps each (neighbours, desired inputs, the method's inputs, move,
collisions, delay buffer, metrics when in the window), the state reloaded before each, A and B
alternating ``--rounds`` times. A is the engine's own step; B takes from the variant file (a
Python file imported by path) whichever of these it defines, the rest from this checkout:
  ``avoid(sw, s, i, u_star)`` (the method's F before the clip; orca, gyro, potential...),
  ``inputs(sw, s)`` (every agent's sw.u, clipped; replaces the per-agent loop, e.g. CBC's
  pair_constraints + avoid_paired),
  ``advance(sw, s, k, record_every, record_base)`` (the step's second pass, tiring.kernels.step).
Prints the CPU seconds of each run (process CPU time: the machine may be shared), the ratio of
the fastest of each (A / B: above 1 means B is faster) and the median of the paired ratios, and
whether the two final states (pos, vel, u, counters) are bit-identical.
"""

import argparse
import importlib.util
import os
import statistics
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import tiring  # noqa: E402
from tiring import bench, engine, registry  # noqa: E402

SNAPSHOT = ("pos", "vel", "hist", "step", "u", "ustar", "min_d2", "scan_d", "travel", "collisions",
            "collisions_window", "nbr", "nbr_count", "nbr_need", "nbr_tag", "sum_phi", "sum_tau",
            "sum_radius", "sum_speed", "n_samples", "close_pairs", "close_count")
COMPARE = ("pos", "vel", "u", "collisions", "min_d2", "nbr_count", "sum_phi", "sum_tau",
           "sum_radius", "sum_speed", "n_samples")


def number(text):
    """A --set value: int, float, or the text itself."""
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def load_variant(path):
    spec = importlib.util.spec_from_file_location("ab_variant", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def engine_inputs(method_name, avoid):
    """The engine's first-pass inputs of ``method_name`` with the avoid function ``avoid``."""
    import taichi as ti

    from tiring.kernels.common import clip

    if method_name == "cbc":
        from tiring.kernels.avoid import cbc

        @ti.func
        def inputs(sw: ti.template(), s):
            cbc.pair_constraints(sw, s)  # as tiring.kernels.cbc_step.inputs
            for i in range(sw.N):
                sw.u[s, i] = clip(cbc.avoid_paired(sw, s, i, sw.ustar[s, i]), sw.a_max[s])
    elif registry.get(method_name).listed_inputs is not None and avoid is None:
        inputs = registry.get(method_name).listed_inputs_func()  # as tiring.kernels.step (all pairs)
    else:
        avoid = avoid or registry.get(method_name).avoid_func()

        @ti.func
        def inputs(sw: ti.template(), s):
            for i in range(sw.N):
                sw.u[s, i] = clip(avoid(sw, s, i, sw.ustar[s, i]), sw.a_max[s])
    return inputs


def build(method_name, variant=None):
    import taichi as ti

    from tiring.kernels import neighbours, step

    method = registry.get(method_name)
    rule = registry.get_rule("ring")
    avoid = getattr(variant, "avoid", None)
    inputs = getattr(variant, "inputs", None) or engine_inputs(method_name, avoid)
    advance = getattr(variant, "advance", None) or step.make_advance("all_pairs", True, rule)
    build_neighbours = neighbours.for_mode("all_pairs")
    desired = rule.desired_func()

    @ti.kernel
    def run(sw: ti.template(), n: ti.i32):
        for s in range(sw.S):
            for _ in range(n):
                k = sw.step[s]
                if k < sw.n_steps[s] and sw.failed_step[s] < 0:
                    build_neighbours(sw, s)
                    desired(sw, s, k)
                    inputs(sw, s)
                    advance(sw, s, k, 0, 0)

    return run


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--method", required=True)
    ap.add_argument("--variant", required=True, help="Python file defining avoid / inputs / advance")
    ap.add_argument("--start", default="spec", choices=bench.STARTS)
    ap.add_argument("--swarms", type=int, default=128)
    ap.add_argument("--settle", type=float, default=100.0)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--rounds", type=int, default=6)
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="override one of the workload's Params fields (e.g. n_agents=40), repeatable")
    ap.add_argument("--window", action="store_true",
                    help="every step in the metric window (its sampling timed too)")
    a = ap.parse_args()
    import taichi as ti

    from tiring.kernels.state import BatchShape

    S = a.swarms
    spec = bench.paper_spec(a.method, a.start, S, a.settle)
    for item in a.set:
        name, value = item.split("=", 1)
        spec["params"][name] = number(value)
    p = tiring.Params(**spec["params"])
    init = {}
    if a.start == "ring":
        init["initial_positions"], init["initial_velocities"] = bench.ring_start(S, p.n_agents)
    tiring.simulate(p, range(S), precision="f64", **init)
    # the engine's state object of that batch (engine.swarm_state reuses it for the same shape)
    sw = engine.swarm_state(BatchShape(engine.padded_size(S, p.n_agents), p.n_agents,
                                       engine.history_slots(p.delay_steps),
                                       engine.neighbour_list_start(p), 1, True), p)
    snap = {f: getattr(sw, f).to_numpy() for f in SNAPSHOT if hasattr(sw, f)}
    longer = p.replace(t_end=a.settle + 2 * a.steps * p.time_step + 300.0)
    if a.window:
        longer = longer.replace(window=longer.t_end)
    plist = [longer] * sw.S
    engine.load_swarm_data(sw, plist, np.float64, active=S)
    if a.method == "cbc":
        from tiring import cbc_stage

        d2, q2 = cbc_stage.skip_thresholds(plist)
        sw.cbc_skip_d2.from_numpy(d2)
        sw.cbc_skip_q2.from_numpy(q2)
        sw.cbc_tol.from_numpy(np.full(sw.S, 1e-9))
    counters = {f: getattr(sw, f).to_numpy() for f in ("collisions", "lp3", "brakes") if hasattr(sw, f)}

    def reload():
        for f, v in snap.items():
            getattr(sw, f).from_numpy(v)
        for f, v in counters.items():
            getattr(sw, f).from_numpy(v)
        if sw.pair_lists:
            sw.pair_count.from_numpy(np.full(sw.S, -1, dtype=np.int32))

    kernels = {"A": build(a.method), "B": build(a.method, load_variant(a.variant))}
    finals = {}
    for name, kern in kernels.items():  # compile, and the final states to compare
        reload()
        kern(sw, a.steps)
        finals[name] = {f: getattr(sw, f).to_numpy() for f in COMPARE + tuple(counters)}
    differ = [f for f in finals["A"] if not np.array_equal(finals["A"][f], finals["B"][f])]
    same = not differ
    times = {"A": [], "B": []}
    for r in range(a.rounds):
        for name in (("A", "B") if r % 2 == 0 else ("B", "A")):
            reload()
            ti.sync()
            t0 = time.process_time()
            kernels[name](sw, a.steps)
            ti.sync()
            times[name].append(time.process_time() - t0)
    ns = {k: [t / (S * p.n_agents * a.steps) * 1e9 for t in v] for k, v in times.items()}
    paired = [x / y for x, y in zip(times["A"], times["B"])]
    print(f"{a.method} {a.start} settle {a.settle:g} s, {S} swarms x {a.steps} steps, "
          f"load {os.getloadavg()[0]:.1f}")
    for k in ("A", "B"):
        print(f"  {k}: ns per agent-step " + " ".join(f"{x:.1f}" for x in ns[k]))
    print(f"  A/B fastest {min(times['A']) / min(times['B']):.3f}, paired median "
          f"{statistics.median(paired):.3f}; bit-identical final state: {'yes' if same else 'NO: ' + ', '.join(differ)}")


if __name__ == "__main__":
    main()
