"""ab_step variant (ORCA, the same bits): linear program 1's bounds updated branch-free, ti.select
on the side of each bounding line instead of an if (copies of linear programs 1 and 2).

    TIRING_CPU_THREADS=1 python benchmarks/ab_step.py --method orca \
        --variant benchmarks/ab_variants/orca_lp1_select.py --swarms 128 --settle 6000 --steps 5000
"""
import os
import sys

import taichi as ti

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import orca_listed  # noqa: E402
from tiring.kernels.avoid import orca  # noqa: E402
from tiring.kernels.halfplane import (RVO_EPSILON, closest_on_segment, det,  # noqa: E402
                                      linear_program3)

vec2 = ti.math.vec2


@ti.func
def bound_by_lines(lines: ti.template(), s, first, line_no, line, interval):
    """halfplane.bound_by_lines with each bound chosen by ti.select. -> (ok, interval)"""
    point = line.xy
    direction = line.zw
    lo = interval[0]
    hi = interval[1]
    ok = 1
    for i in range(first, line_no):
        other = lines[s, i]
        denominator = det(direction, other.zw)
        numerator = det(other.zw, point - other.xy)
        if ti.abs(denominator) <= RVO_EPSILON:
            if numerator < 0.0:
                ok = 0
                break
        else:
            t = numerator / denominator
            right = denominator >= 0.0
            hi = ti.select(right, ti.min(hi, t), hi)
            lo = ti.select(right, lo, ti.max(lo, t))
            if lo > hi:
                ok = 0
                break
    return ok, vec2(lo, hi)


@ti.func
def linear_program1(lines: ti.template(), s, line_no, radius, opt_velocity):
    """halfplane.linear_program1 (closest point) on this file's bound_by_lines."""
    line = lines[s, line_no]
    point = line.xy
    direction = line.zw
    ok = 1
    out = point
    dot_product = point.dot(direction)
    discriminant = dot_product * dot_product + radius * radius - point.dot(point)
    if discriminant < 0.0:
        ok = 0
    else:
        sqrt_discriminant = ti.sqrt(discriminant)
        ok, interval = bound_by_lines(lines, s, 0, line_no, line,
                                      vec2(-dot_product - sqrt_discriminant,
                                           -dot_product + sqrt_discriminant))
        if ok != 0:
            out = closest_on_segment(point, direction, opt_velocity, interval[0], interval[1])
    return ok, out


@ti.func
def linear_program2(lines: ti.template(), s, n_lines, radius, opt_velocity):
    """halfplane.linear_program2 (closest point) on this file's linear_program1."""
    result = vec2(0.0, 0.0)
    if opt_velocity.dot(opt_velocity) > radius * radius:
        result = opt_velocity.normalized() * radius
    else:
        result = opt_velocity
    line_fail = n_lines
    for i in range(n_lines):
        line = lines[s, i]
        if det(line.zw, line.xy - result) > 0.0:
            ok, new_result = linear_program1(lines, s, i, radius, opt_velocity)
            if ok == 0:
                line_fail = i
                break
            result = new_result
    return result, line_fail


@ti.func
def solve(state: ti.template(), s, count, agent, pref_velocity, max_speed):
    """orca.solve on this file's linear_program2."""
    new_velocity, line_fail = linear_program2(state.lines, s, count, max_speed, pref_velocity)
    if line_fail < count:
        new_velocity = linear_program3(state, s, count, line_fail, max_speed, new_velocity)
        state.lp3[s] += 1
    return (new_velocity - agent.velocity) * agent.inv_time_step


orca_listed.solve = solve  # read when the kernel compiles
inputs = orca_listed.make(orca.orca_u, orca_listed.engine_lines)
