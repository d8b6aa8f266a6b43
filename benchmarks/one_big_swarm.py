"""One big swarm: the split step (every thread) against the one-thread-per-swarm kernel.

    python benchmarks/one_big_swarm.py [--agents 5000,10000] [--methods potential,gyro]
        [--steps 300] [--rounds 3]

Per N and method, ``tiring.bench.large_spec``'s workload (one swarm from the SPEC start, the
paper's c_r, r = 0.15, l_r = 1, the spatial hash, f64) in this process, run with
TIRING_SPLIT_STEP=off (the engine's kernel: one thread works, whatever the thread count) and
auto (the split step over every thread, ``tiring.stage.split_path``), alternating ``--rounds``
times after a warm-up of each (compiles excluded), the fastest run of each reported; ``--paths
off,on,auto`` adds the split step without its fallback. Prints agent-steps per wall and per CPU
second, CPU seconds per wall second, each path's ratio of wall rates to the first's (of the
fastest runs and of the median runs), every run's wall time (this VM has a slow mode in which
the split step's runs take 1.3-1.5x longer for a while) and whether they gave identical results
(every metric, bit for bit). Runs of a few hundred steps understate the split step: a run's
setup (about 15 ms at N = 5 000) is a larger part of them, and the SPEC start's first steps have
fewer neighbours per agent than later ones.
The CPU, the thread count and the load average are printed: on a shared machine the wall
figures are what the load left. A method the split step does not serve (ORCA, CBC) runs the
engine's kernel both times.
"""

import argparse
import os
import resource
import subprocess
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import tiring  # noqa: E402
from tiring import bench, runtime  # noqa: E402


def cpu_name():
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True).stdout
        return next(l.split(":", 1)[1].strip() for l in out.splitlines() if l.startswith("Model name"))
    except (OSError, StopIteration):
        return "unknown"


def cpu_seconds():
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def timed(p, setting):
    """One run of ``p`` with TIRING_SPLIT_STEP=setting: (wall s, CPU s, metrics)."""
    os.environ["TIRING_SPLIT_STEP"] = setting
    w0, c0 = time.perf_counter(), cpu_seconds()
    res = tiring.simulate(p, [0], precision="f64")
    wall, cpu = time.perf_counter() - w0, cpu_seconds() - c0
    metrics = {k: np.asarray(getattr(res, k)) for k in ("lam", "collisions", "min_distance",
                                                          "ring_radius", "speed")}
    return wall, cpu, metrics


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--agents", default="5000,10000")
    ap.add_argument("--methods", default="potential,gyro")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--paths", default="off,auto",
                    help="TIRING_SPLIT_STEP values to compare, the first the reference "
                         "(on: the split step always, no fallback)")
    a = ap.parse_args()
    runtime.ensure("cpu", "f64")
    print(f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}  CPU {cpu_name()!r}, "
          f"{runtime.cpu_thread_count()} threads, {a.steps} steps, fastest of {a.rounds}, "
          f"paths alternating in one process")
    print(f"{'N':>6} {'method':<10}{'path':>7}{'agent-steps/s':>15}{'per CPU-s':>11}"
          f"{'CPU-s/s':>8}{'load':>6}")
    for n in (int(x) for x in a.agents.split(",")):
        for method in a.methods.split(","):
            p = tiring.Params(**bench.large_spec(method, a.steps, n_agents=n)["params"])
            paths = a.paths.split(",")
            for setting in paths:  # warm-up: compile and allocate
                os.environ["TIRING_SPLIT_STEP"] = setting
                tiring.simulate(p.replace(t_end=2 * p.time_step, window=p.time_step), [0],
                                precision="f64")
            best, metrics, walls = {}, {}, {setting: [] for setting in paths}
            for r in range(a.rounds):
                for setting in (paths if r % 2 == 0 else paths[::-1]):
                    wall, cpu, m = timed(p, setting)
                    metrics[setting] = m
                    walls[setting].append(wall)
                    if setting not in best or wall < best[setting][0]:
                        best[setting] = (wall, cpu, os.getloadavg()[0])
            steps = n * p.n_steps
            for setting in paths:
                wall, cpu, load = best[setting]
                print(f"{n:>6} {method:<10}{setting:>7}{steps / wall:>15.3g}{steps / cpu:>11.3g}"
                      f"{cpu / wall:>8.2f}{load:>6.1f}")
            ref = paths[0]
            for setting in paths:
                print(f"{'':>6} {method:<10}{setting} walls: " + " ".join(f"{w:.3f}" for w in walls[setting]))
            for setting in paths[1:]:
                same = all(np.array_equal(metrics[ref][k], metrics[setting][k], equal_nan=True)
                           for k in metrics[ref])
                print(f"{'':>6} {method:<10}{setting} / {ref}: {best[ref][0] / best[setting][0]:.2f}x "
                      f"wall (fastest), {np.median(walls[ref]) / np.median(walls[setting]):.2f}x "
                      f"(median); identical results: {same}")


if __name__ == "__main__":
    main()
