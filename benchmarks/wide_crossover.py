"""Where the wide path starts to pay: one swarm of N agents (tiring.bench.large_spec: SPEC start,
r = 0.15, l_r = 1, the spatial hash) on the default path and on the wide path, each path's fastest
of several runs, the runs interleaved in one process per N and method.

    python benchmarks/wide_crossover.py [--agents 500 1000 2000 5000 10000] [--threads 2]

The wide path (tiring.kernels.wide) launches once per step with its phases as parallel loops, so
it pays once a step's work outweighs the launches (tens of microseconds) and the serial phases;
tiring.stage.WIDE_MIN_N is where "auto" starts to take it.
"""
import argparse
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

from tiring import bench  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--agents", type=int, nargs="+", default=[500, 1000, 2000, 5000, 10000])
    ap.add_argument("--methods", nargs="+", default=["potential", "orca"])
    ap.add_argument("--threads", type=int, default=None, help="default: every core")
    ap.add_argument("--agent-steps", type=float, default=2e6, help="per run")
    ap.add_argument("--repeats", type=int, default=bench.LARGE_REPEATS)
    a = ap.parse_args()
    print(f"# one swarm, threads {a.threads or os.cpu_count()}, fastest of {a.repeats}; "
          f"load {os.getloadavg()[0]:.1f}")
    print(f"{'method':<10}{'N':>7}{'steps':>7}{'default/s':>12}{'wide/s':>12}{'wide/default':>14}")
    for method in a.methods:
        for n in a.agents:
            steps = max(50, int(a.agent_steps / n))
            spec = dict(bench.large_spec(method, steps, n_agents=n, repeats=a.repeats),
                        paths=list(bench.PATHS))
            r = bench.run_worker(spec, threads=a.threads)["paths"]
            d, w = r["default"]["agent_steps_per_s"], r["wide"]["agent_steps_per_s"]
            print(f"{method:<10}{n:>7}{steps:>7}{d:>12.3g}{w:>12.3g}{w / d:>14.2f}", flush=True)


if __name__ == "__main__":
    main()
