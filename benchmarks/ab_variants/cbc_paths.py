"""ab_step variant (CBC, a count, not a candidate): avoid_paired and finish with a counter per path
(printed at exit as fractions of agent-steps): brake in the loop, box only, surely_checked,
surely_kkt, check_solution passed / failed, infeasibility certified / left to OSQP, and among
the checked: n_lines > ACTIVE_MAX, not sharp, last move on a box side. Brakes are not counted
in the state, so its final state differs from A's in `brakes` only.

    TIRING_CPU_THREADS=1 python benchmarks/ab_step.py --method cbc \
        --variant benchmarks/ab_variants/cbc_paths.py --swarms 64 --settle 1000 --steps 1000 \
        --rounds 1 --set n_agents=40 --set cautiousness=1.65
"""
import atexit
import os
import sys

import taichi as ti

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import cbc_loop  # noqa: E402
from tiring.kernels.avoid.cbc import (ACTIVE_MAX, BOX_LINES, certify_infeasible,  # noqa: E402
                                      check_solution, surely_checked, surely_kkt)

C = ti.field(ti.i64, shape=16)


@ti.func
def finish(sw: ti.template(), s, i, program, brake):
    a = sw.a_max[s]
    tol = sw.cbc_tol[s] * a
    C[0] += 1
    out = program.u
    braking = brake
    if brake:
        C[1] += 1
    elif program.n_lines == BOX_LINES:
        C[2] += 1
    elif program.fail < 0:
        if surely_checked(sw, s, program):
            C[3] += 1
        else:
            if program.n_lines > ACTIVE_MAX:
                C[9] += 1
            if not program.sharp:
                C[10] += 1
            if program.last < BOX_LINES:
                C[11] += 1
            if surely_kkt(sw, s, program, tol):
                C[4] += 1
            elif check_solution(sw, s, program.n_lines, program.u, program.u_star, tol):
                C[5] += 1
            else:
                C[6] += 1
    elif certify_infeasible(sw, s, program.fail, program.u, tol):
        C[7] += 1
        braking = True
    else:
        C[8] += 1
    if braking:
        out = -sw.vel[s, i]
    return out


inputs = cbc_loop.make(finish)


@atexit.register
def show():
    c = C.to_numpy()
    names = "steps brake_loop box_only surely_checked surely_kkt check_pass check_fail infeas_cert infeas_osqp nl>AM notsharp last<box".split()
    print(" ".join(f"{n}={c[k] / max(c[0], 1):.4f}" for k, n in enumerate(names)))
