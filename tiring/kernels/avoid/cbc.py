"""Control barrier certificates (SPEC 4 `cbc`): the 2-variable QP solved exactly in the kernel.

For agent i and each neighbour j (dp = p_i - p_j, dv = v_i - v_j, d = |dp|, D_s = 2.1 r):
  h = dp.dv/d + sqrt(4 a_max (d - D_s)),  and the constraint hdot >= -h^3/c_r is linear in u:
  -dp . u <= b,  b = d h^3/c_r + |dv|^2 - (dp.dv)^2/d^2 + 2 a_max (dp.dv)/sqrt(4 a_max (d - D_s)).
The kernel keeps it normalised, n.u <= bn with n = -dp/d and
  bn = b/d = h^3/c_r + w^2/d + 2 a_max (dp.dv/d)/sqrt(4 a_max (d - D_s)),  w = cross(dp, dv)/d
(|dv|^2 - (dp.dv)^2/d^2 = w^2 exactly; the cross product avoids the cancellation). h is clamped to
+-1e10 before it is cubed, so that f32 never overflows for c_r = 1e-5 (any |h| that large makes
|bn| astronomically larger than a_max either way: the constraint is inactive or infeasible).

F = argmin |u - u*|^2 subject to every n.u <= bn and |u_x|, |u_y| <= a_max; the engine applies the
usual 2-norm clip to a_max afterwards. This is the Euclidean projection of u* onto a convex
polygon, which RVO2's incremental linear program 2 (tiring.kernels.halfplane, direction_opt =
False) computes exactly: the box is 4 half-planes (lines 0-3), each neighbour's constraint one
more, and the disc |u| <= 2 a_max never binds (the box lies inside it). Two exact shortcuts:
a constraint with bn >= sqrt(2) a_max holds on the whole box and is left out; one with
bn < -2 a_max excludes the whole box, so the QP is infeasible. Linear program 2 runs along as
the lines are made (add_line), with the box handled analytically: after the box lines its
optimum is the clamp of u*, and halfplane.linear_program1_box gives linear program 1's answer
on the later lines; both bit for bit (their docs prove it).

Each pair's constraint once: bn and 1/d do not change when dp, dv change sign (every operation
on them is even in (dp, dv) or a product of two odd terms), so in the engine's step
(pair_constraints, then avoid_paired) the lower agent of each pair computes them and leaves
them in a slot for the other; each agent makes its line from them with its own dp, the same
values avoid (the agent alone) computes.

Fast path (exact): with S1 = cbrt(4.571 a_max c_r), a neighbour at d >= D1 = D_s + S1^2/(4 a_max)
whose radial speed dp.dv/d >= -S1/4 has sqrt(4 a_max (d - D_s)) >= S1, h >= 3/4 S1 and so
bn >= (3/4)^3 S1^3/c_r - a_max/2 = 1.428 a_max > sqrt(2) a_max (1% margin): its constraint holds on
the whole box and is left out before any square root (`state.cbc_skip_d2[s]` = D1^2,
`state.cbc_skip_q2[s]` = (S1/4)^2, set by tiring.cbc_stage; cbc_skip_d2 = 0 disables the fast path).

Brake (SPEC): F = -v_i when any neighbour has d <= D_s (or d - D_s underflows) or the constraints
cannot all hold; `state.brakes[s] += 1` per braking agent-step.

Self-check and fallback. Every in-kernel answer is checked against its own lines with the
tolerance tol = state.cbc_tol[s] * a_max (tiring.cbc_stage sets 1e-9 in f64, 1e-4 in f32):
  - a solution must be feasible (every n.u - bn <= tol, box included) and satisfy KKT:
    u* - u = sum of lambda_k n_k over the active lines (|n_k.u - bn_k| <= tol), lambda_k >= -tol,
    residual <= tol; tried with no line, each active line and each pair of them;
  - an infeasibility must be certified: the optimum u' of the lines before the one that failed
    (f) satisfies them within tol (largest violation e) and violates f, and line f has no point
    satisfying the earlier lines loosened by e, recomputed without RVO2's 1e-5 parallelism
    threshold. Then lines 0 .. f have no common point (up to the round-off of that interval).
    So a brake in the kernel is exact up to round-off; RVO2's threshold can make linear program 2
    report infeasibility wrongly for nearly parallel lines, which this check catches. At the
    feasibility boundary (QPs feasible or infeasible by less than about 1e-10 a_max, which CBC
    deadlocks at large c_r produce all the time: agents ride hdot = -h^3/c_r) OSQP decides within
    its own tolerance and may brake where the kernel does not, or the reverse.
The check of a solution is left out where it provably passes: surely_checked (linear program 2
never left the clamp of u*, which satisfied every line, and at most ACTIVE_MAX lines are near)
and surely_kkt (f64: its last move put u on a line that alone settles KKT, with margins, and
met no nearly parallel line; its doc has the proof).
An answer that fails its check sets `state.cbc_flag[s, i] = 1`: tiring.cbc_stage then holds the swarm
before it moves and finishes that agent with OSQP (counted in `state.fallbacks[s]`). The flag is 0
for a checked solution and 2 for a brake. With `state.cbc_tol[s] < 0` every QP is left to OSQP.
"""
import taichi as ti

from ..common import vec2, cross, safety_distance
from ..halfplane import box_lines, check_capacity, det, linear_program1_box

NEEDS_NEIGHBOURS = True

FLAG_SOLVED, FLAG_OSQP, FLAG_BRAKE = 0, 1, 2
H_CLAMP = 1e10  # |h| above this is clamped before cubing (f32 overflow guard, see above)
ACTIVE_MAX = 12  # active lines the KKT check handles (more: the agent goes to OSQP)
BOX_LINES = 4  # lines 0-3 of every agent: the box |u_x|, |u_y| <= a_max (box_lines)


@ti.dataclass
class Program:
    """Linear program 2 over one agent's lines, taken a line at a time (add_line); a kernel
    local. u_star: the target (vec2, length/s^2); n_lines: the lines stored so far in
    state.lines[s, :] (i32, the box's BOX_LINES first); u: the optimum of those lines (vec2,
    length/s^2); fail: the first line it could not satisfy (i32, -1: none); near: how many lines
    lie within 2 tol of the optimum on the feasible side (i32, counted while it has not moved from
    the clamp of u*); moved: whether it has (u1); last: the line of the last move, when u was
    linear program 1's answer on it (i32); sharp: that answer met no bound within RVO_EPSILON of
    parallel (u1), partner: the line of the bound it was clamped to (i32, -1: none; both from
    halfplane.linear_program1_box)."""
    u_star: vec2
    n_lines: ti.i32
    u: vec2
    fail: ti.i32
    near: ti.i32
    moved: ti.u1
    last: ti.i32
    sharp: ti.u1
    partner: ti.i32


@ti.func
def normal_bound(line):
    """(n, bn) of a stored line: the admissible side is n.u <= bn (left of the direction)."""
    n = vec2(line[3], -line[2])
    return n, n.dot(line.xy)


@ti.func
def check_solution(state: ti.template(), s, n_lines, u, u_star, tol):
    """True when u is feasible for lines 0 .. n_lines-1 and satisfies the KKT conditions of
    min |u - u*|^2 within tol (absolute, acceleration units): u* - u is a nonnegative combination
    of at most two active normals (Caratheodory in the plane), tried over all active lines
    (up to ACTIVE_MAX of them; more leaves the agent to OSQP)."""
    ok = True
    n_active = 0
    active = ti.Vector([0] * ACTIVE_MAX, dt=ti.i32)
    for k in range(n_lines):
        n, bn = normal_bound(state.lines[s, k])
        r = n.dot(u) - bn
        if r > tol:
            ok = False
        if r >= -tol:
            if n_active < ACTIVE_MAX:
                active[n_active] = k
            n_active += 1
    if ok and n_active > ACTIVE_MAX:
        ok = False
    if ok:
        g = u_star - u
        stationary = g.dot(g) <= tol * tol
        # one active line: g = lambda n, lambda >= 0
        for m in range(n_active):
            if not stationary:
                n, bn = normal_bound(state.lines[s, active[m]])
                lam = n.dot(g)
                res = g - lam * n
                if lam >= -tol and res.dot(res) <= tol * tol:
                    stationary = True
        # two active lines (a vertex): g = lambda_j n_j + lambda_k n_k, both >= 0
        for m in range(n_active):
            for q in range(m):
                if not stationary:
                    nj, bj = normal_bound(state.lines[s, active[q]])
                    nk, bk = normal_bound(state.lines[s, active[m]])
                    dt = cross(nj, nk)
                    if dt != 0.0:
                        lj = cross(g, nk) / dt
                        lk = cross(nj, g) / dt
                        res = g - lj * nj - lk * nk
                        if lj >= -tol and lk >= -tol and res.dot(res) <= tol * tol:
                            stationary = True
        ok = stationary
    return ok


@ti.func
def certify_infeasible(state: ti.template(), s, fail, u_prev, tol):
    """True when lines 0 .. fail provably have no common point (see module doc).

    u_prev is linear_program2's optimum of lines 0 .. fail-1: it must satisfy them within tol
    (let e >= 0 be its largest violation) and violate line `fail`; then, if line `fail` has no
    point satisfying lines 0 .. fail-1 loosened by e, no point satisfies lines 0 .. fail (the
    segment from u_prev to such a point would cross line `fail` inside the loosened polygon)."""
    ok = True
    e = 0.0
    for j in range(fail):
        n, bn = normal_bound(state.lines[s, j])
        e = ti.max(e, n.dot(u_prev) - bn)
    line_f = state.lines[s, fail]
    nf, bf = normal_bound(line_f)
    if e > tol or nf.dot(u_prev) - bf <= 0.0:
        ok = False
    if ok:
        # points bf nf + t dir_f of line f against the loosened lines j: c t <= r
        direction = line_f.zw
        pf = bf * nf
        t_lo = -1e30
        t_hi = 1e30
        empty = False
        for j in range(fail):
            n, bn = normal_bound(state.lines[s, j])
            c = n.dot(direction)
            r = bn + e - n.dot(pf)
            if ti.abs(c) <= 1e-20:
                if r < 0.0:
                    empty = True
            elif c > 0.0:
                t_hi = ti.min(t_hi, r / c)
            else:
                t_lo = ti.max(t_lo, r / c)
        ok = empty or t_lo > t_hi
    return ok


@ti.func
def constraint(state: ti.template(), s, dp, dv):
    """vec2(bn, 1/d) of one neighbour pair (dp = p_i - p_j, dv = v_i - v_j; module doc).

    Codes in bn: -3 a_max for a neighbour at d <= D_s (a brake, as bn < -2 a_max is), 2 a_max
    for one the fast path leaves out (bn >= sqrt(2) a_max: no line); 1/d is then 0. Both agents of
    a pair get the same (bn, 1/d): every operation here gives the same result for (-dp, -dv)."""
    a = state.a_max[s]
    d_s = safety_distance(state, s)
    skip_d2 = state.cbc_skip_d2[s]
    skip_q2 = state.cbc_skip_q2[s]
    d2 = dp.dot(dp)
    q = dp.dot(dv)
    bn = 2.0 * a
    inv_d = 0.0
    if skip_d2 > 0.0 and d2 >= skip_d2 and (q >= 0.0 or q * q <= skip_q2 * d2):
        pass  # far and not approaching fast: provably bn >= sqrt(2) a_max (module doc)
    else:
        d = ti.sqrt(d2)
        g = 4.0 * a * (d - d_s)
        if d <= d_s or g <= 0.0:
            bn = -3.0 * a
        else:
            sq = ti.sqrt(g)
            inv_d = 1.0 / d
            radial = q * inv_d
            w = cross(dp, dv) * inv_d
            h = ti.min(ti.max(radial + sq, -H_CLAMP), H_CLAMP)
            inv_c = 1.0 / state.caut[s]
            bn = h * h * h * inv_c + w * w * inv_d + 2.0 * a * radial / sq
    return vec2(bn, inv_d)


@ti.func
def add_line(state: ti.template(), s, program, dp, pair):
    """The agent's next neighbour (dp = p_i - p_j, its constraint `pair` = vec2(bn, 1/d)): its
    line n.u <= bn, n = -dp/d, stored as line program.n_lines when it can bind
    (bn < sqrt(2) a_max), and linear program 2's step on it taken at once. -> the Program after it.

    This is linear_program2(lines, s, n_lines, 2 a_max, u_star, False) step by step, bit for
    bit: after the box lines its optimum is the clamp of u* to the box (on them every product
    is by 0 or +-1 and every sum with 0 or +-a_max, so its arithmetic is exact and yields the
    exact projection, up to the sign of a zero), then each later line that the optimum violates
    gets linear program 1, here halfplane.linear_program1_box (the same answer, its doc)."""
    a = state.a_max[s]
    tol = state.cbc_tol[s] * a
    out = program
    bn = pair[0]
    if bn < 1.4142135623730951 * a:
        n = -dp * pair[1]
        line = ti.math.vec4(bn * n[0], bn * n[1], -n[1], n[0])
        state.lines[s, out.n_lines] = line
        if out.fail < 0:
            violation = det(line.zw, line.xy - out.u)
            if violation > 0.0:
                # the optimum violates the new line: the new optimum lies on it
                out.moved = True
                ok, u_new, sharp, partner = linear_program1_box(state.lines, s, out.n_lines, line,
                                                                a, out.u_star)
                if ok == 0:
                    out.fail = out.n_lines
                else:
                    out.u = u_new
                    out.last = out.n_lines
                    out.sharp = sharp
                    out.partner = partner
            elif violation >= -2.0 * tol:
                out.near += 1
        out.n_lines += 1
    return out


@ti.func
def start_program(state: ti.template(), s, u_star):
    """The Program on the box alone (lines 0-3, box_lines): its optimum the clamp of u*."""
    a = state.a_max[s]
    return Program(u_star=u_star, n_lines=BOX_LINES, u=ti.min(ti.max(u_star, -a), a), fail=-1,
                   near=0, moved=False, last=-1, sharp=False, partner=-1)


@ti.func
def surely_checked(state: ti.template(), s, program):
    """True when check_solution(program.u) would surely pass for linear program 2's optimum that
    never moved from the clamp of u* (feasible: no line violated).

    Each neighbour line's violation as add_line computes it, det(direction, point - u), and
    check_solution's n.u - bn are the same quantity, n.u - n.(bn n) (the line's point is bn n,
    its direction (-n_y, n_x)), in other rounding: they differ by a few ulps of 2 a_max, far
    below tol. So every line is feasible within tol, the lines check_solution finds active
    are among the `near` ones or the box sides within 2 tol, and when those are at most
    ACTIVE_MAX, KKT holds: u* - u is 0 (u* in the box: stationary) or lies along the clamped
    box sides, active with exactly zero residual, tried alone or as a pair."""
    a = state.a_max[s]
    tol = state.cbc_tol[s] * a
    u = program.u
    sides = 0
    for c in ti.static(range(2)):
        if u[c] - a >= -2.0 * tol:
            sides += 1
        if -u[c] - a >= -2.0 * tol:
            sides += 1
    return not program.moved and program.near + sides <= ACTIVE_MAX


@ti.func
def surely_kkt(state: ti.template(), s, program, tol):
    """True when check_solution(program.u) would surely pass for linear program 2's optimum that
    moved (f64 only; False otherwise, and then the check runs).

    Let f = program.last: u is linear program 1's answer on line f, u = p_f + t' d_f with t' in
    the interval that the box and lines 4 .. f-1 left (halfplane.linear_program1_box), and with
    `sharp` every one of them bounded it by its own crossing: a line i with denominator
    den = det(d_f, d_i), |den| > RVO_EPSILON, numerator num, has the exact residual
    den (t - num/den) at p_f + t d_f, and t' is on its side of fl(num/den). The stored lines'
    points have |q| <= 2 a_max (a line has |bn| < sqrt(2) a_max, else it was left out, and
    bn >= -2 a_max, else the agent brakes), so |num| <= 4 a_max, den is off by at most 2 eps,
    and round-off leaves residuals below 16 eps a_max / RVO_EPSILON = 1.8e-10 a_max in f64
    (the box sides: eps-small, slab_bounds); lines after f were not violated by u in add_line's
    test, which is n.u - bn in other rounding (surely_checked's doc). So every line other than f
    is feasible within tol when tol >= 3.6e-10 a_max (f32's eps is too large: never there).
    Line f: its residual r and single-line KKT terms are computed as check_solution computes
    them and must pass with half the tolerance (|r| <= tol/2, lambda >= -tol/2, residual
    <= tol/2), which covers any other rounding of the same expressions while
    16 eps (|g|_1 + 4 a_max) <= tol/2. Then check_solution finds every line feasible, at most
    n_lines <= ACTIVE_MAX active ones, f among them, and f alone settles KKT: it passes.
    Otherwise, where u was clamped to the bound of line m (program.partner, a box side or a
    neighbour line), the vertex of f and m: m's residual within tol/2 (active), and the
    two-line terms as check_solution computes them for the pair (lower line first), within
    tol/2, while 16 eps (|g|_1 + 4 a_max) <= tol/2 |cross(n_j, n_k)| (the multipliers' and the
    residual's round-off grow as 1/|cross|): check_solution then settles KKT with that pair."""
    a = state.a_max[s]
    ok = False
    if ti.static(state.is64):
        eps16 = 16.0 * 2.0 ** -52
        if program.sharp and program.last >= BOX_LINES and program.n_lines <= ACTIVE_MAX \
                and tol >= 3.6e-10 * a:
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
                        # the vertex with the line of the bound u was clamped to
                        nm, bm = normal_bound(state.lines[s, m])
                        if ti.abs(nm.dot(program.u) - bm) <= half:
                            nj, nk = nm, n  # as check_solution pairs them: lower line first
                            if m > program.last:
                                nj, nk = n, nm
                            dt = cross(nj, nk)
                            if err <= half * ti.abs(dt):
                                lj = cross(g, nk) / dt
                                lk = cross(nj, g) / dt
                                res2 = g - lj * nj - lk * nk
                                ok = lj >= -half and lk >= -half and res2.dot(res2) <= half * half
    return ok


@ti.func
def finish(state: ti.template(), s, i, program, brake):
    """F of agent i from add_line's Program on its lines 0 .. n_lines-1 (the box first) or its
    brake, with the self-check; sets state.cbc_flag[s, i] and counts the brake."""
    a = state.a_max[s]
    tol = state.cbc_tol[s] * a
    out = program.u
    flag = FLAG_SOLVED
    if brake:
        flag = FLAG_BRAKE
    elif tol < 0.0:
        flag = FLAG_OSQP
    elif program.n_lines == BOX_LINES:
        pass  # only the box: the projection is the componentwise clamp (exact, nothing to check)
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


@ti.func
def avoid(state: ti.template(), s, i, u_star):
    """F of agent i alone (each neighbour's constraint computed here)."""
    check_capacity(state.lines, ti.static(state.K) + 4)
    a = state.a_max[s]
    p = state.pos[s, i]
    v = state.vel[s, i]
    box_lines(state.lines, s, 0, a)
    program = start_program(state, s, u_star)
    brake = False
    for k in range(state.nbr_count[s, i]):
        j = state.nbr[s, i, k]
        dp = p - state.pos[s, j]
        pair = constraint(state, s, dp, v - state.vel[s, j])
        if pair[0] < -2.0 * a:
            brake = True  # no point of the box satisfies this constraint (or d <= D_s)
            break
        program = add_line(state, s, program, dp, pair)
    return finish(state, s, i, program, brake)


@ti.func
def pair_constraints(state: ti.template(), s):
    """Every neighbour pair's (bn, 1/d) of swarm s, computed once per pair, for avoid_paired: agent
    i's k-th neighbour's in state.cbc_pair[s, i, k]; lines 0-3 are made the box (the same for every
    agent of the swarm).

    Neighbour lists are symmetric and ascending, so agent i's neighbours below i come first in
    its list: going through the agents in index order, each pair (i, j), i < j, is met first at
    i, which fills its own slot k and j's next slot (cbc_pair_next[s, j], counting how many of
    j's slots are filled). The pair's values do not depend on which agent computes them
    (constraint's doc)."""
    K = ti.static(state.K)
    for i in range(state.N):
        state.cbc_pair_next[s, i] = 0
    for i in range(state.N):
        p = state.pos[s, i]
        v = state.vel[s, i]
        for k in range(state.cbc_pair_next[s, i], state.nbr_count[s, i]):
            # j > i (an overflowed list, nbr_need > K, breaks the symmetry: the chunk is redone).
            # No assert of it here: even compiled out (no debug mode) it made the whole step
            # 1.15x slower (its test is still built; benchmarks/README.md)
            j = state.nbr[s, i, k]
            e = constraint(state, s, p - state.pos[s, j], v - state.vel[s, j])
            state.cbc_pair[s, i, k] = e
            slot = state.cbc_pair_next[s, j]
            if slot < K:
                state.cbc_pair[s, j, slot] = e
                state.cbc_pair_next[s, j] = slot + 1
    box_lines(state.lines, s, 0, state.a_max[s])


@ti.func
def avoid_paired(state: ti.template(), s, i, u_star):
    """F of agent i, the same as avoid's, after pair_constraints(state, s): its lines are made from
    the pairs' (bn, 1/d) and its own dp exactly as avoid makes them."""
    check_capacity(state.lines, ti.static(state.K) + 4)
    a = state.a_max[s]
    p = state.pos[s, i]
    program = start_program(state, s, u_star)  # the box's lines are pair_constraints's
    brake = False
    for k in range(state.nbr_count[s, i]):
        e = state.cbc_pair[s, i, k]
        if e[0] < -2.0 * a:
            brake = True  # no point of the box satisfies this constraint (or d <= D_s)
            break
        program = add_line(state, s, program, p - state.pos[s, state.nbr[s, i, k]], e)
    return finish(state, s, i, program, brake)
