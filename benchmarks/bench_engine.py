"""Issue 2 benchmark: agent-steps/s of none, potential and gyro at B = 1000 x N = 20 beside the
vectorised numpy model (tiring.reference) measured in the same run.

Run:  python benchmarks/bench_engine.py [--precision f32|f64] [--quick]
Prints the table and the JSON report; benchmarks/README.md records the figures.
"""
import argparse
import json

from tiring import bench

ap = argparse.ArgumentParser()
ap.add_argument("--precision", default="f32")
ap.add_argument("--quick", action="store_true")
a = ap.parse_args()
rows = []
for name in ("none", "potential", "gyro"):
    rep = bench.run(precision=a.precision, algorithm=name, quick=a.quick)
    rows += [r for r in rep["rows"] if r["workload"] == name]
rep["rows"] = rows
print(bench.format_report(rep))
print(json.dumps(rep))
