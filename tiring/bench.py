"""``tiring bench``: agent-steps per second per method beside anchors measured in the same run.

Each workload runs B swarms x N agents for a fixed number of steps after a warm-up launch that
compiles the kernel (compile time is excluded and reported separately). Anchors:
  none, potential, gyro: the vectorised numpy model (``tiring.reference``), same step, same B x N;
  orca: RVO2 through pyrvo stepping the same agents (swarms placed far apart);
  cbc:  the per-agent OSQP stage (``Params(cbc_solver="osqp")``) on fewer swarms, scaled;
  a plug-in method (docs/METHODS.md): potential's workload at the middle of the method's c_r
        range (``plugin_workload``), anchored on potential measured in the same run.
Ratios, not only absolute numbers: the machine is shared and noisy.

``--workload paper`` (``run_paper``): the paper's own workloads, N = 20, r = 0.15, l_r = 1, 1024
swarms, 300 simulated seconds, f64, every method at one c_r (potential 0.286, gyro 0.143, cbc 5.18,
orca 2.68 s), from two starts: SPEC section 5's and a settled ring (``ring_start``). Each workload
runs in a fresh process (``tiring bench --worker SPEC``, ``run_worker``; ``measure`` uses the
public API only, so with ``any_checkout`` the same code also measures another checkout of tiring:
benchmarks/paper_side_by_side.py), once with
every thread and once with one; and with 64 swarms, where a batch is too small for Taichi's
default splitting of the swarm loop. Per run: agent-steps per wall second and per CPU second,
CPU seconds per wall second, and the thread balance (the CPU time of all threads over that of
the busiest, over Taichi's worker threads: how many cores the launches would keep busy on an idle
machine, whatever the load).

``--workload large`` (``run_large``): one swarm of N = 10 000 from the SPEC start, potential, gyro
and orca at the paper's c_r, r = 0.15, l_r = 1, the spatial hash, 300 steps, with every thread
and with one (a fresh process each, the fastest of LARGE_REPEATS runs): a swarm runs on one
thread, so a single swarm uses one core whatever the thread count (benchmarks/README.md, "One
large swarm").
"""
from __future__ import annotations

import importlib.util
import json
import os
import platform
import subprocess
import sys
import time
from typing import Sequence

import numpy as np

WORKLOADS = {
    # name: (Params kwargs, B, N, steps, quick steps)
    "none": (dict(algorithm="none", radius=0.0), 1000, 20, 4000, 800),
    "potential": (dict(algorithm="potential", radius=0.05, sensing=0.5, cautiousness=0.2), 1000, 20, 2000, 400),
    "gyro": (dict(algorithm="gyro", radius=0.05, sensing=0.5, cautiousness=0.2), 1000, 20, 2000, 400),
    "orca": (dict(algorithm="orca", radius=0.05, sensing=1e3, cautiousness=2.0), 1000, 20, 1000, 200),
    "cbc": (dict(algorithm="cbc", radius=0.05, sensing=1e3, cautiousness=1.0), 1000, 20, 1000, 200),
    "potential-N1000": (dict(algorithm="potential", n_agents=1000, radius=0.01, sensing=0.5,
                             cautiousness=0.2), 20, 1000, 400, 100),
}


def plugin_workload(name: str):
    """The anchors workload of a method without one of its own (a plug-in): potential's, with
    the method's c_r in the middle of its range (geometric middle on a log scale), and potential
    as its anchor, measured in the same run."""
    import math

    from . import registry

    m = registry.get(name)
    lo, hi = m.caut_min, m.caut_max
    if not (math.isfinite(lo) and math.isfinite(hi)):
        c = 1.0
    elif m.caut_scale == "log":
        c = math.sqrt(lo * hi)
    else:
        c = 0.5 * (lo + hi)
    kw, B, N, steps, qsteps = WORKLOADS["potential"]
    return dict(kw, algorithm=name, cautiousness=c), B, N, steps, qsteps


def _engine_rate(kw, B, N, steps, arch, precision):
    from .params import Params
    from .engine import simulate

    p = Params(n_agents=N, **{k: v for k, v in kw.items() if k != "n_agents"})
    dt = p.time_step
    t0 = time.perf_counter()
    simulate(p.replace(t_end=dt * 2, window=dt), range(B), arch=arch, precision=precision)
    warm = time.perf_counter() - t0
    p = p.replace(t_end=dt * steps, window=dt * steps / 4)
    res = simulate(p, range(B), arch=arch, precision=precision)
    return B * N * p.n_steps / res.wall_seconds, warm, res


def _numpy_rate(kw, B, N, steps):
    from .params import Params
    from . import reference

    p = Params(n_agents=N, **{k: v for k, v in kw.items() if k != "n_agents"})
    n = max(5, steps // 50)
    t0 = time.perf_counter()
    reference.simulate(p, range(B), n)
    return B * N * n / (time.perf_counter() - t0)


def _pyrvo_rate(kw, B, N, steps):
    """RVO2 (pyrvo) stepping B*N agents: B swarms of N, far apart, same radius/horizon/range."""
    from .params import Params
    import pyrvo
    from .initial import initial_state

    p = Params(n_agents=N, **kw)
    neighbour_dist = min(p.sensing, 20.0)  # all in range within a swarm, swarms 1000 apart
    sim = pyrvo.RVOSimulator(p.time_step, neighbour_dist, N, p.cautiousness, p.cautiousness,
                             p.safety_distance / 2, p.v0)
    for b in range(B):
        pos, vel = initial_state(N, p.radius, 0.5, p.v0, b)
        offset = np.array([1000.0 * (b % 100), 1000.0 * (b // 100)])
        for i in range(N):
            a = sim.add_agent(tuple(pos[i] + offset))
            sim.set_agent_velocity(a, tuple(vel[i]))
            sim.set_agent_pref_velocity(a, tuple(vel[i]))
    n = max(3, steps // 100)
    t0 = time.perf_counter()
    for _ in range(n):
        sim.do_step()
    return B * N * n / (time.perf_counter() - t0)


def _osqp_rate(kw, B, N, steps, precision):
    from .params import Params
    from .engine import simulate

    p = Params(n_agents=N, cbc_solver="osqp", **kw)
    b = max(2, B // 100)
    n = max(20, steps // 20)
    short = p.replace(t_end=p.time_step * 2, window=p.time_step)
    simulate(short, range(b), precision=precision)  # compile the stage's kernels
    # setup of the per-agent OSQP problems is part of each run: take the difference of two lengths
    t0 = time.perf_counter()
    simulate(short, range(b), precision=precision)
    t_short = time.perf_counter() - t0
    p = p.replace(t_end=p.time_step * (n + 2), window=p.time_step)
    t0 = time.perf_counter()
    simulate(p, range(b), precision=precision)
    return b * N * n / max(time.perf_counter() - t0 - t_short, 1e-9)


def _commit():
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              timeout=5, cwd=os.path.dirname(os.path.abspath(__file__))
                              ).stdout.strip() or None
    except Exception:
        return None


def run(arch=None, precision="f32", algorithm=None, quick=False) -> dict:
    """Measure every method (or one); return a JSON-ready report."""
    from . import registry
    from .memory import swarm_bytes
    from . import runtime

    available = list(registry.METHODS)  # every registered method, plug-ins included
    names = [n for n in WORKLOADS if n.split("-")[0] in available]
    plugins = [a for a in available if a not in {n.split("-")[0] for n in WORKLOADS}]
    if algorithm is not None:
        registry.get(algorithm)
        names = [n for n in names if n.split("-")[0] == algorithm]
        plugins = [algorithm] if algorithm not in {n.split("-")[0] for n in WORKLOADS} else []
    workloads = {n: WORKLOADS[n] for n in names}
    if plugins and "potential" not in names:
        names.append("potential")  # the plug-ins' anchor
        workloads["potential"] = WORKLOADS["potential"]
    for a in plugins:
        names.append(a)
        workloads[a] = plugin_workload(a)
    rows = []
    for name in names:
        kw, B, N, steps, qsteps = workloads[name]
        steps = qsteps if quick else steps
        rate, warm, res = _engine_rate(kw, B, N, steps, arch, precision)
        row = {"workload": name, "swarms": B, "agents": N, "steps": steps,
               "agent_steps_per_s": rate, "warmup_s": warm,
               "bytes_per_swarm": swarm_bytes(res.params, precision),
               "neighbours": res.extra.get("neighbour_mode")}
        anchor = None
        try:
            if name in ("none", "potential", "gyro"):
                anchor = ("numpy", _numpy_rate(kw, B, N, steps))
            elif name == "potential-N1000":  # numpy's [S, N, N] pair arrays: 2 swarms are enough
                anchor = ("numpy", _numpy_rate(kw, 2, N, steps))
            elif name == "orca" and importlib.util.find_spec("pyrvo"):
                anchor = ("RVO2 (pyrvo)", _pyrvo_rate(kw, B, N, steps))
            elif name == "cbc":
                anchor = ("OSQP stage", _osqp_rate(kw, B, N, steps, precision))
            elif name in plugins:  # potential's workload, measured above in this run
                anchor = ("potential", next(x["agent_steps_per_s"] for x in rows
                                            if x["workload"] == "potential"))
        except Exception as e:  # an anchor that cannot run is reported, not fatal
            row["anchor_error"] = f"{type(e).__name__}: {e}"
        if anchor:
            row["anchor"], row["anchor_agent_steps_per_s"] = anchor
            row["ratio"] = rate / anchor[1]
        rows.append(row)
    if "orca" in names and "cbc" in names:
        r = {x["workload"]: x["agent_steps_per_s"] for x in rows}
        for x in rows:
            if x["workload"] == "cbc":
                x["vs_orca"] = r["cbc"] / r["orca"]
    return {
        "date": time.strftime("%Y-%m-%d %H:%M"),
        "commit": _commit(),
        "machine": f"{platform.machine()} {platform.processor() or ''} cpus={__import__('os').cpu_count()}".strip(),
        "arch": runtime.actual_arch(),
        "precision": precision,
        "rows": rows,
    }


def format_report(rep: dict) -> str:
    lines = [f"tiring bench  {rep['date']}  commit {rep['commit']}  {rep['machine']}  "
             f"arch={rep['arch']} {rep['precision']}",
             f"{'workload':<18}{'B x N':>11}{'agent-steps/s':>15}{'anchor':>16}{'anchor/s':>12}"
             f"{'ratio':>9}{'bytes/swarm':>13}"]
    for r in rep["rows"]:
        anchor = r.get("anchor", r.get("anchor_error", "-"))[:15]
        a_rate = f"{r['anchor_agent_steps_per_s']:.3g}" if "anchor_agent_steps_per_s" in r else "-"
        ratio = f"{r['ratio']:.1f}x" if "ratio" in r else "-"
        lines.append(f"{r['workload']:<18}{r['swarms']:>5} x{r['agents']:>5}{r['agent_steps_per_s']:>15.3g}"
                     f"{anchor:>16}{a_rate:>12}{ratio:>9}{r['bytes_per_swarm']:>13,}")
        if "vs_orca" in r:
            lines.append(f"{'':<18}cbc / orca = {r['vs_orca']:.2f}")
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------
# the paper's workloads (tiring bench --workload paper)

PAPER_C_R = {"potential": 0.286, "gyro": 0.143, "cbc": 5.18, "orca": 2.68}
PAPER_BASE = dict(n_agents=20, radius=0.15, sensing=1.0)
PAPER_T_END = 300.0  # simulated seconds per workload
PAPER_SWARMS = 1024
SMALL_SWARMS = 64  # a batch under 1024 swarms ran on one thread before make_cpu_multithreading_loop
RING = dict(radius=3.7158, speed=0.1205, jitter=0.01)  # the settled ring (SPEC section 3)
STARTS = ("spec", "ring")


def ring_start(n_swarms: int, n_agents: int, radius: float = RING["radius"],
               speed: float = RING["speed"], jitter: float = RING["jitter"]):
    """A settled ring: agents evenly spaced on a circle of ``radius`` (length units) about the
    origin, angles jittered uniformly by +-``jitter`` rad (seed = swarm index), moving
    counter-clockwise at ``speed`` (length/s). Returns positions, velocities [S, N, 2]."""
    pos = np.empty((n_swarms, n_agents, 2))
    vel = np.empty((n_swarms, n_agents, 2))
    for s in range(n_swarms):
        rng = np.random.default_rng(s)
        theta = 2 * np.pi * np.arange(n_agents) / n_agents + rng.uniform(-jitter, jitter, n_agents)
        c, z = np.cos(theta), np.sin(theta)
        pos[s] = radius * np.stack([c, z], axis=1)
        vel[s] = speed * np.stack([-z, c], axis=1)
    return pos, vel


def paper_spec(method: str, start: str, swarms: int = PAPER_SWARMS, t_end: float = PAPER_T_END,
               window: float | None = None) -> dict:
    """One workload as plain data (what the worker reads): Params fields, swarms, start."""
    window = t_end / 4 if window is None else window
    params = dict(PAPER_BASE, algorithm=method, cautiousness=PAPER_C_R[method], t_end=t_end,
                  window=window)
    return {"method": method, "start": start, "swarms": swarms, "params": params}


def _thread_cpu() -> dict:
    """CPU seconds (user + system) of each thread of this process, by thread id."""
    tick = os.sysconf("SC_CLK_TCK")
    out = {}
    for tid in os.listdir("/proc/self/task"):
        try:
            with open(f"/proc/self/task/{tid}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        out[tid] = (int(fields[11]) + int(fields[12])) / tick
    return out


def measure(spec: dict) -> dict:
    """Run one workload in this process with whichever ``tiring`` is importable; compile and
    allocation are done by a 2-step warm-up of the same batch shape and excluded. With
    ``spec["repeats"]`` (default 1) the workload runs that many times and the fastest run is
    reported (``wall_s_all``: every run's wall time). Public API only (any checkout's tiring)."""
    import tiring

    p = tiring.Params(**spec["params"])
    S = spec["swarms"]
    init = {}
    if spec["start"] == "ring":
        init["initial_positions"], init["initial_velocities"] = ring_start(S, p.n_agents)
    dt = p.time_step
    t0 = time.perf_counter()
    tiring.simulate(p.replace(t_end=2 * dt, window=dt), range(S), precision="f64", **init)
    warm = time.perf_counter() - t0
    runs = [_timed_run(p, S, init) for _ in range(int(spec.get("repeats", 1)))]
    out = min(runs, key=lambda r: r["wall_s"])
    out.update(method=spec["method"], start=spec["start"], warmup_s=warm,
               wall_s_all=[r["wall_s"] for r in runs], tiring=os.path.dirname(tiring.__file__))
    return out


def _timed_run(p, S: int, init: dict) -> dict:
    """One timed ``simulate`` of S swarms: rates, CPU seconds, thread balance."""
    import resource

    import tiring

    N = p.n_agents
    linux = os.path.isdir("/proc/self/task")
    th0 = _thread_cpu() if linux else {}
    r0 = resource.getrusage(resource.RUSAGE_SELF)
    t0 = time.perf_counter()
    res = tiring.simulate(p, range(S), precision="f64", **init)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_SELF)
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    out = {"swarms": S, "threads": os.environ.get("TIRING_CPU_THREADS") or str(os.cpu_count()),
           "agent_steps": S * N * p.n_steps, "wall_s": wall, "cpu_s": cpu,
           "agent_steps_per_s": S * N * p.n_steps / wall,
           "agent_steps_per_cpu_s": S * N * p.n_steps / max(cpu, 1e-9),
           "cpu_per_wall": cpu / wall,
           "lam_mean": float(np.mean(res.lam)), "collisions": int(np.sum(res.collisions))}
    if linux:  # Taichi's worker threads (the main thread launches and waits)
        th1 = _thread_cpu()
        main = str(os.getpid())
        used = sorted((th1[t] - th0.get(t, 0.0) for t in th1 if t != main), reverse=True)
        out["main_thread_cpu_s"] = th1.get(main, 0.0) - th0.get(main, 0.0)
        out["thread_balance"] = sum(used) / used[0] if used and used[0] > 0 else None
        out["busiest_thread_cpu_s"] = used[0] if used else None
    return out


ANY_CHECKOUT_WORKER = (  # python -c: load a bench.py by path (no package) and run its measure
    "import importlib.util as u, json, sys; s = u.spec_from_file_location('tiring_bench', sys.argv[1]); "
    "m = u.module_from_spec(s); s.loader.exec_module(m); print(json.dumps(m.measure(json.loads(sys.argv[2]))))")


def run_worker(spec: dict, env: dict | None = None, python: str | None = None,
               threads: int | None = None, *, prefix: Sequence[str] = (), any_checkout: bool = False) -> dict:
    """``measure(spec)`` in a fresh process (``tiring bench --worker SPEC``): ``env`` replaces
    variables, ``threads`` sets TIRING_CPU_THREADS, ``prefix`` wraps the command (taskset...).
    ``any_checkout``: run this file's ``measure`` with the tiring that ``env``'s PYTHONPATH picks
    (another checkout, even one without this option: benchmarks/paper_side_by_side.py)."""
    e = dict(os.environ)
    e.update(env or {})
    if threads is not None:
        e["TIRING_CPU_THREADS"] = str(threads)
    else:
        e.pop("TIRING_CPU_THREADS", None)
    if any_checkout:  # this file's ``measure`` run with whichever tiring PYTHONPATH names
        # -P: ``python -c`` would put the working directory first on sys.path, ahead of
        # PYTHONPATH, so a run from inside a checkout imported that checkout's tiring on both sides
        worker = ["-P", "-c", ANY_CHECKOUT_WORKER, os.path.abspath(__file__)]
    else:
        worker = ["-m", "tiring.cli", "bench", "--worker"]
    cmd = list(prefix) + [python or sys.executable, *worker, json.dumps(spec)]
    proc = subprocess.run(cmd, env=e, capture_output=True, text=True)
    lines = [x for x in proc.stdout.splitlines() if x.startswith("{")]
    if proc.returncode != 0 or not lines:
        raise RuntimeError(f"bench worker failed ({proc.returncode}): {proc.stderr.strip()[-2000:]}")
    return json.loads(lines[-1])


def run_paper(quick: bool = False, algorithm: str | None = None, threads: int | None = None) -> dict:
    """Every method x start at 1024 swarms (all threads, then 1 thread) and at 64 swarms (all
    threads). ``quick``: 30 simulated seconds instead of 300."""
    from . import registry
    methods = list(PAPER_C_R)
    if algorithm is not None:
        registry.get(algorithm)
        methods = [m for m in methods if m == algorithm]
    t_end = PAPER_T_END / 10 if quick else PAPER_T_END
    rows = []
    for method in methods:
        for start in STARTS:
            big = paper_spec(method, start, PAPER_SWARMS, t_end)
            row = {"method": method, "start": start,
                   "all": run_worker(big, threads=threads),
                   "one": run_worker(big, threads=1),
                   "small": run_worker(paper_spec(method, start, SMALL_SWARMS, t_end),
                                       threads=threads)}
            n = int(row["all"]["threads"])
            row["parallel_efficiency"] = (row["all"]["agent_steps_per_s"]
                                          / (n * row["one"]["agent_steps_per_s"]))
            # per CPU second, all threads against one: the cost of running in parallel, which a
            # loaded machine does not distort as it does wall time
            row["cpu_efficiency"] = (row["all"]["agent_steps_per_cpu_s"]
                                     / row["one"]["agent_steps_per_cpu_s"])
            rows.append(row)
    return {"date": time.strftime("%Y-%m-%d %H:%M"), "commit": _commit(),
            "machine": f"{platform.machine()} cpus={os.cpu_count()}",
            "load_average": os.getloadavg() if hasattr(os, "getloadavg") else None,
            "t_end": t_end, "rows": rows}


def format_paper(rep: dict) -> str:
    la = rep.get("load_average")
    lines = [f"tiring bench --workload paper  {rep['date']}  commit {rep['commit']}  {rep['machine']}"
             f"  f64  {rep['t_end']:g} s simulated" + (f"  load {la[0]:.1f}" if la else ""),
             f"{'method':<10}{'start':<6}{'threads':>8}{'agent-steps/s':>15}{'1 thread':>10}"
             f"{'par.eff':>8}{'cpu.eff':>8}{'CPU-s/s':>8}{'balance':>8}   {SMALL_SWARMS} swarms:"
             f"{'steps/s':>9}{'CPU-s/s':>8}{'balance':>8}"]
    for r in rep["rows"]:
        a, o, s = r["all"], r["one"], r["small"]
        lines.append(
            f"{r['method']:<10}{r['start']:<6}{a['threads']:>8}{a['agent_steps_per_s']:>15.3g}"
            f"{o['agent_steps_per_s']:>10.3g}{r['parallel_efficiency']:>8.2f}"
            f"{r.get('cpu_efficiency', float('nan')):>8.2f}{a['cpu_per_wall']:>8.2f}"
            f"{a.get('thread_balance') or float('nan'):>8.2f}   {'':>10}{s['agent_steps_per_s']:>9.3g}"
            f"{s['cpu_per_wall']:>8.2f}{s.get('thread_balance') or float('nan'):>8.2f}")
    lines.append("par.eff: wall rate, all threads / (threads x 1 thread); cpu.eff: the same per CPU "
                 "second; balance: CPU time of all threads / the busiest thread's (cores a launch "
                 "keeps busy on an idle machine); CPU-s/s: as measured, under the machine's load")
    return "\n".join(lines)


# one large swarm (tiring bench --workload large): every thread against one

LARGE_METHODS = ("potential", "gyro", "orca")
LARGE_BASE = dict(n_agents=10000, radius=0.15, sensing=1.0, neighbours="hash")
LARGE_STEPS = 300
LARGE_REPEATS = 5  # runs per measurement, the fastest reported (a shared machine is noisy)


def large_spec(method: str, steps: int = LARGE_STEPS, n_agents: int = LARGE_BASE["n_agents"],
               swarms: int = 1, repeats: int = LARGE_REPEATS) -> dict:
    """One swarm (or ``swarms``) of ``n_agents`` from the SPEC start for ``steps`` steps, the
    paper's c_r, r = 0.15, l_r = 1, the spatial hash, the fastest of ``repeats`` runs (what the
    worker reads)."""
    from .params import Params
    params = dict(LARGE_BASE, n_agents=n_agents, algorithm=method,
                  cautiousness=PAPER_C_R[method])
    dt = Params(**params).time_step
    params.update(t_end=steps * dt, window=steps * dt / 4)
    return {"method": method, "start": "spec", "swarms": swarms, "params": params,
            "repeats": repeats}


def run_large(quick: bool = False, algorithm: str | None = None) -> dict:
    """Per method, one N = 10 000 swarm with every thread and with one (a fresh process each).
    ``quick``: 60 steps instead of 300."""
    from . import registry
    methods = list(LARGE_METHODS)
    if algorithm is not None:
        registry.get(algorithm)
        methods = [m for m in methods if m == algorithm]
    steps = LARGE_STEPS // 5 if quick else LARGE_STEPS
    rows = []
    for method in methods:
        spec = large_spec(method, steps)
        row = {"method": method, "all": run_worker(spec), "one": run_worker(spec, threads=1)}
        row["speedup"] = row["all"]["agent_steps_per_s"] / row["one"]["agent_steps_per_s"]
        row["identical"] = len({(row[k]["lam_mean"], row[k]["collisions"])
                                for k in ("all", "one")}) == 1
        rows.append(row)
    return {"date": time.strftime("%Y-%m-%d %H:%M"), "commit": _commit(),
            "machine": f"{platform.machine()} cpus={os.cpu_count()}",
            "load_average": os.getloadavg() if hasattr(os, "getloadavg") else None,
            "agents": LARGE_BASE["n_agents"], "steps": steps, "repeats": LARGE_REPEATS,
            "rows": rows}


def format_large(rep: dict) -> str:
    la = rep.get("load_average")
    lines = [f"tiring bench --workload large  {rep['date']}  commit {rep['commit']}  "
             f"{rep['machine']}  f64  1 swarm x {rep['agents']} agents, {rep['steps']} steps, "
             f"fastest of {rep['repeats']}" + (f"  load {la[0]:.1f}" if la else ""),
             f"{'method':<10}{'threads':>8}{'agent-steps/s':>15}{'per CPU-s':>11}{'CPU-s/s':>8}"]
    for r in rep["rows"]:
        for key in ("all", "one"):
            x = r[key]
            lines.append(f"{r['method']:<10}{x['threads']:>8}{x['agent_steps_per_s']:>15.3g}"
                         f"{x['agent_steps_per_cpu_s']:>11.3g}{x['cpu_per_wall']:>8.2f}")
        lines.append(f"{'':<10}every thread / one: {r['speedup']:.2f}x; same results: "
                     f"{r['identical']}")
    lines.append("one swarm runs on one thread (a swarm's step is serial); CPU-s/s: as measured, "
                 "under the machine's load")
    return "\n".join(lines)


def run_workload(workload: str, arch=None, precision="f32", algorithm=None, quick=False):
    """(report, text) of ``tiring bench --workload``: 'anchors' (``run``), 'paper' (``run_paper``)
    or 'large' (``run_large``); the last two run f64 on CPU: the arch and precision options do
    not apply."""
    from .errors import ConfigError

    if workload == "anchors":
        rep = run(arch=arch, precision=precision, algorithm=algorithm, quick=quick)
        return rep, format_report(rep)
    if workload == "paper":
        rep = run_paper(quick=quick, algorithm=algorithm)
        return rep, format_paper(rep)
    if workload == "large":
        rep = run_large(quick=quick, algorithm=algorithm)
        return rep, format_large(rep)
    raise ConfigError(f"workload: {workload!r} is not one of anchors, paper, large")
