"""A plug-in against the built-in it copies: agent-steps per second side by side in one process.

    python benchmarks/plugin_speed.py [--swarms 1024] [--t-end 300] [--repeats 7] [--precision f64]

``benchmarks/plugin/potential_copy.py`` is tiring's ``potential`` registered from a file outside
the package (``tiring.load_plugin``). Both run the paper's workload (N = 20, r = 0.15, l_r = 1,
c_r = 0.286, the SPEC 5 start) on the same seeds, after one warm-up each (kernel compiles
excluded), interleaved: built-in, copy, built-in, copy, ... so that a change in the machine's
load hits both alike. Per method the fastest and the median rate are reported, per wall second
and per CPU second of this process (``time.process_time``: on a loaded machine the time spent
waiting for a core is not counted), the ratio copy / built-in of each, and the median of the
paired ratios (each copy run against the built-in run next to it); the results of the two must
be identical bit for bit (checked).
Issue #20 asks for the copy within 5% of the built-in.
"""
import argparse
import os
import platform
import statistics
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

import numpy as np  # noqa: E402

import tiring  # noqa: E402


def cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--swarms", type=int, default=1024)
    ap.add_argument("--t-end", type=float, default=300.0)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--precision", default="f64")
    a = ap.parse_args()
    tiring.load_plugin(os.path.join(HERE, "plugin", "potential_copy.py"))
    base = dict(n_agents=20, radius=0.15, sensing=1.0, cautiousness=0.286, t_end=a.t_end,
                window=a.t_end / 4)
    methods = ("potential", "potential_copy")
    params = {m: tiring.Params(algorithm=m, **base) for m in methods}
    seeds = range(a.swarms)
    for m in methods:  # warm-up: compile both kernels
        tiring.simulate(params[m].replace(t_end=params[m].time_step * 4, window=0.0), seeds,
                        precision=a.precision)
    rates = {m: [] for m in methods}
    cpu_rates = {m: [] for m in methods}
    results = {}
    load0 = os.getloadavg()[0]
    for rep in range(a.repeats):
        for m in (methods if rep % 2 == 0 else methods[::-1]):
            t0, c0 = time.perf_counter(), time.process_time()
            res = tiring.simulate(params[m], seeds, precision=a.precision)
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
            rates[m].append(a.swarms * 20 * params[m].n_steps / wall)
            cpu_rates[m].append(a.swarms * 20 * params[m].n_steps / cpu)
            results[m] = res
            print(f"# repeat {rep} {m:<15} {rates[m][-1]:.4g} agent-steps/s", file=sys.stderr,
                  flush=True)
    same = all(np.array_equal(getattr(results["potential"], k), getattr(results["potential_copy"], k),
                              equal_nan=True) for k in ("lam", "fatness", "tangentness", "collisions",
                                                        "min_distance", "ring_radius", "speed"))
    print(f"# {cpu_name()}, {os.cpu_count()} CPUs, load {load0:.1f} -> {os.getloadavg()[0]:.1f}; "
          f"{a.swarms} swarms x 20 agents x {params['potential'].n_steps} steps, {a.precision}, "
          f"{a.repeats} interleaved repeats")
    print(f"{'method':<16}{'wall fastest':>14}{'wall median':>14}{'CPU fastest':>14}{'CPU median':>14}"
          "   (agent-steps/s)")
    for m in methods:
        print(f"{m:<16}{max(rates[m]):>14.4g}{statistics.median(rates[m]):>14.4g}"
              f"{max(cpu_rates[m]):>14.4g}{statistics.median(cpu_rates[m]):>14.4g}")
    for name, r in (("wall", rates), ("CPU", cpu_rates)):
        fast = max(r["potential_copy"]) / max(r["potential"])
        med = statistics.median(r["potential_copy"]) / statistics.median(r["potential"])
        paired = statistics.median(c / b for c, b in zip(r["potential_copy"], r["potential"]))
        print(f"copy / built-in per {name} second: fastest {fast:.3f}, median {med:.3f}, "
              f"median of paired ratios {paired:.3f}")
    print(f"results identical: {same}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
