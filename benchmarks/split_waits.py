"""Where the split step's threads wait, and A/B of a variant of its kernel (one big swarm).

    python benchmarks/split_waits.py [--method potential] [--agents 5000] [--steps 3000]
    python benchmarks/split_waits.py --variant benchmarks/ab_variants/split_affinity.py --rounds 4

Without ``--variant``: ``tiring.bench.large_spec``'s swarm (SPEC start, the paper's c_r, r = 0.15,
l_r = 1, the spatial hash, f64) run with TIRING_SPLIT_STEP=on on a copy of
``split_step.make_split_kernel`` that counts, per thread, the spin-wait loops a ticket makes
before its phase may start (each loop one atomic read of the done count; ``--calibrate`` times
one loop with one thread spinning while the other works, about 30-40 ns on the Zen 5 VM). The
waits before "inputs" are the finish and the next start (serial), before "move" the end of the
inputs' blocks, before "scan" the grid build (serial), before "finish" the end of the scan's.

With ``--variant FILE`` (a Python file defining ``make(method, rule, threads, blocks)``, which
returns a kernel with the split kernel's signature): the engine's split kernel (A) and the
variant's (B) alternate ``--rounds`` times in this process; prints each run's wall time, A/B of
the fastest, of the medians and the paired median (above 1: B faster), and whether every
metric is bit for bit the same.
"""
import argparse
import importlib.util
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import taichi as ti  # noqa: E402

import tiring  # noqa: E402
from tiring import bench, runtime, stage  # noqa: E402
from tiring.kernels import split_step as ss  # noqa: E402

METRICS = ("lam", "collisions", "min_distance", "ring_radius", "speed")


def counting_kernel(method, rule, threads: int, blocks: int):
    """``split_step.make_split_kernel``'s kernel, counting spin loops per (thread, phase) into
    ``run.spins`` [threads, phases] i64."""
    sp = ss.Control(blocks)
    plan = ss.phases(method, rule)
    begin, phase = ss.method_phases(method, rule, sp)
    starts = [1]
    for _, serial in plan:
        starts.append(starts[-1] + (1 if serial else blocks))
    per_step = starts[-1] - 1
    ctl = sp.ctl
    spins = ti.field(ti.i64, shape=(threads, len(plan)))

    @ti.kernel
    def run(state: ti.template(), s: ti.i32, n_steps: ti.i32, record_every: ti.i32,
            record_base: ti.i32):
        for j in range(48):
            ctl[j] = 0
        ctl[ss.RECORD_EVERY] = record_every
        ctl[ss.RECORD_BASE] = record_base
        ti.loop_config(block_dim=1)
        for t in range(threads):
            total = 1 + n_steps * per_step if n_steps > 0 else 0
            while True:
                ticket = ti.atomic_add(ctl[ss.TICKET], 1)
                if ticket >= total:
                    break
                if ticket == 0:
                    begin(state, s, state.step[s])
                else:
                    j = (ticket - 1) // per_step
                    item = ticket - j * per_step
                    q_now = 0
                    first = starts[0]
                    for q in ti.static(range(1, len(plan))):
                        if item >= starts[q]:
                            q_now = q
                            first = starts[q]
                    n = 0
                    while ti.atomic_add(ctl[ss.DONE], 0) < j * per_step + first:
                        n += 1
                    spins[t, q_now] += n
                    if ti.atomic_add(ctl[ss.STOP], 0) != 0:
                        break
                    k = state.step[s]
                    for q in ti.static(range(len(plan))):
                        if q_now == q:
                            phase(state, s, k, item - first, q, j + 1 < n_steps)
                ti.atomic_add(ctl[ss.DONE], 1)

    run.spins, run.plan = spins, plan
    return run


def calibrate() -> float:
    """ns per spin loop: one thread spins on the done count while the other works."""
    ctl = ti.field(ti.i32, shape=48)
    out = ti.field(ti.f64, shape=1)
    count = ti.field(ti.i64, shape=1)

    @ti.kernel
    def pair(n: ti.i32):
        for j in range(48):
            ctl[j] = 0
        ti.loop_config(block_dim=1)
        for t in range(2):
            if t == 1:
                x = 1.0
                for _ in range(n):
                    x = x * 1.0000001 + 1e-9
                out[0] = x
                ti.atomic_add(ctl[ss.DONE], 1)
            else:
                m = 0
                while ti.atomic_add(ctl[ss.DONE], 0) < 1:
                    m += 1
                count[0] = m

    pair(10**5)
    t0 = time.perf_counter()
    pair(10**7)
    wall = time.perf_counter() - t0
    return wall * 1e9 / max(int(count[0]), 1)


def run_once(p):
    w0, c0 = time.perf_counter(), time.process_time()
    res = tiring.simulate(p, [0], precision="f64")
    m = {k: np.asarray(getattr(res, k)) for k in METRICS}
    return time.perf_counter() - w0, time.process_time() - c0, m


def with_kernel(make):
    """stage.split_kernel replaced by ``make``'s kernels (one per method and thread count)."""
    built = {}

    def split_kernel(method, rule, threads):
        key = (method.name, method.origin, rule.name, threads)
        if key not in built:
            built[key] = make(method, rule, threads, stage.BLOCKS_PER_THREAD * threads)
        return built[key]

    return split_kernel, built


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--method", default="potential")
    ap.add_argument("--agents", type=int, default=5000)
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--variant", help="a Python file defining make(method, rule, threads, blocks)")
    ap.add_argument("--calibrate", action="store_true", help="time one spin loop first")
    a = ap.parse_args()
    runtime.ensure("cpu", "f64")
    os.environ["TIRING_SPLIT_STEP"] = "on"
    p = tiring.Params(**bench.large_spec(a.method, a.steps, n_agents=a.agents)["params"])
    warm = p.replace(t_end=2 * p.time_step, window=p.time_step)
    print(f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}  {runtime.cpu_thread_count()} "
          f"threads, {a.method} N = {a.agents}, {p.n_steps} steps")
    if a.calibrate:
        print(f"one spin loop: {calibrate():.1f} ns")
    engine_kernel = stage.split_kernel
    if a.variant is None:
        stage.split_kernel, built = with_kernel(counting_kernel)
        tiring.simulate(warm, [0], precision="f64")
        for k in built.values():
            k.spins.fill(0)
        wall, cpu, _ = run_once(p)
        k, = built.values()
        spins = k.spins.to_numpy() / p.n_steps
        print(f"wall {wall:.3f} s ({wall / p.n_steps * 1e6:.0f} us a step), {cpu / wall:.2f} CPU-s "
              f"per wall s; spin loops per step before each phase (per thread):")
        for q, (name, serial) in enumerate(k.plan):
            print(f"  {name:>8} {'(serial)' if serial else '':>8} {spins[:, q].sum():8.0f}  "
                  + " ".join(f"{x:7.0f}" for x in spins[:, q]))
        return
    spec = importlib.util.spec_from_file_location("split_variant", a.variant)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    variant_kernel, _ = with_kernel(mod.make)
    kernels = {"A": engine_kernel, "B": variant_kernel}
    for name in "AB":
        stage.split_kernel = kernels[name]
        tiring.simulate(warm, [0], precision="f64")
    walls, metrics = {"A": [], "B": []}, {}
    for r in range(a.rounds):
        for name in ("AB" if r % 2 == 0 else "BA"):
            stage.split_kernel = kernels[name]
            wall, _, metrics[name] = run_once(p)
            walls[name].append(wall)
    stage.split_kernel = engine_kernel
    wa, wb = np.array(walls["A"]), np.array(walls["B"])
    same = all(np.array_equal(metrics["A"][k], metrics["B"][k], equal_nan=True) for k in METRICS)
    for name in "AB":
        print(f"  {name}: " + " ".join(f"{w:.3f}" for w in walls[name]) + " s")
    print(f"  A/B fastest {wa.min() / wb.min():.3f}, medians {np.median(wa) / np.median(wb):.3f}, "
          f"paired median {np.median(wa / wb):.3f}; identical results: {same}")


if __name__ == "__main__":
    main()
