"""ab_step variant (ORCA, sizes only: not exact): the engine's listed path with linear program 3
left out (linear program 2's partial result kept where it fails): what LP 3 costs.

    TIRING_CPU_THREADS=1 python benchmarks/ab_step.py --method orca \
        --variant benchmarks/ab_variants/orca_no_lp3.py --swarms 64 --settle 6000 --steps 1500
"""
import os
import sys

import taichi as ti

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import orca_listed  # noqa: E402
from tiring.kernels.avoid import orca  # noqa: E402
from tiring.kernels.halfplane import linear_program2  # noqa: E402


@ti.func
def solve(state: ti.template(), s, count, agent, pref_velocity, max_speed):
    new_velocity, _ = linear_program2(state.lines, s, count, max_speed, pref_velocity, False)
    return (new_velocity - agent.velocity) * agent.inv_time_step


orca_listed.solve = solve  # read when the kernel compiles
inputs = orca_listed.make(orca.orca_u, orca_listed.engine_lines)
