"""CBC throughput (issue 5): the in-kernel QP beside the per-agent OSQP stage and ORCA, one run.

Workload (the same for all three): B swarms of N agents (default 1000 x 20) in the ring state
(radius 3.716, tangential velocities v_0, small angular noise), r = 0.1 (D_s = 0.21), dt = 0.015 s,
the whole model per step (neighbour sets, ring controller with its delay buffer, avoidance, clip,
Euler step, collisions, metrics), one thread per swarm with the time loop inside the kernel
(compilation excluded: a short warm-up run first). Two neighbourhoods:
  "all": l_r = 10, every agent has all N - 1 others as neighbours (ORCA's benchmark);
  "ring": l_r = 1, the paper's sensing radius (each agent sees its ring neighbours);
and a busy workload, "start": the SPEC start (spiral lattice, random headings), l_r = 1,
c_r = 100, where constraints bind in about a third of the agent-steps and agents brake.
Methods:
  cbc kernel: Params(algorithm="cbc", cautiousness=1), the exact in-kernel QP with its self-check;
  cbc osqp:   the same with cbc_solver="osqp" (one OSQP problem per agent per step, on the host)
              on fewer swarms (--osqp-swarms) and steps (--osqp-steps), reported per agent-step;
  orca:       Params(algorithm="orca", cautiousness=2) when tiring/kernels/avoid/orca.py exists.
Reports agent-steps per second of wall time and per CPU-second (all threads; robust against other
load on a shared machine), and the ratios the issue asks for (kernel / OSQP >= 1000,
kernel / orca >= 0.3). Usage:

    python benchmarks/bench_cbc.py [--swarms 1000] [--agents 20] [--steps 1000]
                                   [--osqp-swarms 10] [--osqp-steps 100] [--precision f64 f32]
    python benchmarks/bench_cbc.py --fallback-grid [--t-end 12000] [--precision f64 f32]

--fallback-grid: how rare the OSQP fallback is. A demo grid, r in {0.05, 0.1, 0.15, 0.25} x
l_r in {0.25, 0.5, 1} x c_r in {1e-5, 1e-3, 0.1, 10, 1e3, 1e5} x 2 seeds (144 cells of the
paper's axes, SPEC start), one batch per precision; prints agent-steps, brakes and fallbacks in
total and the cells with fallbacks.
"""
import argparse
import importlib.util
import json
import os
import time

import numpy as np


def ring_state(B, N, seed=1):
    rng = np.random.default_rng(seed)
    angle = 2 * np.pi * np.arange(N) / N + rng.normal(0, 0.01, (B, N))
    pos = 3.716 * np.stack([np.cos(angle), np.sin(angle)], axis=-1)
    vel = 0.12 * np.stack([-np.sin(angle), np.cos(angle)], axis=-1)
    return pos, vel


def rate(params, pos, vel, precision, warm=True, B=None):
    """Agent-steps/s of `tiring.simulate`; pos, vel None: the SPEC start of seeds 0 .. B-1."""
    import tiring

    B = pos.shape[0] if pos is not None else B
    if warm:
        tiring.simulate(params.replace(t_end=5 * 0.015, window=0.015), range(B),
                        precision=precision, initial_positions=pos, initial_velocities=vel)
    c0 = time.process_time()
    res = tiring.simulate(params, range(B), precision=precision, initial_positions=pos,
                          initial_velocities=vel)
    cpu = time.process_time() - c0
    n = B * params.n_agents * params.n_steps
    return dict(rate=n / res.wall_seconds, rate_cpu=n / cpu, wall=res.wall_seconds,
                brakes=int(res.brakes.sum()), fallbacks=int(res.fallbacks.sum()),
                collisions=int(res.collisions.sum()), agent_steps=n)


def fallback_grid(t_end, precisions):
    import tiring

    cells = [(r, l, c, seed) for r in (0.05, 0.1, 0.15, 0.25) for l in (0.25, 0.5, 1.0)
             for c in (1e-5, 1e-3, 0.1, 10.0, 1e3, 1e5) for seed in (0, 1)]
    plist = [tiring.Params(algorithm="cbc", radius=r, sensing=l, cautiousness=c, t_end=t_end,
                           window=min(2000.0, t_end))
             for r, l, c, _ in cells]
    seeds = [seed for *_, seed in cells]
    report = []
    for precision in precisions:
        t0 = time.perf_counter()
        out = tiring.run_batch(plist, seeds, precision=precision)
        wall = time.perf_counter() - t0
        steps = sum(p.n_steps * p.n_agents for p in plist)
        fb, br = out["fallbacks"], out["brakes"]
        print(f"fallback grid {precision}: {len(cells)} cells, t_end {t_end:g} s, "
              f"{steps:.3g} agent-steps in {wall:.0f} s; brakes {int(br.sum())}, fallbacks "
              f"{int(fb.sum())} ({fb.sum() / steps:.2g} per agent-step), cells with fallbacks "
              f"{int(np.sum(fb > 0))}, collisions {int(out['collisions'].sum())}, "
              f"OSQP solves {out['osqp_solves']} ({out['osqp_seconds']:.1f} s)", flush=True)
        for k in np.nonzero(fb)[0]:
            print(f"    r = {cells[k][0]}, l_r = {cells[k][1]}, c_r = {cells[k][2]:g}, seed "
                  f"{cells[k][3]}: fallbacks {int(fb[k])}, brakes {int(br[k])}")
        report.append(dict(precision=precision, cells=len(cells), t_end=t_end, agent_steps=steps,
                           wall=wall, brakes=int(br.sum()), fallbacks=int(fb.sum()),
                           cells_with_fallbacks=int(np.sum(fb > 0)),
                           safe_cells=int(out["cbc_safe"].sum())))
    print(json.dumps(report))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--swarms", type=int, default=1000)
    ap.add_argument("--agents", type=int, default=20)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--osqp-swarms", type=int, default=10)
    ap.add_argument("--osqp-steps", type=int, default=100)
    ap.add_argument("--precision", nargs="+", default=["f64", "f32"])
    ap.add_argument("--sensing", nargs="+", type=float, default=[10.0, 1.0])
    ap.add_argument("--fallback-grid", action="store_true")
    ap.add_argument("--t-end", type=float, default=12000.0)
    a = ap.parse_args()
    import tiring

    if a.fallback_grid:
        return fallback_grid(a.t_end, a.precision)

    have_orca = importlib.util.find_spec("tiring.kernels.avoid.orca") is not None
    pos, vel = ring_state(a.swarms, a.agents)
    print(f"CBC, {a.swarms} swarms x {a.agents} agents, r = 0.1, dt = 0.015 s, {a.steps} steps "
          f"(OSQP stage: {a.osqp_swarms} swarms x {a.osqp_steps} steps); cores {os.cpu_count()}, "
          f"load average {os.getloadavg()[0]:.1f}")
    report = []
    workloads = [(f"ring l_r={l:g}", l, 1.0, True) for l in a.sensing]
    workloads.append(("start l_r=1 c_r=100", 1.0, 100.0, False))
    for name, sensing, caut, ring in workloads:
        base = dict(n_agents=a.agents, radius=0.1, sensing=sensing, dt=0.015,
                    t_end=a.steps * 0.015, window=0.015)
        cbc = tiring.Params(algorithm="cbc", cautiousness=caut, **base)
        osqp_p = cbc.replace(cbc_solver="osqp", t_end=a.osqp_steps * 0.015)
        P, V = (pos, vel) if ring else (None, None)
        b = a.osqp_swarms
        for precision in a.precision:
            row = {"workload": name, "precision": precision}
            row["kernel"] = rate(cbc, P, V, precision, B=a.swarms)
            row["osqp"] = rate(osqp_p, None if P is None else P[:b], None if V is None else V[:b],
                               precision, B=b)
            if have_orca:
                orca = tiring.Params(algorithm="orca", cautiousness=2.0, **base)
                row["orca"] = rate(orca, P, V, precision, B=a.swarms)
            k, o = row["kernel"], row["osqp"]
            line = (f"  {name:<20} {precision}  cbc kernel {k['rate']:.3g} /s "
                    f"({k['rate_cpu']:.3g} per CPU-s; brakes {k['brakes']}, fallbacks "
                    f"{k['fallbacks']})  cbc osqp {o['rate']:.3g} /s ({o['rate_cpu']:.3g} per CPU-s)"
                    f"  kernel/osqp {k['rate'] / o['rate']:.0f}x (per CPU-s "
                    f"{k['rate_cpu'] / o['rate_cpu']:.0f}x)")
            if have_orca:
                r = row["orca"]
                line += (f"  orca {r['rate']:.3g} /s ({r['rate_cpu']:.3g} per CPU-s)  "
                         f"cbc/orca {k['rate'] / r['rate']:.2f} (per CPU-s "
                         f"{k['rate_cpu'] / r['rate_cpu']:.2f})")
            print(line, flush=True)
            report.append(row)
    print(json.dumps(report))


if __name__ == "__main__":
    main()
