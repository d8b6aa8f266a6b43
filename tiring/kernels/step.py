"""One Euler step of every swarm (SPEC section 2), composed, and the kernels built from it.

The step is split as in RVO2: first every agent's new input from the same state (neighbour sets
from ``neighbours``, desired input from the swarming rule, avoidance from the method's ``avoid`` module, clip), then every
agent moves (``integrate``); then the collision pass (``collisions``), the delay buffer and the
metrics. The method's ``avoid`` and the rule's ``desired`` (``tiring.registry``, plug-ins
included) are compiled into the same kernel. One thread advances one swarm through many steps
inside a single kernel launch. A method's ``listed_inputs`` (``tiring.registry.Method``, ORCA's)
replaces the per-agent ``avoid`` loop where the pair pass built the lists.
"""

import taichi as ti

from .common import vec2, clip, nonfinite, delay_slot
from . import collisions, neighbours


@ti.func
def move(state: ti.template(), s, i, k):
    """Semi-implicit Euler for agent i: v <- v + dt u, then p <- p + dt v (SPEC 2.4); a
    non-finite result marks the swarm failed at step k. Returns |v|^2 after the move."""
    dt = state.dt[s]
    v = state.vel[s, i] + dt * state.u[s, i]
    p = state.pos[s, i] + dt * v
    state.vel[s, i] = v
    state.pos[s, i] = p
    if nonfinite(state, p[0]) or nonfinite(state, p[1]) or nonfinite(state, v[0]) or nonfinite(state, v[1]):
        if state.failed_step[s] < 0:
            state.failed_step[s] = k
    return v.dot(v)


@ti.func
def integrate(state: ti.template(), s, k):
    """Every agent of swarm s moves (``move``); ``travel`` grows by the largest step taken."""
    fastest2 = 0.0
    for i in range(ti.static(state.N)):
        fastest2 = ti.max(fastest2, move(state, s, i, k))
    state.travel[s] += state.dt[s] * ti.sqrt(fastest2)  # the farthest any agent moved since the last scan


@ti.func
def push_history(state: ti.template(), s, k):
    """Store the state at time k+1 in the slot step k read (it is read again at step k+1+D)."""
    N = ti.static(state.N)
    slot = delay_slot(state, s, k)
    for i in range(N):
        state.hist[s, slot, i] = state.pos[s, i]


@ti.func
def sample_metrics(state: ti.template(), s, k):
    """Accumulate fatness, tangentness, ring radius and speed of the state at time k+1 (SPEC 3)."""
    N = ti.static(state.N)
    t = k + 1
    first = state.win_first[s]
    if t >= first and (t - first) % state.sample_every[s] == 0:
        mu = vec2(0.0, 0.0)
        for i in range(N):
            mu += state.pos[s, i]
        mu /= N
        r_min2 = 1e300 if ti.static(state.is64) else 1e38
        r_max2 = 0.0
        tau = 0.0
        radius_sum = 0.0
        speed_sum = 0.0
        for i in range(N):
            x = state.pos[s, i] - mu
            v = state.vel[s, i]
            d2 = x.dot(x)
            s2 = v.dot(v)
            r_min2 = ti.min(r_min2, d2)
            r_max2 = ti.max(r_max2, d2)
            d = ti.sqrt(d2)
            speed = ti.sqrt(s2)
            term = 1.0
            if d > 0 and speed > 0:
                term = ti.abs(x.dot(v)) / (d * speed)
            tau += term
            radius_sum += d
            speed_sum += speed
        phi = 1.0
        if r_max2 > 0:
            phi = 1.0 - r_min2 / r_max2
        state.sum_phi[s] += ti.cast(phi, ti.f64)
        state.sum_tau[s] += ti.cast(tau / N, ti.f64)
        state.sum_radius[s] += ti.cast(radius_sum / N, ti.f64)
        state.sum_speed[s] += ti.cast(speed_sum / N, ti.f64)
        state.n_samples[s] += 1


@ti.func
def finish_step(state: ti.template(), s, k, record_every, record_base):
    """The end of step k after the collision pass: the delay buffer, metrics, records (with
    ``record_every > 0``, the state after every step whose number is a multiple of it, in slot
    (k+1) // record_every - record_base) and the step counter."""
    push_history(state, s, k)
    sample_metrics(state, s, k)
    if record_every > 0:
        if (k + 1) % record_every == 0:
            slot = (k + 1) // record_every - record_base
            for i in range(state.N):
                state.rec_pos[s, slot, i] = state.pos[s, i]
                state.rec_vel[s, slot, i] = state.vel[s, i]
    state.step[s] = k + 1


@ti.func
def in_window(state: ti.template(), s, k):
    """Whether the state at time k+1 is a sampled state of the metric window (SPEC 3)."""
    t = k + 1
    first = state.win_first[s]
    return t >= first and (t - first) % state.sample_every[s] == 0


def make_advance(mode: str, lists: bool = True, rule=None):
    """The second pass of a step, ``advance(state, s, k, record_every, record_base)``: integrate the
    inputs in ``state.u``, collisions, the rule's window metrics (``rule.sample``, when it declares
    any: ``tiring.registry.Rule``), the delay buffer, metrics, records, and the step counter.
    ``lists``: the method uses neighbour lists (the collision pass may build the next step's)."""
    collide = collisions.for_mode(mode, lists)
    sample_rule = rule.sample_func() if rule is not None else None

    if sample_rule is None:
        @ti.func
        def advance(state: ti.template(), s, k, record_every, record_base):
            integrate(state, s, k)
            collide(state, s, k)
            finish_step(state, s, k, record_every, record_base)
    else:
        @ti.func
        def advance(state: ti.template(), s, k, record_every, record_base):
            integrate(state, s, k)
            collide(state, s, k)
            if in_window(state, s, k):
                sample_rule(state, s)
            finish_step(state, s, k, record_every, record_base)

    return advance


def make_run_kernel(method, mode: str, rule):
    """Kernel ``run(state, n_steps, record_every, record_base)`` of ``method`` and ``rule``
    (``tiring.registry``): advance every unfinished swarm by up to ``n_steps`` steps; with
    ``record_every > 0`` store the state after every step whose number is a multiple of it in
    ``rec_*[s, (k+1)//record_every - record_base]``."""
    avoid = method.avoid_func()
    # the method's own loop over the agents for the pair pass's lists (registry.Method)
    listed = method.listed_inputs_func() if mode != "hash" else None
    has_listed = listed is not None
    desired = rule.desired_func()
    needs_neighbours = method.needs_neighbours or rule.needs_neighbours
    build_neighbours = neighbours.for_mode(mode)
    advance = make_advance(mode, needs_neighbours, rule)

    @ti.kernel
    def run(state: ti.template(), n_steps: ti.i32, record_every: ti.i32, record_base: ti.i32):
        ti.loop_config(block_dim=state.swarm_block)  # tiring.runtime.swarm_block
        for s in range(state.S):
            for _ in range(n_steps):
                k = state.step[s]
                if k < state.n_steps[s] and state.failed_step[s] < 0:
                    # pass 1: every agent's input from the same, current state
                    if ti.static(needs_neighbours):
                        build_neighbours(state, s)
                    desired(state, s, k)
                    if ti.static(has_listed and state.pair_lists):
                        listed(state, s)
                    else:
                        for i in range(state.N):
                            state.u[s, i] = clip(avoid(state, s, i, state.ustar[s, i]),
                                                 state.a_max[s])
                    # pass 2: move, then collisions, delay buffer, metrics
                    advance(state, s, k, record_every, record_base)

    return run


def make_control_kernel(method, mode: str, rule=None):
    """Kernel ``control(state)``: u = clip(F(u*, state)) for every agent of ``method``, from
    ``state.ustar``."""
    avoid = method.avoid_func()
    build_neighbours = neighbours.for_mode(mode)

    @ti.kernel
    def control(state: ti.template()):
        ti.loop_config(block_dim=state.swarm_block)  # tiring.runtime.swarm_block
        for s in range(state.S):
            build_neighbours(state, s)
            for i in range(state.N):
                state.u[s, i] = clip(avoid(state, s, i, state.ustar[s, i]), state.a_max[s])

    return control
