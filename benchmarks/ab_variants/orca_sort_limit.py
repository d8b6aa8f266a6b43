"""ab_step variant (ORCA): every agent with up to T neighbours (environment variable T, default 8 =
the engine since ff58e49) makes its lines from the pair pass's half-planes and insertion-sorts
them (orca.sorted_lines); more take the seeded sort and the half-planes by list slot.

    T=16 TIRING_CPU_THREADS=1 python benchmarks/ab_step.py --method orca \
        --variant benchmarks/ab_variants/orca_sort_limit.py --swarms 64 --settle 1000 --steps 1000 \
        --set n_agents=40 --set cautiousness=1.35
"""
import os
import sys

import taichi as ti

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import orca_listed  # noqa: E402
from tiring.kernels.avoid import orca  # noqa: E402
from tiring.kernels.avoid.orca import insert_line, sort_neighbours  # noqa: E402
from tiring.kernels.halfplane import make_line  # noqa: E402

T = int(os.environ.get("T", "8"))


@ti.func
def agent_lines(state: ti.template(), s, i, count, agent):
    if count <= T:
        # orca.sorted_lines with the pair pass's half-planes, for up to T neighbours
        p = agent.position
        for k in range(count):
            j = state.nbr[s, i, k]
            dp = p - state.pos[s, j]
            e = state.orca_pair[s, i, k]
            insert_line(state, s, k, dp.dot(dp), j, make_line(agent.velocity + 0.5 * e.xy, e.zw))
        state.orca_count[s, i] = 0
    else:
        sort_neighbours(state, s, i, count)
        for k in range(count):
            state.orca_mark[s, state.nbr[s, i, k]] = k
        for k in range(count):
            e = state.orca_pair[s, i, state.orca_mark[s, state.orca_order[s, i, k]]]
            state.lines[s, k] = make_line(agent.velocity + 0.5 * e.xy, e.zw)
        for k in range(count):
            state.orca_mark[s, state.nbr[s, i, k]] = 0


inputs = orca_listed.make(orca.orca_u, agent_lines)
