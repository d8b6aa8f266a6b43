"""A flocking rule (Reynolds 1987) as a tiring swarming rule: the desired input u* in Taichi.

Reference: C. W. Reynolds, "Flocks, herds, and schools: a distributed behavioral model", Computer
Graphics (SIGGRAPH '87) 21(4), 25-34 (1987): every boid steers by three rules, separation
(avoid crowding neighbours), alignment (match their mean velocity) and cohesion (move towards
their centre). The mapping chosen here keeps the ring controller's speed term and its delayed
communication, so a swarm stays bound at every sensing radius:

    u*_i = beta (v0^2 - |v_i|^2) v_i                                      speed keeping
         + alpha/(N-1) sum_{j != i} (p_j(t - t_d) - p_i(t))               cohesion (whole swarm,
                                                                           delayed, as SPEC 2.2)
         + K_ALIGN (mean_{j in N_i} v_j - v_i)                             alignment
         + K_SEPARATE sum_{j in N_i} (p_i - p_j) / (d_ij^2 + SOFTENING^2)   separation

N_i: the sensed neighbours (SPEC 2.1, current states); alignment and separation are 0 when N_i is
empty (l_r = 0: the rule is the ring controller). K_ALIGN = 0.2 /s relaxes a velocity difference
in 5 s; K_SEPARATE = 2e-4 length^3/s^2 is weak beside a_max (2e-3 length/s^2 at d = 0.1): the
avoidance method still does the avoiding. The rule's own window metric is the polarisation
(Vicsek et al. 1995's order parameter) |sum_i v_i/|v_i|| / N: 1 for a flock moving as one, about
0 for a mill or a ring.
"""
import taichi as ti

from tiring.kernels.common import delay_slot

NEEDS_NEIGHBOURS = True

K_ALIGN = 0.2  # 1/s
K_SEPARATE = 2e-4  # length^3/s^2
SOFTENING = 0.01  # length units: keeps the separation finite for coincident agents


@ti.func
def desired(state: ti.template(), s, k):
    """u*_i (vec2, length/s^2) of every agent i of swarm s at step k, written to ``state.ustar[s, i]``
    (the module docstring's formula). Reads the agents' states, their neighbour lists, the delay
    buffer's slot of step k (positions at time (k - D) dt) and the swarm's alpha, beta, v0."""
    N = ti.static(state.N)
    slot = delay_slot(state, s, k)
    delayed_total = ti.math.vec2(0.0, 0.0)
    for j in range(N):
        delayed_total += state.hist[s, slot, j]
    gain = state.alpha[s] / (N - 1)
    for i in range(N):
        v = state.vel[s, i]
        p = state.pos[s, i]
        out = state.beta[s] * (state.v0[s] * state.v0[s] - v.dot(v)) * v
        out += gain * (delayed_total - state.hist[s, slot, i] - (N - 1) * p)
        count = state.nbr_count[s, i]
        if count > 0:
            mean_v = ti.math.vec2(0.0, 0.0)
            push = ti.math.vec2(0.0, 0.0)
            for m in range(count):
                j = state.nbr[s, i, m]
                mean_v += state.vel[s, j]
                dp = p - state.pos[s, j]
                push += dp / (dp.dot(dp) + SOFTENING * SOFTENING)
            out += K_ALIGN * (mean_v / count - v) + K_SEPARATE * push
        state.ustar[s, i] = out


@ti.func
def sample(state: ti.template(), s):
    """Adds the polarisation |sum_i v_i/|v_i|| / N of swarm s's current state (agents at rest
    count 0; 1 for a flock moving as one, about 0 for a ring) to ``state.polarisation[s]``."""
    total = ti.math.vec2(0.0, 0.0)
    for i in range(ti.static(state.N)):
        v = state.vel[s, i]
        speed = ti.sqrt(v.dot(v))
        if speed > 0:
            total += v / speed
    state.polarisation[s] += ti.cast(ti.sqrt(total.dot(total)) / state.N, ti.f64)
