"""ORCA (SPEC 4 `orca`): RVO2's `Agent::computeNewVelocity`, agent neighbours only, in Taichi.

For agent i with neighbours N_i (|p_i - p_j| <= l_r), in RVO2's order (ascending squared
distance, ties by ascending index), one ORCA half-plane per neighbour:
  combined_radius = D_s = 2.1 r (each agent's radius D_s / 2), time_horizon = c_r seconds,
  the simulator's dt as RVO2's time step (used when two agents already overlap).
Then linear program 2 inside the disc of radius max_speed = v_0, aiming at the preferred
velocity pref_velocity = v_i + dt u*_i, and linear program 3 when 2 is infeasible
(`state.lp3[s] += 1` per such agent-step). The result v_safe gives F = (v_safe - v_i) / dt, and the
engine clips it to a_max afterwards.

Units: positions length, velocities length/s, F length/s^2. Fields (one swarm per thread):
`state.orca_order[s, i, :]` ([S, N, K]) and `state.orca_count[s, i]` the sorted neighbours of an
agent with more than SMALL_SORT of them (kept between steps to seed the next sort; the count is 0
after a step with fewer), scratch `state.orca_dist2[s, :]`, `state.orca_sorted[s, :]` ([S, K]),
`state.orca_mark[s, :]` ([S, N], the marks of sort_neighbours, and list slots in agent_lines),
and the half-planes `state.lines[s, :]`, `state.proj_lines[s, :]`
([S, L], L = K + 4 >= K).

Up to SMALL_SORT neighbours (nearly every agent-step of the paper's workloads) the lines are made
in the neighbour list's order and insertion-sorted with their keys (`sorted_lines`): one loop over
the neighbours instead of a sort and a second pass (measured 1.30x on the whole step of the SPEC
start, benchmarks/README.md); the lines are the same numbers in the same order.

With the pair pass's lists (the all-pairs mode with pair lists) the engine calls `listed_inputs`
instead of `avoid` per agent: each neighbour pair's (u, direction) once, in one loop over the
pass's flat list of pairs (`close_pairs`), the higher agent's the exact negation (`orca_u`), kept
in `state.orca_pair[s, i, k]` ([S, N, K] vec4); the swarm's 1/dt and 1/c_r once per step. The same
F bit for bit (measured 1.14x paired median on the SPEC start's whole step, benchmarks/README.md).

One deviation: where RVO2 divides by zero (two overlapping agents whose relative velocity equals
relative_position / dt exactly, which includes coincident agents at equal velocity), unit_w is
taken pointing from j to i, or along +x for the lower index (-x for the higher) when they coincide,
as the `potential` method does; RVO2 would return NaN.
"""
import taichi as ti

from ..common import vec2, real, clip, safety_distance
from ..halfplane import (det, check_capacity, make_line, store_line, linear_program2,
                         linear_program3)
from ..pairs import close_pair

NEEDS_NEIGHBOURS = True
SMALL_SORT = 8  # up to this many neighbours the sort ignores the last step's order


@ti.dataclass
class Agent:
    """Agent i as RVO2's `computeNewVelocity` sees it (one per agent-step, a kernel local):
    position (vec2, length), velocity (vec2, length/s), combined_radius = D_s (length),
    inv_time_horizon = 1/c_r and inv_time_step = 1/dt (1/s)."""
    position: vec2
    velocity: vec2
    combined_radius: real
    inv_time_horizon: real
    inv_time_step: real


@ti.func
def insert_neighbour(state: ti.template(), s, i, m, j, dist_sq):
    """Insert neighbour j (squared distance dist_sq) into the sorted prefix orca_order[s, i, :m]
    (their distances in row s of orca_dist2)."""
    while m > 0:
        d_prev = state.orca_dist2[s, m - 1]
        j_prev = state.orca_order[s, i, m - 1]
        if dist_sq < d_prev or (dist_sq == d_prev and j < j_prev):
            state.orca_dist2[s, m] = d_prev
            state.orca_order[s, i, m] = j_prev
            m -= 1
        else:
            break
    state.orca_dist2[s, m] = dist_sq
    state.orca_order[s, i, m] = j


@ti.func
def sort_neighbours(state: ti.template(), s, i, count):
    """Agent i's neighbours in RVO2's order into `state.orca_order[s, i, :count]` and their squared
    distances into `state.orca_dist2[s, :count]` (marks in `state.orca_mark[s, :]`): ascending
    squared distance (RVO2's `insertAgentNeighbor`), ties by ascending index.

    The order is unique, so any starting permutation gives it. The insertion sort takes the
    agent's order of the previous step first (without agents that left), which is nearly sorted
    and costs about one comparison each, then the new neighbours. For more than SMALL_SORT
    neighbours (fewer go through ``sorted_lines``).
    """
    p = state.pos[s, i]
    for k in range(count):
        state.orca_mark[s, state.nbr[s, i, k]] = 1
    m = 0
    # last step's order (entries k >= m are read before the sorted prefix can reach them)
    for k in range(state.orca_count[s, i]):
        j = state.orca_order[s, i, k]
        if state.orca_mark[s, j] != 0:
            state.orca_mark[s, j] = 0
            dp = p - state.pos[s, j]
            insert_neighbour(state, s, i, m, j, dp.dot(dp))
            m += 1
    # then the new neighbours (none when all count were kept); every mark is 0 again
    if m < count:
        for k in range(count):
            j = state.nbr[s, i, k]
            if state.orca_mark[s, j] != 0:
                state.orca_mark[s, j] = 0
                dp = p - state.pos[s, j]
                insert_neighbour(state, s, i, m, j, dp.dot(dp))
                m += 1
    state.orca_count[s, i] = count


@ti.func
def insert_line(state: ti.template(), s, m, dist_sq, j, line):
    """Insert neighbour j's line (vec4) with its key (squared distance dist_sq, then j) into the
    sorted prefix lines[s, :m] (keys in orca_dist2[s, :m], orca_sorted[s, :m])."""
    while m > 0:
        d_prev = state.orca_dist2[s, m - 1]
        if dist_sq < d_prev or (dist_sq == d_prev and j < state.orca_sorted[s, m - 1]):
            state.orca_dist2[s, m] = d_prev
            state.orca_sorted[s, m] = state.orca_sorted[s, m - 1]
            state.lines[s, m] = state.lines[s, m - 1]
            m -= 1
        else:
            break
    state.orca_dist2[s, m] = dist_sq
    state.orca_sorted[s, m] = j
    state.lines[s, m] = line


@ti.func
def sorted_lines(state: ti.template(), s, i, count, agent, listed: ti.template()):
    """Agent i's (`agent`) ORCA lines of its `count` neighbours (at most SMALL_SORT) in RVO2's
    order into `state.lines[s, :count]`: each line is made as its neighbour comes in the list and
    insertion-sorted at once with its key (``insert_line``; the order of ``sort_neighbours``).
    With ``listed`` the half-plane of list slot k is the pair pass's `orca_pair[s, i, k]`
    (``listed_inputs``), else ``orca_line``'s: the same numbers. `orca_count[s, i]` = 0: the next
    step's seeded sort, if any, starts from nothing (any starting order gives the same order)."""
    check_capacity(state.lines, SMALL_SORT)
    p = agent.position
    for k in range(count):
        j = state.nbr[s, i, k]
        dp = p - state.pos[s, j]
        line = ti.math.vec4(0.0)
        if ti.static(listed):
            e = state.orca_pair[s, i, k]
            line = make_line(agent.velocity + 0.5 * e.xy, e.zw)
        else:
            point, direction = orca_line(state, s, i, j, agent)
            line = make_line(point, direction)
        insert_line(state, s, k, dp.dot(dp), j, line)
    state.orca_count[s, i] = 0


@ti.func
def agent_lines(state: ti.template(), s, i, count, agent, listed: ti.template()):
    """Agent i's ORCA lines of its `count` neighbours in RVO2's order into `state.lines[s, :]`:
    up to SMALL_SORT made and insertion-sorted as they come (``sorted_lines``), more after the
    seeded sort (``sort_neighbours``). With ``listed``, each neighbour's half-plane is the pair
    pass's `orca_pair[s, i, slot]` at its slot in the list (found through `orca_mark`, 0 again
    afterwards) instead of ``orca_line``'s: the same numbers (``listed_inputs``). Measured 1.34x
    on the whole step of N = 40 crowds, where most agents have more than SMALL_SORT neighbours
    (benchmarks/README.md)."""
    if count <= SMALL_SORT:
        sorted_lines(state, s, i, count, agent, listed)
    else:
        sort_neighbours(state, s, i, count)
        if ti.static(listed):
            for k in range(count):
                state.orca_mark[s, state.nbr[s, i, k]] = k
            for k in range(count):
                e = state.orca_pair[s, i, state.orca_mark[s, state.orca_order[s, i, k]]]
                state.lines[s, k] = make_line(agent.velocity + 0.5 * e.xy, e.zw)
            for k in range(count):
                state.orca_mark[s, state.nbr[s, i, k]] = 0
        else:
            for k in range(count):
                point, direction = orca_line(state, s, i, state.orca_order[s, i, k], agent)
                store_line(state.lines, s, k, point, direction)


@ti.func
def orca_line(state: ti.template(), s, i, j, agent):
    """Agent i's (`agent`, an Agent) ORCA half-plane for neighbour j: (point, direction)."""
    e = orca_u(state, s, i, j, agent)
    return agent.velocity + 0.5 * e.xy, e.zw


@ti.func
def orca_u(state: ti.template(), s, i, j, agent):
    """Agent i's (`agent`, an Agent) ORCA half-plane for neighbour j as vec4(u, direction): the
    half-plane's point is v_i + u / 2 (orca_line).

    Odd in the pair: j's (u, direction) for i is exactly -(u, direction), bit for bit, so a pair
    needs it once (``listed_inputs``). Every operation below takes relative_position and
    relative_velocity, which change sign exactly (fl(a - b) = -fl(b - a)), to an exactly negated
    result or, for dist_sq, w_length_sq, dot_product, det(relative_position, w), leg,
    inv_dist_sq and w_length, to the same one (products of two negated terms, sums of such,
    and functions of those): every branch goes the same way, and round-to-nearest is symmetric
    under negation (fused or not); the coincident case takes +x for the lower index, -x for
    the higher."""
    position = agent.position
    velocity = agent.velocity
    combined_radius = agent.combined_radius
    inv_time_horizon = agent.inv_time_horizon
    inv_time_step = agent.inv_time_step
    relative_position = state.pos[s, j] - position
    relative_velocity = velocity - state.vel[s, j]
    dist_sq = relative_position.dot(relative_position)
    combined_radius_sq = combined_radius * combined_radius
    direction = vec2(0.0, 0.0)
    u = vec2(0.0, 0.0)
    if dist_sq > combined_radius_sq:
        # no collision: w runs from the cut-off circle's centre to the relative velocity
        w = relative_velocity - inv_time_horizon * relative_position
        w_length_sq = w.dot(w)
        dot_product = w.dot(relative_position)
        if dot_product < 0.0 and dot_product * dot_product > combined_radius_sq * w_length_sq:
            # project on the cut-off circle
            w_length = ti.sqrt(w_length_sq)
            unit_w = w * (1.0 / w_length)
            direction = vec2(unit_w[1], -unit_w[0])
            u = (combined_radius * inv_time_horizon - w_length) * unit_w
        else:
            leg = ti.sqrt(dist_sq - combined_radius_sq)
            rx, ry = relative_position[0], relative_position[1]
            inv_dist_sq = 1.0 / dist_sq
            if det(relative_position, w) > 0.0:
                # project on the left leg
                direction = vec2(rx * leg - ry * combined_radius,
                                 rx * combined_radius + ry * leg) * inv_dist_sq
            else:
                # project on the right leg
                direction = -vec2(rx * leg + ry * combined_radius,
                                  -rx * combined_radius + ry * leg) * inv_dist_sq
            u = relative_velocity.dot(direction) * direction - relative_velocity
    else:
        # collision: project on the cut-off circle of time dt
        w = relative_velocity - inv_time_step * relative_position
        w_length = ti.sqrt(w.dot(w))
        unit_w = vec2(0.0, 0.0)
        if w_length > 0.0:
            unit_w = w * (1.0 / w_length)
        elif dist_sq > 0.0:
            # degenerate w = 0 (RVO2 divides by zero): push i away from j
            unit_w = -relative_position / ti.sqrt(dist_sq)
        else:
            # degenerate, coincident agents: +x for the lower index, -x for the higher
            unit_w = vec2(1.0 if i < j else -1.0, 0.0)
        direction = vec2(unit_w[1], -unit_w[0])
        u = (combined_radius * inv_time_step - w_length) * unit_w
    return ti.math.vec4(u[0], u[1], direction[0], direction[1])


@ti.func
def avoid(state: ti.template(), s, i, u_star):
    """F = (v_safe - v_i) / dt with v_safe from ORCA's linear programs (length/s^2)."""
    check_capacity(state.lines, state.K)
    check_capacity(state.proj_lines, state.K)
    count = state.nbr_count[s, i]
    dt = state.dt[s]
    position = state.pos[s, i]
    velocity = state.vel[s, i]
    pref_velocity = velocity + dt * u_star
    max_speed = state.v0[s]
    inv_time_step = 1.0 / dt
    agent = Agent(position=position, velocity=velocity, combined_radius=safety_distance(state, s),
                  inv_time_horizon=1.0 / state.caut[s], inv_time_step=inv_time_step)
    agent_lines(state, s, i, count, agent, False)
    return solve(state, s, count, agent, pref_velocity, max_speed)


@ti.func
def solve(state: ti.template(), s, count, agent, pref_velocity, max_speed):
    """Linear programs 2 and, when it fails, 3 over the agent's `count` lines in
    `state.lines[s, :]` (RVO2's order): F = (v_safe - v_i) / dt."""
    new_velocity, line_fail = linear_program2(state.lines, s, count, max_speed, pref_velocity,
                                              False)
    if line_fail < count:
        # linear program 2 is infeasible: minimise the largest violation
        new_velocity = linear_program3(state, s, count, line_fail, max_speed, new_velocity)
        state.lp3[s] += 1
    return (new_velocity - agent.velocity) * agent.inv_time_step


@ti.func
def listed_inputs(state: ti.template(), s):
    """Every agent's clipped F (``avoid``'s, bit for bit) into state.u, for neighbour lists
    built by the pair pass (tiring.kernels.pairs: the all-pairs mode with pair lists), which also
    lists their pairs flat (``close_pairs``).

    Each pair's (u, direction) is computed once, in one loop over the pairs, by its lower agent
    i: orca_u's doc shows that the higher agent's is exactly its negation. They go to
    `state.orca_pair[s, m, c]` at each agent's slot of the other (pairs.close_pair), and each
    agent makes its lines from them (the same point v_i + u / 2 and direction): with at most
    SMALL_SORT neighbours as sorted_lines does (the same key), with more in avoid's seeded
    order (agent_lines)."""
    check_capacity(state.lines, state.K)
    check_capacity(state.proj_lines, state.K)
    dt = state.dt[s]
    max_speed = state.v0[s]
    a_max = state.a_max[s]
    combined_radius = safety_distance(state, s)
    inv_time_horizon = 1.0 / state.caut[s]
    inv_time_step = 1.0 / dt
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
        agent = Agent(position=state.pos[s, i], velocity=velocity, combined_radius=combined_radius,
                      inv_time_horizon=inv_time_horizon, inv_time_step=inv_time_step)
        agent_lines(state, s, i, count, agent, True)
        pref_velocity = velocity + dt * state.ustar[s, i]
        state.u[s, i] = clip(solve(state, s, count, agent, pref_velocity, max_speed), a_max)
