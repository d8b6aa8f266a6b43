"""ab_step variant (CBC, tried and not kept: 1.03-1.06x at N = 40): surely_kkt also for agents with
more than ACTIVE_MAX lines, where a count of the lines within 1.5 tol of the optimum (a superset
of those check_solution finds active) is at most ACTIVE_MAX.

    TIRING_CPU_THREADS=1 python benchmarks/ab_step.py --method cbc \
        --variant benchmarks/ab_variants/cbc_kkt_many_lines.py --swarms 64 --settle 1000 \
        --steps 1000 --set n_agents=40 --set cautiousness=1.65
"""
import os
import sys

import taichi as ti

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import cbc_loop  # noqa: E402
from tiring.kernels.avoid.cbc import (ACTIVE_MAX, BOX_LINES, FLAG_BRAKE, FLAG_OSQP,  # noqa: E402
                                      FLAG_SOLVED, certify_infeasible, check_solution,
                                      normal_bound, surely_checked)
from tiring.kernels.common import cross  # noqa: E402


@ti.func
def few_active(state: ti.template(), s, program, tol):
    n_near = 0
    for k in range(program.n_lines):
        n, bn = normal_bound(state.lines[s, k])
        if n.dot(program.u) - bn >= -1.5 * tol:
            n_near += 1
    return n_near <= ACTIVE_MAX


@ti.func
def surely_kkt(state: ti.template(), s, program, tol):
    a = state.a_max[s]
    ok = False
    if ti.static(state.is64):
        eps16 = 16.0 * 2.0 ** -52
        if program.sharp and program.last >= BOX_LINES and tol >= 3.6e-10 * a:
            g = program.u_star - program.u
            half = 0.5 * tol
            err = eps16 * (ti.abs(g[0]) + ti.abs(g[1]) + 4.0 * a)
            if err <= half:
                n, bn = normal_bound(state.lines[s, program.last])
                r = n.dot(program.u) - bn
                if ti.abs(r) <= half:
                    lam = n.dot(g)
                    res = g - lam * n
                    ok = lam >= -half and res.dot(res) <= half * half
                    m = program.partner
                    if not ok and m >= 0:
                        nm, bm = normal_bound(state.lines[s, m])
                        if ti.abs(nm.dot(program.u) - bm) <= half:
                            nj, nk = nm, n
                            if m > program.last:
                                nj, nk = n, nm
                            dt = cross(nj, nk)
                            if err <= half * ti.abs(dt):
                                lj = cross(g, nk) / dt
                                lk = cross(nj, g) / dt
                                res2 = g - lj * nj - lk * nk
                                ok = lj >= -half and lk >= -half and res2.dot(res2) <= half * half
            if ok and program.n_lines > ACTIVE_MAX:
                ok = few_active(state, s, program, tol)
    return ok


@ti.func
def finish(state: ti.template(), s, i, program, brake):
    a = state.a_max[s]
    tol = state.cbc_tol[s] * a
    out = program.u
    flag = FLAG_SOLVED
    if brake:
        flag = FLAG_BRAKE
    elif tol < 0.0:
        flag = FLAG_OSQP
    elif program.n_lines == BOX_LINES:
        pass
    elif program.fail < 0:
        if not surely_checked(state, s, program):
            if not surely_kkt(state, s, program, tol):
                if not check_solution(state, s, program.n_lines, program.u, program.u_star, tol):
                    flag = FLAG_OSQP
    elif certify_infeasible(state, s, program.fail, program.u, tol):
        flag = FLAG_BRAKE
    else:
        flag = FLAG_OSQP
    if flag == FLAG_BRAKE:
        out = -state.vel[s, i]
        state.brakes[s] += 1
    state.cbc_flag[s, i] = flag
    return out


inputs = cbc_loop.make(finish)
