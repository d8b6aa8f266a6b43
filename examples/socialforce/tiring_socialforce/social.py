"""The social force model (Helbing and Molnar 1995) as a tiring avoidance method: a Taichi ``avoid``.

Reference: D. Helbing and P. Molnar, "Social force model for pedestrian dynamics", Physical Review E
51(5), 4282-4286 (1995). Pedestrian a is repelled by pedestrian b with f_ab = -grad V_ab(b), a
monotonically falling potential V_ab(b) = V0 exp(-b / sigma) of the distance b to b's
equipotential line (HM95 eqs. 3-4), weighted by w = 1 inside a field of view of 2 phi = 200 degrees
around the direction of motion and c = 0.5 outside it (HM95 eq. 5).

The mapping chosen here (circular equipotentials, as in Helbing, Farkas and Vicsek, Nature 407,
487-490 (2000), eq. 2 without the contact terms, since touching agents respawn here):

    F_i = u*_i + sum_{j in N_i} w_ij A exp((2 r - d_ij) / B) dp_ij / d_ij

    dp_ij = p_i - p_j, d_ij = |dp_ij|, r the agent radius (2r: the distance at contact),
    A = c_r * a_max   the repulsion at contact (HM95's V0/sigma): c_r in [1e-4, 1], log-spaced,
                      is it as a fraction of the acceleration bound (length/s^2); the ring's
                      attraction is about 1e-3 length/s^2, so the useful values are small
    B = l_r / 4       the interaction range (HM95's sigma): a quarter of the sensing radius, so
                      the force at the edge of sensing is e^-4 of that at contact (for r = 0)
    w_ij = 1 where the neighbour lies within 100 degrees of the heading,
           (v_i . (p_j - p_i) >= |v_i| d_ij cos(100 deg)), else FIELD_OF_VIEW_WEIGHT = 0.5;
           w_ij = 1 for an agent at rest

Counter ``near_misses``: agent-steps in which the agent had a neighbour closer than the safety
distance D_s = 2.1 r (tiring's margin for ORCA and CBC): how often the force let agents come
within 5% of contact.

Coincident agents (d = 0) push apart along +x for the lower index and -x for the higher, as
tiring's potential does. The desired-velocity relaxation of HM95 (their eq. 2) is the swarming
rule's part (u*), the attraction to borders and places is left out.
"""
import math

import taichi as ti

from tiring.kernels.common import safety_distance

FIELD_OF_VIEW_WEIGHT = 0.5  # HM95's c: the weight of a neighbour outside the field of view
COS_HALF_VIEW = math.cos(math.radians(100.0))  # HM95's 2 phi = 200 degrees
RANGE_PER_SENSING = 0.25  # B = l_r / 4


@ti.func
def avoid(state: ti.template(), s, i, u_star):
    """F_i (vec2, length/s^2) of the social force model for agent i of swarm s (module docstring);
    reads the agent's own state, its neighbours' positions and the swarm's caut, a_max, radius
    and sensing; writes only its counter ``state.near_misses[s]``."""
    out = u_star
    count = state.nbr_count[s, i]
    if count > 0:
        strength = state.caut[s] * state.a_max[s]
        inv_range = 1.0 / (RANGE_PER_SENSING * state.sensing[s])
        contact = 2.0 * state.radius[s]
        p = state.pos[s, i]
        v = state.vel[s, i]
        speed = ti.sqrt(v.dot(v))
        closest = state.sensing[s] + 1.0
        for k in range(count):
            j = state.nbr[s, i, k]
            dp = p - state.pos[s, j]
            d = ti.sqrt(dp.dot(dp))
            closest = ti.min(closest, d)
            direction = ti.math.vec2(1.0, 0.0) if i < j else ti.math.vec2(-1.0, 0.0)
            if d > 0:
                direction = dp / d
            weight = 1.0
            if -v.dot(dp) < speed * d * COS_HALF_VIEW:
                weight = FIELD_OF_VIEW_WEIGHT
            out += weight * strength * ti.exp((contact - d) * inv_range) * direction
        if closest < safety_distance(state, s):
            state.near_misses[s] += 1
    return out
