"""ab_step variant (CBC, sizes only: not exact): V=nocheck runs linear program 2 without the
self-checks (no flags, no certificates); V=nolp stores the lines and skips the programs.

    V=nocheck TIRING_CPU_THREADS=1 python benchmarks/ab_step.py --method cbc \
        --variant benchmarks/ab_variants/cbc_sizes.py --swarms 64 --settle 1000 --steps 1000 \
        --set n_agents=40 --set cautiousness=1.65
"""
import os
import sys

import taichi as ti

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import cbc_loop  # noqa: E402

V = os.environ.get("V", "nocheck")


@ti.func
def finish(sw: ti.template(), s, i, program, brake):
    out = program.u
    if brake:
        out = -sw.vel[s, i]
    return out


inputs = cbc_loop.make(finish, lp=V != "nolp")
