"""ab_step variant (ORCA, sizes only: not exact): V=full is the engine's listed path; V=nolp makes
the lines and skips the linear programs (u = u*); V=nolines skips the lines too; V=nopair also
skips the pair pass's half-planes.

    V=nolp TIRING_CPU_THREADS=1 python benchmarks/ab_step.py --method orca \
        --variant benchmarks/ab_variants/orca_sizes.py --swarms 64 --settle 1000 --steps 1000 \
        --set n_agents=40 --set cautiousness=1.35
"""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import orca_listed  # noqa: E402
from tiring.kernels.avoid import orca  # noqa: E402

V = os.environ.get("V", "nolp")
inputs = orca_listed.make(orca.orca_u, orca_listed.engine_lines, pairs=V != "nopair",
                          lines=V in ("full", "nolp"), programs=V == "full")
