"""ab_step variant (ORCA): the engine before ff58e49, where an agent with more than SMALL_SORT
neighbours computed every neighbour's half-plane again (orca_line) after the seeded sort instead
of taking the pair pass's by list slot. A = the engine, B = this: A/B above 1 is the change's gain.

    TIRING_CPU_THREADS=1 python benchmarks/ab_step.py --method orca \
        --variant benchmarks/ab_variants/orca_recompute.py --swarms 64 --settle 1000 --steps 1000 \
        --set n_agents=40 --set cautiousness=1.35
"""
import os
import sys

import taichi as ti

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import orca_listed  # noqa: E402
from tiring.kernels.avoid import orca  # noqa: E402
from tiring.kernels.avoid.orca import SMALL_SORT, orca_line, sort_neighbours, sorted_lines  # noqa: E402
from tiring.kernels.halfplane import store_line  # noqa: E402


@ti.func
def agent_lines(state: ti.template(), s, i, count, agent):
    if count <= SMALL_SORT:
        sorted_lines(state, s, i, count, agent, True)
    else:
        sort_neighbours(state, s, i, count)
        for k in range(count):
            point, direction = orca_line(state, s, i, state.orca_order[s, i, k], agent)
            store_line(state.lines, s, k, point, direction)


inputs = orca_listed.make(orca.orca_u, agent_lines)
