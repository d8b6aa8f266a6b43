"""Small Taichi functions shared by every method: clip, the desired input, finiteness, D_s."""

import taichi as ti

from ..params import SAFETY_FACTOR

vec2 = ti.math.vec2
# The run's float type for ``ti.dataclass`` members: Taichi's own config value, which every ti.init
# overwrites in place (ti.math.vec2 follows it the same way). A member annotated with Python's
# ``float`` is fixed when its class is made: in a module imported before ti.init (a registry check,
# a plug-in's import) or under the other precision it stays f32 in an f64 run.
real = ti.lang.impl.default_cfg().default_fp


@ti.func
def clip(x, a):
    """Scale ``x`` (vec2) to 2-norm ``a`` when it is longer (SPEC 2.3)."""
    n2 = x.dot(x)
    out = x
    if n2 > a * a:
        out = x * (a / ti.sqrt(n2))
    return out


@ti.func
def safety_distance(state: ti.template(), s):
    """D_s of swarm s (``tiring.params.safety_distance``): the distance ORCA and CBC keep."""
    return SAFETY_FACTOR * state.radius[s]


@ti.func
def cross(a, b):
    """The z component of the 3-D cross product of two plane vectors."""
    return a[0] * b[1] - a[1] * b[0]


@ti.func
def nonfinite(state: ti.template(), x):
    """True when the float ``x`` is NaN or infinite (a bit test: fast_math folds x != x away)."""
    bad = False
    if ti.static(state.is64):
        bad = (ti.bit_cast(x, ti.u64) & ti.u64(0x7FF0000000000000)) == ti.u64(0x7FF0000000000000)
    else:
        bad = (ti.bit_cast(x, ti.u32) & ti.u32(0x7F800000)) == ti.u32(0x7F800000)
    return bad


@ti.func
def delay_slot(state: ti.template(), s, k):
    """Ring-buffer slot read by step k (time k-D) and written with the state at time k+1."""
    return (k + 1) % (state.delay_steps[s] + 1)


@ti.func
def delayed_sum(state: ti.template(), s, slot):
    """S(t - t_d): the sum of swarm s's delayed positions in history slot ``slot`` (vec2, length
    units), summed in index order."""
    total = vec2(0.0, 0.0)
    for j in range(ti.static(state.N)):
        total += state.hist[s, slot, j]
    return total


@ti.func
def desired_input(state: ti.template(), s, i, slot, total):
    """u*_i from the delayed sum ``total`` of ``delayed_sum`` (``desired_inputs``); writes
    ``state.ustar[s, i]``."""
    N = ti.static(state.N)
    beta, v0, alpha = state.beta[s], state.v0[s], state.alpha[s]
    gain = alpha / (N - 1)
    v = state.vel[s, i]
    p = state.pos[s, i]
    attraction = total - state.hist[s, slot, i] - (N - 1) * p
    state.ustar[s, i] = beta * (v0 * v0 - v.dot(v)) * v + gain * attraction


@ti.func
def desired_inputs(state: ti.template(), s, k):
    """u*_i = beta (v0^2 - |v_i|^2) v_i + alpha/(N-1) sum_{j != i} (p_j(t - t_d) - p_i(t)).

    The sum uses the delayed-sum identity S(t - t_d) - p_i(t - t_d) - (N-1) p_i(t), O(N) per swarm.
    Writes ``state.ustar[s, :]``.
    """
    slot = delay_slot(state, s, k)
    total = delayed_sum(state, s, slot)
    for i in range(ti.static(state.N)):
        desired_input(state, s, i, slot, total)

