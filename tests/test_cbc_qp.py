"""CBC's QP on the host (tiring.cbc_qp): the constraints against SPEC's formula written per pair,
AgentQP and OSQPStage against a test-local OSQP problem (test_cbc.osqp_reference) and an exact
enumeration of the 2-D QP's candidates."""
import itertools
import subprocess
import sys

import numpy as np

from tiring import cbc_qp
from test_cbc import osqp_reference  # the test-local OSQP problem, set up from scratch

A_MAX = 0.6


def spec_constraint(p_i, p_j, v_i, v_j, radius, caut, a):
    """SPEC 4 `cbc` for one pair: (row -dp, bound b), or None when d <= D_s (brake)."""
    d_s = 2.1 * radius
    dp, dv = p_i - p_j, v_i - v_j
    d = np.sqrt(dp @ dp)
    if d <= d_s:
        return None
    root = np.sqrt(4 * a * (d - d_s))
    h = dp @ dv / d + root
    b = d * h ** 3 / caut + dv @ dv - (dp @ dv) ** 2 / d ** 2 + 2 * a * (dp @ dv) / root
    return -dp, b


def exact_projection(ustar, n, bn, a):
    """argmin |u - u*| over {n.u <= bn} and the box, by enumerating the candidates of a 2-D QP
    (u* itself, its projection on each line, each pair of lines' crossing); None if empty."""
    n = np.vstack([n, [[1, 0], [0, 1], [-1, 0], [0, -1]]])
    bn = np.concatenate([bn, [a] * 4])
    cands = [ustar] + [ustar - (k @ ustar - b) * k for k, b in zip(n, bn)]
    for (k1, b1), (k2, b2) in itertools.combinations(zip(n, bn), 2):
        M = np.array([k1, k2])
        if abs(np.linalg.det(M)) > 1e-12:
            cands.append(np.linalg.solve(M, [b1, b2]))
    ok = [c for c in cands if np.all(n @ c - bn <= 1e-12)]
    if not ok:
        return None
    return min(ok, key=lambda c: (c - ustar) @ (c - ustar))


def test_constraints_are_spec_formula_per_pair():
    rng = np.random.default_rng(0)
    S, N = 3, 7
    pos = rng.uniform(0, 1.5, (S, N, 2))
    vel = rng.normal(0, 0.3, (S, N, 2))
    mask = rng.uniform(size=(S, N, N)) < 0.7
    mask &= ~np.eye(N, dtype=bool)[None]
    radius, caut = np.array([0.05, 0.1, 0.2]), np.array([1e-3, 1.0, 100.0])
    n, bn, brake = cbc_qp.constraints(pos, vel, mask, radius, caut, np.full(S, A_MAX))
    assert brake.any() and not brake.all()
    for s, i in np.ndindex(S, N):
        want_brake = False
        for j in range(N):
            if not mask[s, i, j]:
                assert bn[s, i, j] == np.inf
                continue
            c = spec_constraint(pos[s, i], pos[s, j], vel[s, i], vel[s, j], radius[s], caut[s], A_MAX)
            if c is None:
                want_brake = True
                continue
            row, b = c
            d = np.linalg.norm(row)
            np.testing.assert_allclose(n[s, i, j], row / d, rtol=1e-12, atol=1e-15)
            np.testing.assert_allclose(bn[s, i, j] * d, b, rtol=1e-9, atol=1e-12)
        assert brake[s, i] == want_brake


def test_agent_qp_matches_osqp_and_the_exact_answer():
    rng = np.random.default_rng(1)
    N = 6
    qp = cbc_qp.AgentQP(N)  # reused: every solve is an update and a warm start
    solved = infeasible = active = 0
    for trial in range(150):
        t = rng.uniform(0, 2 * np.pi, N - 1)
        n = np.stack([np.cos(t), np.sin(t)], axis=1)
        bn = rng.uniform(-0.5, 0.8, N - 1) * A_MAX
        bn[rng.uniform(size=N - 1) < 0.3] = np.inf  # not neighbours
        ustar = rng.normal(0, 0.8, 2)
        u, _ = qp.solve(ustar, n, bn, A_MAX)
        finite = np.isfinite(bn)
        exact = exact_projection(ustar, n[finite], bn[finite], A_MAX)
        ref = osqp_reference(ustar, n[finite], bn[finite], A_MAX)
        if exact is None:
            assert u is None and ref is None
            infeasible += 1
            continue
        solved += 1
        active += int(np.abs(exact - np.clip(ustar, -A_MAX, A_MAX)).max() > 1e-6)
        np.testing.assert_allclose(u, exact, atol=1e-7 * A_MAX)
        np.testing.assert_allclose(u, ref, atol=1e-7 * A_MAX)
    assert solved >= 80 and infeasible >= 25 and active >= 60, (solved, infeasible, active)


def test_osqp_stage_brakes_and_solves_per_agent():
    rng = np.random.default_rng(2)
    S, N = 2, 5
    pos = rng.uniform(0, 1.0, (S, N, 2))
    pos[1, 1] = pos[1, 0] + [0.1, 0.0]  # closer than D_s = 0.21: agents 0 and 1 of swarm 1 brake
    vel = rng.normal(0, 0.3, (S, N, 2))
    ustar = rng.normal(0, 0.5, (S, N, 2))
    mask = cbc_qp.neighbour_mask(pos, np.full(S, 1.0))
    radius, caut, a = np.full(S, 0.1), np.full(S, 1.0), np.full(S, A_MAX)
    stage = cbc_qp.OSQPStage(N, a)
    agents = [(s, i) for s in range(S) for i in range(N)]
    F, brake = stage.finish(agents, (pos, vel, ustar), mask, radius, caut)
    n, bn, pre = cbc_qp.constraints(pos, vel, mask, radius, caut, a)
    for row, (s, i) in enumerate(agents):
        others = [j for j in range(N) if j != i]
        exact = None if pre[s, i] else exact_projection(
            ustar[s, i], n[s, i, others][np.isfinite(bn[s, i, others])],
            bn[s, i, others][np.isfinite(bn[s, i, others])], A_MAX)
        if exact is None:
            assert brake[row]
            np.testing.assert_array_equal(F[row], -vel[s, i])
        else:
            assert not brake[row]
            np.testing.assert_allclose(F[row], exact, atol=1e-7 * A_MAX)
    assert brake[N] and brake[N + 1]
    assert stage.solves == len(agents) - int(pre.sum())


def test_neighbour_masks_agree():
    rng = np.random.default_rng(3)
    pos = rng.uniform(0, 2, (2, 8, 2))
    mask = cbc_qp.neighbour_mask(pos, np.array([0.7, 1.2]))
    count = mask.sum(axis=2)
    nbr = np.zeros((2, 8, 7), dtype=np.int32)
    for s, i in np.ndindex(2, 8):
        nbr[s, i, :count[s, i]] = np.nonzero(mask[s, i])[0]
    np.testing.assert_array_equal(cbc_qp.neighbour_mask_from_lists(nbr, count, 8), mask)


def test_no_taichi():
    code = "import tiring.cbc_qp, sys; assert 'taichi' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)
