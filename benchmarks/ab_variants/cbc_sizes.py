"""ab_step variant (CBC, sizes only: not exact): V=nocheck runs linear program 2 without the
self-checks (no flags, no certificates); V=nolp stores the lines and skips the programs.

    V=nocheck TIRING_CPU_THREADS=1 python benchmarks/ab_step.py --method cbc \
        --variant benchmarks/ab_variants/cbc_sizes.py --swarms 64 --settle 1000 --steps 1000 \
        --set n_agents=40 --set cautiousness=1.65
"""
import os
import taichi as ti
from tiring.kernels.avoid import cbc
from tiring.kernels.common import clip
V = os.environ.get("V", "nocheck")


@ti.func
def inputs(sw: ti.template(), s):
    cbc.pair_constraints(sw, s)
    for i in range(sw.N):
        u_star = sw.ustar[s, i]
        a = sw.a_max[s]
        p = sw.pos[s, i]
        program = cbc.start_program(sw, s, u_star)
        brake = False
        for k in range(sw.nbr_count[s, i]):
            e = sw.cbc_pair[s, i, k]
            if e[0] < -2.0 * a:
                brake = True
                break
            if ti.static(V == "nolp"):
                program.n_lines += 1
                sw.lines[s, 4 + k] = ti.math.vec4(e[0], e[1], 0.0, 0.0)
            else:
                program = cbc.add_line(sw, s, program, p - sw.pos[s, sw.nbr[s, i, k]], e)
        out = program.u
        if brake:
            out = -sw.vel[s, i]
        sw.u[s, i] = clip(out, a)
