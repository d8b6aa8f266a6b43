"""ab_step variant (ORCA, tried and not kept: 0.82x): orca_u with its no-collision cases (cut-off
circle, left leg, right leg) picked by ti.select after one square root and one division; the
same numbers bit for bit.

    TIRING_CPU_THREADS=1 python benchmarks/ab_step.py --method orca \
        --variant benchmarks/ab_variants/orca_u_selects.py --swarms 128 --settle 1000 --steps 1000 \
        --set cautiousness=1.35
"""
import os
import sys

import taichi as ti

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import orca_listed  # noqa: E402
from tiring.kernels.common import vec2  # noqa: E402
from tiring.kernels.halfplane import det  # noqa: E402


@ti.func
def orca_u(state: ti.template(), s, i, j, agent):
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
        w = relative_velocity - inv_time_horizon * relative_position
        w_length_sq = w.dot(w)
        dot_product = w.dot(relative_position)
        cutoff = dot_product < 0.0 and dot_product * dot_product > combined_radius_sq * w_length_sq
        # one square root and one division for whichever case it is
        root = ti.sqrt(ti.select(cutoff, w_length_sq, dist_sq - combined_radius_sq))
        inv = 1.0 / ti.select(cutoff, root, dist_sq)
        # cut-off circle: root = |w|, inv = 1/|w|
        unit_w = w * inv
        dir_c = vec2(unit_w[1], -unit_w[0])
        u_c = (combined_radius * inv_time_horizon - root) * unit_w
        # legs: root = leg, inv = 1/dist_sq
        leg = root
        rx, ry = relative_position[0], relative_position[1]
        left = det(relative_position, w) > 0.0
        dir_l = vec2(rx * leg - ry * combined_radius, rx * combined_radius + ry * leg) * inv
        dir_r = -vec2(rx * leg + ry * combined_radius, -rx * combined_radius + ry * leg) * inv
        dir_leg = ti.select(left, dir_l, dir_r)
        u_leg = relative_velocity.dot(dir_leg) * dir_leg - relative_velocity
        direction = ti.select(cutoff, dir_c, dir_leg)
        u = ti.select(cutoff, u_c, u_leg)
    else:
        w = relative_velocity - inv_time_step * relative_position
        w_length = ti.sqrt(w.dot(w))
        unit_w = vec2(0.0, 0.0)
        if w_length > 0.0:
            unit_w = w * (1.0 / w_length)
        elif dist_sq > 0.0:
            unit_w = -relative_position / ti.sqrt(dist_sq)
        else:
            unit_w = vec2(1.0 if i < j else -1.0, 0.0)
        direction = vec2(unit_w[1], -unit_w[0])
        u = (combined_radius * inv_time_step - w_length) * unit_w
    return ti.math.vec4(u[0], u[1], direction[0], direction[1])


inputs = orca_listed.make(orca_u, orca_listed.engine_lines)
