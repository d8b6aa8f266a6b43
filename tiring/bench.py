"""``tiring bench``: agent-steps per second per method beside anchors measured in the same run.

Each workload runs B swarms x N agents for a fixed number of steps after a warm-up launch that
compiles the kernel (compile time is excluded and reported separately). Anchors:
  none, potential, gyro: the vectorised numpy model (``tiring.reference``), same step, same B x N;
  orca: RVO2 through pyrvo stepping the same agents (swarms placed far apart);
  cbc:  the per-agent OSQP stage (``Params(cbc_solver="osqp")``) on fewer swarms, scaled.
Ratios, not only absolute numbers: the machine is shared and noisy.
"""
from __future__ import annotations

import importlib.util
import platform
import subprocess
import time

import numpy as np

from . import registry
from .params import Params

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


def _engine_rate(kw, B, N, steps, arch, precision):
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
    from . import reference

    p = Params(n_agents=N, **{k: v for k, v in kw.items() if k != "n_agents"})
    n = max(5, steps // 50)
    t0 = time.perf_counter()
    reference.simulate(p, range(B), n)
    return B * N * n / (time.perf_counter() - t0)


def _pyrvo_rate(kw, B, N, steps):
    """RVO2 (pyrvo) stepping B*N agents: B swarms of N, far apart, same radius/horizon/range."""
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


def _bytes_per_swarm(N, H=168, K=None, precision="f64"):
    """Field memory of one swarm in the engine's state (history dominates)."""
    f = 8 if precision == "f64" else 4
    K = N - 1 if K is None else K
    vec = 2 * f
    return N * (4 * vec + H * vec + 4 * K + 8) + (K + 4) * 4 * f + 200


def _commit():
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              timeout=5).stdout.strip() or None
    except Exception:
        return None


def run(arch=None, precision="f32", algorithm=None, quick=False) -> dict:
    """Measure every available method (or one); return a JSON-ready report."""
    from . import runtime

    available = registry.available()
    names = [n for n in WORKLOADS if n.split("-")[0] in available]
    if algorithm is not None:
        registry.get(algorithm)
        names = [n for n in names if n.split("-")[0] == algorithm]
    rows = []
    for name in names:
        kw, B, N, steps, qsteps = WORKLOADS[name]
        steps = qsteps if quick else steps
        rate, warm, res = _engine_rate(kw, B, N, steps, arch, precision)
        row = {"workload": name, "swarms": B, "agents": N, "steps": steps,
               "agent_steps_per_s": rate, "warmup_s": warm,
               "bytes_per_swarm": _bytes_per_swarm(N, precision=precision),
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
