"""The engine's ORCA inputs with the pair pass's lists (tiring.kernels.avoid.orca.listed_inputs),
with its pieces replaceable: what the ORCA variants of this folder build theirs from.

make(orca_u, agent_lines, pairs=True, lines=True, programs=True) -> inputs(state, s), a ti.func:
  orca_u(state, s, i, j, agent) -> vec4, each pair's half-plane (orca.orca_u's contract);
  agent_lines(state, s, i, count, agent) fills state.lines[s, :count] in RVO2's order;
  pairs, lines, programs False leave out the pair loop, the lines, the linear programs (u = u*,
  for sizes only: not exact).
"""
import taichi as ti

from tiring.kernels.avoid import orca
from tiring.kernels.avoid.orca import Agent, solve
from tiring.kernels.common import clip, safety_distance
from tiring.kernels.halfplane import check_capacity
from tiring.kernels.pairs import close_pair


def make(orca_u, agent_lines, pairs=True, lines=True, programs=True):
    @ti.func
    def inputs(state: ti.template(), s):
        check_capacity(state.lines, state.K)
        check_capacity(state.proj_lines, state.K)
        dt = state.dt[s]
        max_speed = state.v0[s]
        a_max = state.a_max[s]
        combined_radius = safety_distance(state, s)
        inv_time_horizon = 1.0 / state.caut[s]
        inv_time_step = 1.0 / dt
        if ti.static(pairs):
            for m in range(state.close_count[s]):
                i, j, ci, cj = close_pair(state, s, m)
                agent = Agent(position=state.pos[s, i], velocity=state.vel[s, i],
                              combined_radius=combined_radius, inv_time_horizon=inv_time_horizon,
                              inv_time_step=inv_time_step)
                e = orca_u(state, s, i, j, agent)
                state.orca_pair[s, i, ci] = e
                state.orca_pair[s, j, cj] = -e
        for i in range(state.N):
            count = state.nbr_count[s, i]
            velocity = state.vel[s, i]
            agent = Agent(position=state.pos[s, i], velocity=velocity,
                          combined_radius=combined_radius, inv_time_horizon=inv_time_horizon,
                          inv_time_step=inv_time_step)
            if ti.static(lines):
                agent_lines(state, s, i, count, agent)
            if ti.static(programs):
                pref_velocity = velocity + dt * state.ustar[s, i]
                state.u[s, i] = clip(solve(state, s, count, agent, pref_velocity, max_speed), a_max)
            else:
                state.u[s, i] = clip(state.ustar[s, i] + 0.0 * state.lines[s, 0][0], a_max)

    return inputs


@ti.func
def engine_lines(state: ti.template(), s, i, count, agent):
    """The engine's agent_lines with the pair pass's half-planes."""
    orca.agent_lines(state, s, i, count, agent, True)
