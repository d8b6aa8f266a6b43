"""CBC (SPEC 4 `cbc`): the in-kernel QP against OSQP and against its own KKT conditions.

Every comparison is of `tiring.control` outputs (after the usual 2-norm clip to a_max), or of the
in-kernel F before the clip (`cbc_stage.kernel_solve`) for the KKT checks. The constraints used by
the checks here are built from SPEC's formula as written (-dp . u <= b), independently of both
solvers, and a test-local OSQP problem is solved from them as a third opinion.
"""
import pathlib

import numpy as np
import pytest
from scipy import sparse
from scipy.optimize import brentq, linprog, nnls

import tiring
from tiring import cbc_qp, cbc_stage, reference
from tiring.params import Params, cbc_safety_bound

A_MAX = 0.6
TOL_AGREE = 1e-6  # relative to a_max
N_CRAFT = 6  # agent 0 plus up to 5 crafted neighbours (the rest far away)
B_CRAFT = 300  # every crafted batch is padded to this size: one compiled shape
N_REAL = 20
B_REAL = 60


def unit(t):
    return np.array([np.cos(t), np.sin(t)])


# ------------------------------------------------------------------------------------------
# independent references


def literal_constraints(pos, vel, i, p):
    """Agent i's constraints from SPEC's formula: rows -dp, bounds b; brake if a neighbour has
    d <= D_s."""
    d_s, a, c = 2.1 * p.radius, p.a_max, p.cautiousness
    rows, bounds, brake = [], [], False
    for j in range(pos.shape[0]):
        if j == i:
            continue
        dp, dv = pos[i] - pos[j], vel[i] - vel[j]
        d = np.sqrt(dp @ dp)
        if d > p.sensing:
            continue
        if d <= d_s:
            brake = True
            continue
        root = np.sqrt(4 * a * (d - d_s))
        h = dp @ dv / d + root
        b = d * h ** 3 / c + dv @ dv - (dp @ dv) ** 2 / d ** 2 + 2 * a * (dp @ dv) / root
        rows.append(-dp)
        bounds.append(b)
    return np.array(rows).reshape(-1, 2), np.array(bounds), brake


def normalised(rows, bounds, a):
    """Unit rows and their bounds, box rows appended."""
    norm = np.linalg.norm(rows, axis=1) if len(rows) else np.zeros(0)
    n = np.vstack([rows / norm[:, None] if len(rows) else np.zeros((0, 2)),
                   [[1, 0], [0, 1], [-1, 0], [0, -1]]])
    bn = np.concatenate([bounds / norm if len(rows) else [], [a] * 4])
    return n, bn


def osqp_reference(ustar, rows, bounds, a):
    """A test-local OSQP solve of SPEC's QP (tight tolerances, polished); None if infeasible."""
    import osqp

    n, bn = normalised(rows, bounds, a)
    m = len(bn)
    A = sparse.csc_matrix((n.T.ravel(), np.tile(np.arange(m), 2), [0, m, 2 * m]), shape=(m, 2))
    prob = osqp.OSQP(algebra="builtin")
    with cbc_qp.stdout_silenced():
        prob.setup(sparse.csc_matrix(np.eye(2)), -ustar, A,
                   np.full(len(bn), -np.inf), np.minimum(bn, 1e30), verbose=False,
                   eps_abs=1e-12, eps_rel=1e-12, eps_prim_inf=1e-10, max_iter=400000,
                   polishing=True, polish_refine_iter=20)
        res = prob.solve(raise_error=False)
    if res.info.status_val in (osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE,
                               osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE_INACCURATE):
        return None
    return np.array(res.x)


def min_max_violation(rows, bounds, a):
    """min over the box of the largest constraint violation (LP, HiGHS); > 0: infeasible."""
    n, bn = normalised(rows, bounds, a)
    n, bn = n[:-4], bn[:-4]
    if len(n) == 0:
        return -np.inf
    A_ub = np.hstack([n, -np.ones((len(n), 1))])
    res = linprog([0, 0, 1], A_ub=A_ub, b_ub=np.maximum(bn, -1e12),
                  bounds=[(-a, a), (-a, a), (None, None)], method="highs")
    return res.fun


def assert_kkt(F, ustar, rows, bounds, a, tol=1e-8):
    """F is feasible and stationary for min |u - u*|^2 (NNLS on the active constraints)."""
    n, bn = normalised(rows, bounds, a)
    scale = np.maximum(1.0, np.abs(bn) / a) * a
    viol = n @ F - bn
    assert np.all(viol <= tol * scale), (viol.max(), F)
    active = viol >= -1e3 * tol * scale
    g = ustar - F
    if not active.any():
        assert np.linalg.norm(g) <= tol * a
        return
    lam, res = nnls(n[active].T, g)
    assert res <= tol * a, (res, F, ustar)


# ------------------------------------------------------------------------------------------
# crafted QPs: agent 0 at the origin, neighbour k at distance d_k along the unit normal n_k with
# a radial relative velocity that makes its normalised constraint exactly n_k . u <= bn_k


def bn_of(sigma, w, d, d_s, a, c):
    """The normalised bound for dv = sigma dp/d + w R90(dp/d) at distance d."""
    root = np.sqrt(4 * a * (d - d_s))
    return (sigma + root) ** 3 / c + w * w / d + 2 * a * sigma / root


def craft(normals, bns, ustar, p, dists, rng, tangential=None):
    N, d_s, a, c = p.n_agents, 2.1 * p.radius, p.a_max, p.cautiousness
    pos = np.zeros((N, 2))
    vel = np.zeros((N, 2))
    vel[0] = rng.normal(0, 0.1, 2)
    tangential = np.zeros(len(normals)) if tangential is None else tangential
    for k, (n, b, d, w) in enumerate(zip(normals, bns, dists, tangential)):
        n = np.asarray(n, float) / np.linalg.norm(n)
        f = lambda s: bn_of(s, w, d, d_s, a, c) - b  # noqa: E731
        lo, hi = -1.0, 1.0
        while f(lo) > 0:
            lo *= 2
        while f(hi) < 0:
            hi *= 2
        sigma = brentq(f, lo, hi, xtol=1e-16, rtol=1e-15, maxiter=500)
        pos[k + 1] = d * n
        # dp = -d n: dv = sigma dp/d + w R90(dp/d) = -sigma n - w R90(n)
        vel[k + 1] = vel[0] + sigma * n + w * np.array([-n[1], n[0]])
    for k in range(len(normals) + 1, N):
        pos[k] = (50.0 + 10 * k, 50.0)
    us = np.vstack([ustar, rng.normal(0, 0.3, (N - 1, 2))])
    return pos, vel, us


def crafted_batch(rng, p):
    """(pos, vel, ustar, kind) for B_CRAFT swarms, 100 per kind."""
    a = p.a_max
    out = []
    kinds = ["inactive", "one", "vertex", "box", "box_line", "parallel", "infeasible",
             "triangle", "h_negative"]
    per = B_CRAFT // len(kinds)
    for kind in kinds:
        for _ in range(per):
            t = rng.uniform(0, 2 * np.pi)
            if kind == "inactive":
                normals = [unit(t + g) for g in rng.uniform(0, 2 * np.pi, 3)]
                ustar = rng.normal(0, 0.1, 2)
                bns = [n @ ustar + rng.uniform(0.01, 1.5 * a) for n in normals]
            elif kind == "one":
                normals = [unit(t), unit(t + np.pi)]
                b0 = rng.uniform(-0.5, 0.5) * a
                bns = [b0, -b0 + rng.uniform(0.2, 1.0) * a]
                ustar = unit(t) * (b0 + rng.uniform(0.05, 0.5) * a) \
                    + rng.uniform(-0.3, 0.3) * a * unit(t + np.pi / 2)
            elif kind == "vertex":
                g = rng.uniform(0.2, 2.5)
                normals = [unit(t), unit(t + g)]
                bns = list(rng.uniform(-0.4, 0.4, 2) * a)
                ustar = (unit(t) + unit(t + g)) * rng.uniform(0.7, 1.2) * a
            elif kind == "box":
                normals = [unit(t)]
                bns = [rng.uniform(1.42, 2.0) * a]
                ustar = rng.uniform(1.1, 3.0) * a * unit(rng.uniform(0, 2 * np.pi))
            elif kind == "box_line":
                normals = [unit(t)]
                bns = [rng.uniform(-0.5, 0.5) * a]
                ustar = unit(t) * 3 * a + rng.normal(0, 0.5 * a, 2)
            elif kind == "parallel":
                eps = 10 ** rng.uniform(-9, -3)
                normals = [unit(t), unit(t + eps)]
                b0 = rng.uniform(-0.5, 0.5) * a
                bns = [b0, b0 + rng.normal(0, 1e-6) * a]
                ustar = unit(t) * (b0 + rng.uniform(0.1, 0.8) * a) \
                    + rng.normal(0, 0.3) * a * unit(t + np.pi / 2)
            elif kind == "infeasible":
                normals = [unit(t), unit(t + np.pi)]  # a slab of negative width
                bns = [rng.uniform(-0.6, 0.0) * a, rng.uniform(-0.6, -0.1) * a]
                ustar = rng.normal(0, 0.5 * a, 2)
            elif kind == "triangle":
                normals = [unit(t), unit(t + 2.1), unit(t + 4.2)]
                bns = list(rng.uniform(-0.5, -0.05, 3) * a)
                ustar = rng.normal(0, 0.5 * a, 2)
            else:  # h_negative: approaching with h < 0, feasible thanks to a tangential speed
                normals = [unit(t)]
                d = rng.uniform(0.3, 0.9)
                w = [np.sqrt(2.5 * a * d) * rng.choice([-1, 1])]  # w^2/d = 2.5 a
                # h < 0 iff bn < bn(sigma = -root) = w^2/d - 2 a = 0.5 a
                bns = [rng.uniform(-0.3, 0.4) * a]
                ustar = unit(t) * (bns[0] + rng.uniform(0.1, 0.5) * a) \
                    + rng.uniform(-0.3, 0.3) * a * unit(t + np.pi / 2)
                pos, vel, us = craft(normals, bns, ustar, p, [d], rng, tangential=w)
                out.append((pos, vel, us, kind))
                continue
            dists = rng.uniform(0.3, 0.9, len(normals))
            pos, vel, us = craft(normals, bns, ustar, p, dists, rng)
            out.append((pos, vel, us, kind))
    while len(out) < B_CRAFT:
        out.append(out[-1])
    pos, vel, us, kinds = zip(*out)
    return np.array(pos), np.array(vel), np.array(us), list(kinds)


# ------------------------------------------------------------------------------------------
# whole runs (module fixtures: compiled once, shared)

RUN_STEPS = 2000
RUN_CAUT = (1.0, 100.0)  # c_r = 1: constraints bind in ~6% of agent-steps; c_r = 100: ~34% and brakes
RECORD = 10


def run_params(solver, steps=RUN_STEPS):
    return [Params(algorithm="cbc", radius=0.1, sensing=1.0, cautiousness=c, cbc_solver=solver,
                   t_end=steps * 0.015, window=0.015) for c in RUN_CAUT]


@pytest.fixture(scope="module")
def runs():
    return {solver: tiring.run_batch(run_params(solver), [0, 1], record_every=RECORD)
            for solver in ("kernel", "osqp")}


def real_states(runs, rng):
    """B_REAL states from the recorded runs, with u* from SPEC 2.2 (delayed positions taken from
    the nearest earlier record) scaled by a random factor so that more constraints bind."""
    out = runs["kernel"]
    P, V = out["positions"], out["velocities"]
    D = int(out["delay_steps"][0]) // RECORD
    p0 = run_params("kernel")[0]
    pos, vel, us = [], [], []
    for _ in range(B_REAL):
        s = rng.integers(2)
        k = rng.integers(1, P.shape[1])
        pos.append(P[s, k])
        vel.append(V[s, k])
        u = reference.desired(P[s, k][None], V[s, k][None], P[s, max(k - D, 0)][None],
                              p0.alpha, p0.beta, p0.v0)[0]
        us.append(u * rng.uniform(0.5, 30.0) + rng.normal(0, 0.05, u.shape))
    return np.array(pos), np.array(vel), np.array(us)


# ------------------------------------------------------------------------------------------
# tests


def check_batch(p, pos, vel, us, kinds=None):
    """kernel vs OSQP stage vs test-local OSQP; KKT of the in-kernel F; brakes on both sides.
    Returns counts of outcomes."""
    a = p.a_max
    uk = tiring.control(p, pos, vel, us)
    uo = tiring.control(p.replace(cbc_solver="osqp"), pos, vel, us)
    F, flag, _ = cbc_stage.kernel_solve(p, pos, vel, us)
    assert np.all(np.isfinite(uk))
    diff = np.abs(uk - uo).max(axis=-1)
    assert diff.max() <= TOL_AGREE * a, (diff.max(), np.unravel_index(diff.argmax(), diff.shape))
    stats = {"qps": 0, "active": 0, "brake": 0, "fallback": int(np.sum(flag == 1)),
             "worst": float(diff.max())}
    B, N = pos.shape[:2]
    for s in range(B):
        for i in range(N):
            rows, bounds, pre = literal_constraints(pos[s], vel[s], i, p)
            stats["qps"] += 1
            ref = None if pre else osqp_reference(us[s, i], rows, bounds, a)
            if pre or ref is None or flag[s, i] == 2:
                # a brake: on both sides, and justified (a neighbour too close, or infeasible:
                # the test-local OSQP and an LP of the least largest violation agree)
                stats["brake"] += 1
                where = (s, i, kinds[s] if kinds else "")
                assert flag[s, i] in (1, 2), where  # decided by the kernel's certificate or OSQP
                brake = reference.clip(-vel[s, i], a)
                np.testing.assert_allclose(uk[s, i], brake, atol=1e-15)
                np.testing.assert_allclose(uo[s, i], brake, atol=1e-15)
                if not pre:
                    assert ref is None, where
                    assert min_max_violation(rows, bounds, a) > (1e-10 if flag[s, i] == 2 else -1e-9), where
                continue
            local = np.abs(uk[s, i] - reference.clip(ref, a)).max()
            assert local <= TOL_AGREE * a, (local, s, i, kinds[s] if kinds else "")
            stats["worst"] = max(stats["worst"], local, diff[s, i])
            if flag[s, i] == 0:
                assert_kkt(F[s, i], us[s, i], rows, bounds, a)
                if np.abs(F[s, i] - np.clip(us[s, i], -a, a)).max() > 1e-12:
                    stats["active"] += 1
    return stats


def test_crafted_qps_agree_with_osqp_and_satisfy_kkt():
    rng = np.random.default_rng(5)
    p = Params(algorithm="cbc", n_agents=N_CRAFT, radius=0.05, sensing=1.0, cautiousness=1.0,
               a_max=A_MAX)
    pos, vel, us, kinds = crafted_batch(rng, p)
    stats = check_batch(p, pos, vel, us, kinds)
    assert stats["qps"] >= 1500
    # the crafted agent 0 shows the structure it was built for
    uk = tiring.control(p, pos, vel, us)
    F, flag, _ = cbc_stage.kernel_solve(p, pos, vel, us)
    kinds = np.array(kinds)
    a = A_MAX
    for kind in ("infeasible", "triangle"):
        sel = kinds == kind
        assert np.all(flag[sel, 0] == 2), kind  # brakes
    for kind in ("inactive", "box"):
        sel = kinds == kind
        np.testing.assert_allclose(F[sel, 0], np.clip(us[sel, 0], -a, a), atol=1e-15)
    at_vertex = []
    for s in np.nonzero(kinds == "vertex")[0]:
        rows, bounds, _ = literal_constraints(pos[s], vel[s], 0, p)
        n, bn = normalised(rows, bounds, a)
        at_vertex.append(np.sum(np.abs(n @ F[s, 0] - bn) < 1e-9) >= 2)
    assert np.mean(at_vertex) > 0.5  # two lines (or a line and a box side) active
    for kind in ("one", "box_line", "h_negative", "parallel"):
        sel = np.nonzero(kinds == kind)[0]
        moved = np.abs(F[sel, 0] - np.clip(us[sel, 0], -a, a)).max(axis=-1) > 1e-9
        assert moved.mean() > 0.9, kind  # the constraint binds
    h_neg = np.nonzero(kinds == "h_negative")[0]
    for s in h_neg:
        dp, dv = pos[s, 0] - pos[s, 1], vel[s, 0] - vel[s, 1]
        d = np.linalg.norm(dp)
        assert dp @ dv / d + np.sqrt(4 * a * (d - 2.1 * p.radius)) < 0  # h < 0 indeed
    assert np.all(np.abs(uk) <= a + 1e-15)


def test_real_states_agree_with_osqp(runs):
    rng = np.random.default_rng(7)
    p = Params(algorithm="cbc", n_agents=N_REAL, radius=0.1, sensing=1.0, cautiousness=1.0,
               a_max=A_MAX)
    pos, vel, us = real_states(runs, rng)
    stats = check_batch(p, pos, vel, us)
    assert stats["qps"] >= 1000
    assert stats["active"] >= 10  # some QPs with binding constraints (c_r = 1: few)
    # the same states, more cautious (more constraints bind, some brakes)
    stats = check_batch(p.replace(cautiousness=100.0), pos, vel, us)
    assert stats["active"] >= 100 and stats["brake"] >= 1


def dense_states(rng):
    """B_REAL clumps of N_REAL agents in [-0.9, 0.9]^2, at least 0.12 apart (most of them within
    sensing 1 of each other), velocities N(0, 0.3): positions and velocities [B_REAL, N_REAL, 2]."""
    pos = np.empty((B_REAL, N_REAL, 2))
    for s in range(B_REAL):
        k = 0
        while k < N_REAL:
            x = rng.uniform(-0.9, 0.9, 2)
            if k == 0 or np.min(np.linalg.norm(pos[s, :k] - x, axis=1)) > 0.12:
                pos[s, k] = x
                k += 1
    return pos, rng.normal(0, 0.3, (B_REAL, N_REAL, 2))


def test_pair_constraints_give_the_agent_alone_answer(runs):
    """The step's solver (each pair's constraint computed once, avoid_paired) and the method's
    avoid for one agent alone (its own constraints) give the same F and flag, bit for bit, on
    real states with binding constraints and brakes."""
    import taichi as ti
    from tiring.kernels.avoid import cbc

    @ti.kernel
    def alone(state: ti.template()):
        for s in range(state.S):
            for i in range(state.N):
                state.u[s, i] = cbc.avoid(state, s, i, state.ustar[s, i])

    rng = np.random.default_rng(8)
    pos, vel, us = real_states(runs, rng)
    for c in (1.0, 100.0):
        p = Params(algorithm="cbc", n_agents=N_REAL, radius=0.1, sensing=1.0, cautiousness=c,
                   a_max=A_MAX)
        F, flag, state = cbc_stage.kernel_solve(p, pos, vel, us)
        alone(state)  # on the same state and neighbour lists
        B = pos.shape[0]
        assert np.array_equal(state.u.to_numpy()[:B], F)
        assert np.array_equal(state.cbc_flag.to_numpy()[:B], flag)
        assert np.any(flag == 2) == (c == 100.0)  # brakes among them at c_r = 100
        assert np.any(np.abs(F - np.clip(us, -A_MAX, A_MAX)).max(axis=-1) > 1e-9)  # lines bind


def _shortcut_decisions(cases, monkeypatch):
    """For each case name -> (positions, velocities, u*, c_r, tolerance): avoid's steps for
    every agent (each neighbour's constraint, its line and linear program 2's step), then, for
    the solutions with neighbour lines, the decisions on them as int rows [surely_checked,
    surely_kkt, check_solution, clamped to a partner line, moved] (1 = True)."""
    import taichi as ti
    from tiring.kernels.avoid import cbc

    @ti.kernel
    def decide(state: ti.template(), out: ti.types.ndarray()):
        for s in range(state.S):
            for i in range(state.N):
                a = state.a_max[s]
                cbc.box_lines(state.lines, s, 0, a)
                program = cbc.start_program(state, s, state.ustar[s, i])
                brake = False
                for k in range(state.nbr_count[s, i]):
                    j = state.nbr[s, i, k]
                    dp = state.pos[s, i] - state.pos[s, j]
                    pair = cbc.constraint(state, s, dp, state.vel[s, i] - state.vel[s, j])
                    if pair[0] < -2.0 * a:
                        brake = True
                    elif not brake:
                        program = cbc.add_line(state, s, program, dp, pair)
                out[s, i, 0] = -1
                if not brake and program.fail < 0 and program.n_lines > 4:
                    tol = state.cbc_tol[s] * a
                    out[s, i, 0] = 1 if cbc.surely_checked(state, s, program) else 0
                    out[s, i, 1] = 1 if cbc.surely_kkt(state, s, program, tol) else 0
                    full = cbc.check_solution(state, s, program.n_lines, program.u, state.ustar[s, i],
                                              tol)
                    out[s, i, 2] = 1 if full else 0
                    out[s, i, 3] = 1 if program.partner >= 0 else 0
                    out[s, i, 4] = 1 if program.moved else 0

    got = {}
    for name, (P, V, U, c, tol) in cases.items():
        p = Params(algorithm="cbc", n_agents=N_REAL, radius=0.05, sensing=1.0, cautiousness=c,
                   a_max=A_MAX)
        monkeypatch.setattr(cbc_stage, "CHECK_TOLERANCE", {"f64": tol, "f32": tol})
        _, _, state = cbc_stage.kernel_solve(p, P, V, U)
        out = np.zeros(state.cbc_flag.shape + (5,), dtype=np.int32)
        decide(state, out)
        out = out[: P.shape[0]].reshape(-1, 5)
        got[name] = out[out[:, 0] >= 0]
    return got


def test_check_shortcut_only_where_the_check_passes(runs, monkeypatch):
    """surely_checked (the solver skips check_solution when linear program 2 never moved from the
    clamp of u* and few lines are near) is True only where check_solution passes; with a loose
    tolerance (many lines within tol) it declines and the check does fail there (too many active
    lines), so the flags stay those of the full check."""
    rng = np.random.default_rng(9)
    pos, vel, us = real_states(runs, rng)
    dense_pos, dense_vel = dense_states(rng)
    # (u*, c_r, tolerance): mostly inside the box and feasible / many lines, all of them "near"
    cases = {"real": (pos, vel, us / 10.0, 1.0, 1e-9),
             "dense, loose tolerance": (dense_pos, dense_vel, np.zeros_like(dense_pos), 1e5, 10.0)}
    counts = {}
    for name, out in _shortcut_decisions(cases, monkeypatch).items():
        sure, full = out[:, 0], out[:, 2]
        assert np.all(full[sure == 1] == 1), name
        counts[name] = (int(np.sum(sure == 1)), int(np.sum((sure == 0) & (full == 0))))
    assert counts["real"][0] >= 100, counts  # the shortcut is taken
    assert counts["dense, loose tolerance"][1] >= 10, counts  # declined where the check fails


def test_random_dense_states_large_a_max():
    """Clumps (many neighbours) with a_max so large that the clip never acts: the barrier is loose
    (h ~ sqrt(4 a_max d)), so c_r = 1e5 and large u* make constraints bind."""
    rng = np.random.default_rng(11)
    p = Params(algorithm="cbc", n_agents=N_REAL, radius=0.05, sensing=1.0, cautiousness=1e5,
               a_max=1e3)
    pos, vel = dense_states(rng)
    us = rng.normal(0, 30.0, (B_REAL, N_REAL, 2))
    stats = check_batch(p, pos, vel, us)
    assert stats["active"] >= 100


def test_fallback_finishes_a_failed_check_with_osqp():
    """Two lines at 4e-6 rad (inside RVO2's 1e-5 parallel threshold) crossing inside the box: the
    shared linear program ignores one of them, the self-check notices, OSQP finishes the agent."""
    p = Params(algorithm="cbc", n_agents=N_CRAFT, radius=0.05, sensing=1.0, cautiousness=1.0,
               a_max=A_MAX)
    rng = np.random.default_rng(0)
    t, eps, b0, db = 0.6874480615859117, 3.9837247167493675e-06, 0.18301189146990599, 5.884961e-07
    pos, vel, us = craft([unit(t), unit(t + eps)], [b0, b0 + db], np.array([0.02251638, 0.39696951]),
                         p, [0.5, 0.6], rng)
    pad = lambda x: np.repeat(x[None], B_CRAFT, axis=0)  # noqa: E731
    pos, vel, us = pad(pos), pad(vel), pad(us)
    F, flag, _ = cbc_stage.kernel_solve(p, pos, vel, us)
    assert flag[0, 0] == 1
    uk = tiring.control(p, pos, vel, us)
    rows, bounds, _ = literal_constraints(pos[0], vel[0], 0, p)
    ref = osqp_reference(us[0, 0], rows, bounds, A_MAX)
    assert np.abs(F[0, 0] - ref).max() > 1e-8  # the unchecked in-kernel answer was off
    np.testing.assert_allclose(uk[0, 0], ref, atol=1e-10)
    assert_kkt(uk[0, 0], us[0, 0], rows, bounds, A_MAX)


def three_agents(pos, vel, ustar, B=B_CRAFT):
    """Three agents embedded in the shape [B, N_CRAFT] (the rest far away)."""
    P = np.zeros((B, N_CRAFT, 2))
    P[:, 3:] = [[50.0 + 10 * k, 50.0] for k in range(N_CRAFT - 3)]
    V = np.zeros_like(P)
    U = np.zeros_like(P)
    P[:, :3], V[:, :3], U[:, :3] = pos, vel, ustar
    return P, V, U


CR_POS = np.array([[0.0, 0.0], [0.5, 0.0], [0.0, 0.7]])
CR_USTAR = np.array([[0.3, 0.1], [-0.2, 0.9], [2.0, -0.1]])
CR_SEPARATING = np.array([[0.0, 0.0], [0.2, 0.0], [0.0, 0.3]])  # h > 0 for both pairs
CR_APPROACHING = np.array([[0.0, 0.0], [-2.0, 0.0], [0.0, 0.0]])  # h < 0 for the pair (0, 1)


def check_range_ends(precision, shape):
    a = A_MAX
    p = Params(algorithm="cbc", n_agents=N_CRAFT, radius=0.05, sensing=1.0, a_max=a,
               cautiousness=1e-5)
    for scale in (1.0, 1e12):  # 1e12: h^3/c_r would overflow f32 unless handled
        P, V, U = shape(CR_POS, CR_SEPARATING * scale, CR_USTAR)
        u = tiring.control(p, P, V, U, precision=precision)
        assert np.all(np.isfinite(u))
        # separating at c_r = 1e-5: h^3/c_r is huge, every constraint inactive, F = box(u*)
        np.testing.assert_allclose(u[:, :3], reference.clip(np.clip(U[:, :3], -a, a), a),
                                   atol=1e-6)
        # approaching with h < 0: -h^3/c_r is huge, agents 0 and 1 brake
        P, V, U = shape(CR_POS, CR_APPROACHING * scale, CR_USTAR)
        u = tiring.control(p, P, V, U, precision=precision)
        assert np.all(np.isfinite(u))
        np.testing.assert_allclose(u[:, 1], reference.clip(-V[:, 1], a), rtol=1e-6)
        np.testing.assert_allclose(u[:, 0], reference.clip(-V[:, 0], a), atol=1e-6)


def test_cautiousness_range_ends_and_negative_h():
    check_range_ends("f64", three_agents)
    # both ends over random states: the formula (h < 0 included) against OSQP and KKT
    rng = np.random.default_rng(3)
    for caut in (1e-5, 1e5):
        p = Params(algorithm="cbc", n_agents=N_CRAFT, radius=0.05, sensing=1.0, cautiousness=caut,
                   a_max=A_MAX)
        pos = rng.uniform(-0.5, 0.5, (B_CRAFT, N_CRAFT, 2))
        vel = rng.normal(0, 0.3, (B_CRAFT, N_CRAFT, 2))
        us = rng.normal(0, 0.4, (B_CRAFT, N_CRAFT, 2))
        stats = check_batch(p, pos, vel, us)
        assert stats["brake"] >= 100  # h < 0 without enough tangential speed: infeasible
        if caut == 1e5:
            assert stats["active"] >= 50


def test_whole_runs_agree(runs):
    k, o = runs["kernel"], runs["osqp"]
    assert k["positions"].shape == (2, RUN_STEPS // RECORD + 1, 20, 2)
    dp = np.abs(k["positions"] - o["positions"]).max()
    dv = np.abs(k["velocities"] - o["velocities"]).max()
    assert dp <= 1e-6 and dv <= 1e-6, (dp, dv)
    np.testing.assert_array_equal(k["brakes"], o["brakes"])
    assert k["brakes"][1] > 0  # c_r = 100 brakes
    np.testing.assert_array_equal(k["collisions"], o["collisions"])
    assert o["osqp_solves"] > 0 and k["fallbacks"].sum() <= 2 * 20 * RUN_STEPS * 1e-3
    np.testing.assert_array_equal(k["cbc_safe"], [False, False])


def test_forced_fallback_is_the_osqp_stage(runs, monkeypatch):
    """With the check tolerance negative every QP goes to OSQP: the run is the OSQP stage."""
    monkeypatch.setattr(cbc_stage, "CHECK_TOLERANCE", {"f64": -1.0, "f32": -1.0})
    steps = 300
    out = tiring.run_batch(run_params("kernel", steps), [0, 1], record_every=RECORD)
    T = steps // RECORD + 1
    o = runs["osqp"]
    np.testing.assert_allclose(out["positions"], o["positions"][:, :T], atol=1e-12, rtol=0)
    np.testing.assert_allclose(out["velocities"], o["velocities"][:, :T], atol=1e-12, rtol=0)
    agent_steps = steps * 20
    assert np.all(out["fallbacks"] <= agent_steps)
    assert np.all(out["fallbacks"] >= agent_steps - out["brakes"])


def test_osqp_worker_same_bits(monkeypatch):
    """Held agents answered in child processes (tiring.osqp_worker, three lanes), their swarms
    lagging behind the chunks while the answers are out, end as the in-process answers do, bit
    for bit.
    Every QP is sent (negative tolerance) and the chunks are short, so swarms do lag."""
    from tiring import engine

    monkeypatch.setattr(cbc_stage, "CHECK_TOLERANCE", {"f64": -1.0, "f32": -1.0})
    monkeypatch.setattr(engine, "CHUNK_MAX", 16)
    lagging = []
    advance = cbc_stage.CBCStage.advance_steps

    def counted(self, *args):
        yield from advance(self, *args)
        lagging.append(len(self.waiting))

    monkeypatch.setattr(cbc_stage.CBCStage, "advance_steps", counted)
    monkeypatch.setattr(cbc_stage, "osqp_lanes", lambda: 3)  # swarm s in child s % 3
    params = run_params("kernel", 160)
    out = {}
    for child in (False, True):
        monkeypatch.setattr(cbc_stage, "OSQP_IN_CHILD", child)
        lagging.clear()
        out[child] = tiring.run_batch(params, [0, 1])
        assert (max(lagging) > 0) == child, lagging
        assert lagging[-1] == 0  # the last chunk waits for every answer
    for key in ("lam", "fatness", "tangentness", "ring_radius", "speed", "min_distance",
                "collisions", "brakes", "fallbacks", "osqp_solves", "osqp_inaccurate"):
        np.testing.assert_array_equal(out[True][key], out[False][key], err_msg=key)
    assert out[True]["fallbacks"].sum() >= 2 * 20 * 160 - out[True]["brakes"].sum()


def test_safety_bound():
    # defaults a_max = 0.6, v_max = 0.24: (cbrt(4 c a) + 0.48)^2 / 2.4 + 2.1 r
    def bound(r, c):
        return 2.1 * r + (np.cbrt(4 * c * 0.6) + 0.48) ** 2 / 2.4

    assert abs(bound(0, 1) - 1.37854) < 1e-4 and abs(bound(0, 1e-5) - 0.10787) < 1e-4
    for r, c in [(0.0, 1.0), (0.0, 1e-5), (0.1, 1e-3), (0.25, 1e5)]:
        b = bound(r, c)
        assert cbc_safety_bound(b * (1 + 1e-9), r, c)
        assert not cbc_safety_bound(b * (1 - 1e-9), r, c)
    assert cbc_safety_bound(1.0, 0.0, 1e-5) and not cbc_safety_bound(1.0, 0.0, 1.0)
    # a_max and v0 enter as in the paper
    assert cbc_safety_bound(2.1 * 0.1 + (np.cbrt(4 * 2.0) + 4 * 0.2) ** 2 / 8.0 + 1e-9, 0.1, 1.0,
                            a_max=2.0, v0=0.2)
    swarm_params = [Params(algorithm="cbc", sensing=l, radius=0.05, cautiousness=c)
             for l in (0.2, 1.0) for c in (1e-5, 1.0)]
    np.testing.assert_array_equal(cbc_stage.safety_bound_ok(swarm_params), [False, False, True, False])
    assert tiring.cbc_safety_bound is cbc_safety_bound


def test_f32_range_ends():
    """f32 (last: it restarts Taichi): no overflow at c_r = 1e-5, same brakes and clamps."""
    check_range_ends("f32", lambda p, v, u: three_agents(p, v, u, B=2))


def test_kkt_shortcut_only_where_the_check_passes(runs, monkeypatch):
    """surely_kkt (the solver skips check_solution when linear program 2's last move put u on a
    line, or the vertex of it and the line it was clamped to, that settles KKT with margins) is
    True only where check_solution passes, on real and dense states whose u* is pushed out of
    the polygon so that programs move; it is taken there, and declined at a tolerance below its
    round-off bound (tol < 3.6e-10 a_max), where check_solution still decides."""
    rng = np.random.default_rng(23)
    pos, vel, us = real_states(runs, rng)
    dense_pos, dense_vel = dense_states(rng)
    dense_us = rng.normal(0, 2.0 * A_MAX, dense_pos.shape)
    cases = {"real": (pos, vel, us * 20.0, 1.0, 1e-9),
             "dense": (dense_pos, dense_vel, dense_us, 5.0, 1e-9),
             "dense, tight tolerance": (dense_pos, dense_vel, dense_us, 5.0, 1e-11)}
    counts = {}
    for name, out in _shortcut_decisions(cases, monkeypatch).items():
        sure, full, vertex, moved = out[:, 1], out[:, 2], out[:, 3], out[:, 4]
        assert np.all(full[sure == 1] == 1), name
        assert np.all(moved[sure == 1] == 1), name
        counts[name] = (int(np.sum(sure == 1)), int(np.sum((sure == 1) & (vertex == 1))),
                        int(np.sum((moved == 1) & (full == 1))))
    assert counts["real"][0] >= 20 and counts["dense"][0] >= 100, counts  # the shortcut is taken
    assert counts["dense"][1] >= 10, counts  # at vertices too
    assert counts["dense, tight tolerance"][0] == 0, counts  # declined below its bound


def test_non_finite_state_stops_the_held_swarm_loop():
    """A swarm whose state overflows stops moving without holding; CBC's launch loop must leave
    it to the engine's check (and not relaunch it forever) while the others finish."""
    from tiring import plugins, registry

    plugins.load_file(pathlib.Path(__file__).parent / "data" / "plugin_core" / "blowup.py")
    p = Params(algorithm="cbc", rule="blowup", n_agents=3, a_max=1e308, t_end=3.0, window=0.5)
    try:
        with np.errstate(all="ignore"), pytest.raises(tiring.SimulationError,
                                                      match=r"swarm 1 \(seed 9\) at step"):
            tiring.simulate(p, [8, 9, 10])
    finally:
        registry.unregister("blowup")
