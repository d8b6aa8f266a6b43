"""ORCA throughput (issue 4): tiring's in-kernel ORCA beside RVO2 (pyrvo) on the same agents.

Workload: B swarms of N agents (default 1000 x 20 = 20000 agents), each swarm a ring of radius
3.716 (the ring state) with tangential velocities v_0, sensing l_r = 10 so that every agent has
all N - 1 others as neighbours; r = 0.1 (combined radius D_s = 0.21), time horizon c_r = 2 s,
dt = 0.015 s.

  tiring: `tiring.simulate` of the whole model (neighbour sets, ring controller with its delay
          buffer, ORCA, clip, Euler step, collisions, metrics), one thread per swarm, the time
          loop inside the kernel. Compilation is excluded (a short warm-up run first).
  RVO2:   pyrvo's `RVOSimulator.do_step` on the same 20000 agents in one simulator (swarms 100
          apart on a grid, neighbor_dist = l_r, max_neighbors = N, radius D_s / 2, the same time
          horizon, time step and maximum speed), preferred velocity = current velocity. pyrvo's
          build is single-threaded; do_step is ORCA alone (kd-tree, neighbours, linear programs).

Reports agent-steps per second of wall time, and per second of CPU time (all threads: robust
against other load on a shared machine). Usage:

    python benchmarks/bench_orca.py [--swarms 1000] [--agents 20] [--steps 2000] [--rvo-steps 40]
                                    [--precision f64 f32] [--threads T]
"""
import argparse
import os
import time

import numpy as np


def ring_state(B, N, seed=1):
    rng = np.random.default_rng(seed)
    angle = 2 * np.pi * np.arange(N) / N + rng.normal(0, 0.01, (B, N))
    pos = 3.716 * np.stack([np.cos(angle), np.sin(angle)], axis=-1)
    vel = 0.12 * np.stack([-np.sin(angle), np.cos(angle)], axis=-1)
    return pos, vel


def bench_tiring(pos, vel, steps, precision, sensing, radius, horizon):
    import tiring

    B, N = pos.shape[:2]
    p = tiring.Params(algorithm="orca", n_agents=N, radius=radius, sensing=sensing,
                      cautiousness=horizon, dt=0.015, t_end=steps * 0.015, window=0.0)
    # warm-up: compile the kernel for this batch shape
    tiring.simulate(p.replace(t_end=10 * 0.015), range(B), precision=precision,
                    initial_positions=pos, initial_velocities=vel)
    c0 = time.process_time()
    res = tiring.simulate(p, range(B), precision=precision, initial_positions=pos,
                          initial_velocities=vel)
    cpu = time.process_time() - c0
    n = B * N * p.n_steps
    return dict(wall=res.wall_seconds, cpu=cpu, rate=n / res.wall_seconds, rate_cpu=n / cpu,
                lp3=int(res.lp3.sum()), collisions=int(res.collisions.sum()))


def bench_rvo2(pos, vel, steps, sensing, radius, horizon):
    import pyrvo

    B, N = pos.shape[:2]
    side = int(np.ceil(np.sqrt(B)))
    offset = 100.0 * np.stack([np.arange(B) % side, np.arange(B) // side], axis=-1)
    P = (pos + offset[:, None]).reshape(-1, 2)
    V = vel.reshape(-1, 2)
    r = 2.1 * radius / 2
    sim = pyrvo.RVOSimulator(0.015, sensing, N, horizon, 1.0, r, 0.12)
    for k in range(B * N):
        sim.add_agent(tuple(P[k]), sensing, N, horizon, 1.0, r, 0.12, tuple(V[k]))
        sim.set_agent_pref_velocity(k, tuple(V[k]))
    sim.do_step()
    neighbours = np.mean([sim.get_agent_num_agent_neighbors(k) for k in range(0, B * N, 97)])
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(steps):
        sim.do_step()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    n = B * N * steps
    return dict(wall=wall, cpu=cpu, rate=n / wall, rate_cpu=n / cpu, neighbours=neighbours)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--swarms", type=int, default=1000)
    ap.add_argument("--agents", type=int, default=20)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--rvo-steps", type=int, default=40)
    ap.add_argument("--precision", nargs="+", default=["f64", "f32"])
    ap.add_argument("--threads", type=int, default=None, help="Taichi CPU threads (default: all)")
    ap.add_argument("--sensing", type=float, default=10.0)
    ap.add_argument("--radius", type=float, default=0.1)
    ap.add_argument("--horizon", type=float, default=2.0)
    a = ap.parse_args()
    if a.threads:
        os.environ["TIRING_CPU_THREADS"] = str(a.threads)
    pos, vel = ring_state(a.swarms, a.agents)
    print(f"ORCA, {a.swarms} swarms x {a.agents} agents, l_r = {a.sensing}, r = {a.radius}, "
          f"c_r = {a.horizon} s, dt = 0.015 s; cores: {os.cpu_count()}, "
          f"load average {os.getloadavg()[0]:.1f}")
    rvo = bench_rvo2(pos, vel, a.rvo_steps, a.sensing, a.radius, a.horizon)
    print(f"  RVO2 (pyrvo, 1 thread)  {rvo['rate']:.3g} agent-steps/s wall, "
          f"{rvo['rate_cpu']:.3g} per CPU-second ({a.rvo_steps} steps, {rvo['wall']:.1f} s, "
          f"{rvo['neighbours']:.1f} neighbours per agent)")
    for precision in a.precision:
        t = bench_tiring(pos, vel, a.steps, precision, a.sensing, a.radius, a.horizon)
        print(f"  tiring orca {precision}        {t['rate']:.3g} agent-steps/s wall "
              f"({t['rate'] / rvo['rate']:.1f}x RVO2), {t['rate_cpu']:.3g} per CPU-second "
              f"({t['rate_cpu'] / rvo['rate_cpu']:.1f}x); {a.steps} steps in {t['wall']:.1f} s, "
              f"LP3 agent-steps {t['lp3']}, collisions {t['collisions']}")
    rvo2 = bench_rvo2(pos, vel, a.rvo_steps, a.sensing, a.radius, a.horizon)
    print(f"  RVO2 again (load check)  {rvo2['rate']:.3g} agent-steps/s wall, "
          f"{rvo2['rate_cpu']:.3g} per CPU-second")


if __name__ == "__main__":
    main()
