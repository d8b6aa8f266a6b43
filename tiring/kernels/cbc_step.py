"""CBC's kernels: a run that holds a swarm for the host's OSQP answers, and the solve alone.

``make_run_kernel`` builds ``advance``: every swarm steps as in ``tiring.kernels.step``, with
CBC's in-kernel QP (``tiring.kernels.avoid.cbc``) as its avoidance. When an agent's answer fails
its check (``state.cbc_flag[s, i] == FLAG_OSQP``; with ``force`` every agent, the cbc_solver =
"osqp" runs), its swarm holds before moving and exports its state; the host answers the flagged
agents with OSQP and the next launch resumes the swarm with those inputs (``tiring.cbc_stage``).
``make_solve_kernel`` builds ``solve_only``: F of every agent from a loaded state, for control
calls.
"""

import taichi as ti

from .common import clip, vec2
from .avoid import cbc
from . import neighbours, step


# the host buffers of a run (``tiring.cbc_stage._Exchange``), by column:
# swarm_io [S, 5] i32: resume (the host answered the held swarm), hold (it holds), the brakes and
#     the fallbacks the host's answers add, the swarm's step after the launch;
# agent_f [S, N, 8] f64: the host's input u (2), then the exported state pos, vel, u* (6);
# agent_i [S, N, K + 3] i32: take (1: use the host's u), the agent's flag, its neighbour count,
#     then its neighbours
RESUME, HOLD, ADD_BRAKES, ADD_FALLBACKS, STEP = 0, 1, 2, 3, 4
U_IN, STATE = 0, 2
TAKE, FLAG, COUNT = 0, 1, 2


@ti.func
def resume_held(state: ti.template(), s, swarm_io: ti.template(), agent_f: ti.template(),
                agent_i: ti.template()):
    """Swarm s takes the host's inputs u for the agents with take, adds the host's brakes and
    fallbacks and is no longer held."""
    for i in range(state.N):
        if agent_i[s, i, TAKE] != 0:
            state.u[s, i] = vec2(agent_f[s, i, U_IN], agent_f[s, i, U_IN + 1])
    state.brakes[s] += swarm_io[s, ADD_BRAKES]
    state.fallbacks[s] += swarm_io[s, ADD_FALLBACKS]
    state.cbc_hold[s] = 0


@ti.func
def inputs(state: ti.template(), s, force: ti.template()):
    """Every agent's clipped input in state.u and its flag in state.cbc_flag; returns 1 when an agent
    is left to the host's OSQP (every agent with ``force``), else 0."""
    held = 0
    if ti.static(not force):
        cbc.pair_constraints(state, s)
    for i in range(state.N):
        if ti.static(force):
            state.cbc_flag[s, i] = cbc.FLAG_OSQP
            held = 1
        else:
            state.u[s, i] = clip(cbc.avoid_paired(state, s, i, state.ustar[s, i]), state.a_max[s])
            if state.cbc_flag[s, i] == cbc.FLAG_OSQP:
                held = 1
    return held


@ti.func
def export_held(state: ti.template(), s, agent_f: ti.template(), agent_i: ti.template()):
    """For the host: (pos, vel, u*) as float64, the flag, the neighbour count and the neighbours
    of every agent of the held swarm s."""
    for i in range(state.N):
        for c in ti.static(range(2)):
            agent_f[s, i, STATE + c] = ti.cast(state.pos[s, i][c], ti.f64)
            agent_f[s, i, STATE + 2 + c] = ti.cast(state.vel[s, i][c], ti.f64)
            agent_f[s, i, STATE + 4 + c] = ti.cast(state.ustar[s, i][c], ti.f64)
        agent_i[s, i, FLAG] = state.cbc_flag[s, i]
        count = state.nbr_count[s, i]
        agent_i[s, i, COUNT] = count
        for k in range(count):
            agent_i[s, i, COUNT + 1 + k] = state.nbr[s, i, k]


def make_run_kernel(mode: str, force: bool, rule):
    """Kernel ``advance(state, steps, swarm_io, agent_f, agent_i)`` for neighbour mode ``mode`` and
    the swarming rule ``rule`` (``tiring.registry.Rule``); ``force`` sends every QP to the host. ``steps`` = (n_iter, target, record_every,
    record_base) (ivec4); the host buffers are described above ``resume_held``.

    Advances every swarm towards step ``target`` (at most n_iter + 1 steps). A held swarm with
    resume != 0 first resumes (``resume_held``) and moves by its held step; a held swarm
    without it stays where it is (its answer is not back yet). A swarm whose step has an agent
    flagged for OSQP holds before moving; for it, hold = 1 and its state is exported
    (``export_held``); hold = 0 for the others. Every swarm's step is written to its STEP. Records as in
    ``step.make_run_kernel``."""
    build_neighbours = neighbours.for_mode(mode)
    move = step.make_advance(mode, True, rule)  # integrate, collisions, history, metrics, records
    desired_inputs = rule.desired_func()
    i32_2, i32_3 = (ti.types.ndarray(dtype=ti.i32, ndim=d) for d in (2, 3))
    f64_3 = ti.types.ndarray(dtype=ti.f64, ndim=3)

    @ti.kernel
    def advance(state: ti.template(), steps: ti.types.vector(4, ti.i32), swarm_io: i32_2,
                agent_f: f64_3, agent_i: i32_3):
        n_iter, target, record_every, record_base = steps[0], steps[1], steps[2], steps[3]
        ti.loop_config(block_dim=state.swarm_block)  # tiring.runtime.swarm_block
        for s in range(state.S):
            resumable = swarm_io[s, RESUME] != 0 and state.cbc_hold[s] != 0
            for _ in range(n_iter + 1):  # + 1: the resumed step
                k = state.step[s]
                go = False
                if resumable:
                    resume_held(state, s, swarm_io, agent_f, agent_i)
                    resumable = False
                    go = True
                elif k < state.n_steps[s] and k < target and state.failed_step[s] < 0 \
                        and state.cbc_hold[s] == 0:
                    build_neighbours(state, s)
                    desired_inputs(state, s, k)
                    if inputs(state, s, force) != 0:
                        state.cbc_hold[s] = 1  # wait for the host (the next launch resumes)
                    else:
                        go = True
                if go:
                    move(state, s, k, record_every, record_base)
            swarm_io[s, HOLD] = state.cbc_hold[s]
            swarm_io[s, STEP] = state.step[s]
            if state.cbc_hold[s] != 0:
                export_held(state, s, agent_f, agent_i)

    return advance


def make_solve_kernel(mode: str):
    """Kernel ``solve_only(state, do_clip)``: F (clipped when do_clip != 0) of every agent of
    state.pos, state.vel, state.ustar into state.u, flags in state.cbc_flag."""
    build_neighbours = neighbours.for_mode(mode)

    @ti.kernel
    def solve_only(state: ti.template(), do_clip: ti.i32):
        ti.loop_config(block_dim=state.swarm_block)  # tiring.runtime.swarm_block
        for s in range(state.S):
            build_neighbours(state, s)
            cbc.pair_constraints(state, s)
            for i in range(state.N):
                f = cbc.avoid_paired(state, s, i, state.ustar[s, i])
                if do_clip != 0:
                    f = clip(f, state.a_max[s])
                state.u[s, i] = f

    return solve_only
