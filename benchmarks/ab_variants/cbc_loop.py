"""The engine's CBC inputs (tiring.kernels.cbc_step.inputs without a hold: pair_constraints, then
each agent's program taken a line at a time, avoid_paired's loop) with the end replaceable: what
the CBC variants of this folder build theirs from.

make(finish, lp=True) -> inputs(state, s), a ti.func:
  finish(state, s, i, program, brake) -> F of agent i (before the clip), from its Program
  (tiring.kernels.avoid.cbc) and whether a neighbour made it brake;
  lp False stores each neighbour's line without linear program 2's steps (sizes only: not exact).
"""
import taichi as ti

from tiring.kernels.avoid import cbc
from tiring.kernels.common import clip


def make(finish, lp=True):
    @ti.func
    def inputs(sw: ti.template(), s):
        cbc.pair_constraints(sw, s)
        for i in range(sw.N):
            a = sw.a_max[s]
            p = sw.pos[s, i]
            program = cbc.start_program(sw, s, sw.ustar[s, i])
            brake = False
            for k in range(sw.nbr_count[s, i]):
                e = sw.cbc_pair[s, i, k]
                if e[0] < -2.0 * a:
                    brake = True
                    break
                if ti.static(lp):
                    program = cbc.add_line(sw, s, program, p - sw.pos[s, sw.nbr[s, i, k]], e)
                else:
                    program.n_lines += 1
                    sw.lines[s, 4 + k] = ti.math.vec4(e[0], e[1], 0.0, 0.0)
            sw.u[s, i] = clip(finish(sw, s, i, program, brake), a)

    return inputs
