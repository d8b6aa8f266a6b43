"""CBC on the host: the paper's per-agent OSQP solve, the runner for both CBC solvers, the fallback.

Every CBC run (``Params(algorithm="cbc")``, both ``cbc_solver`` values) and every CBC
``tiring.control`` goes through this module (two one-line hooks in ``tiring.engine``).

cbc_solver = "osqp" (the reference, the paper's method): every step, one kernel launch
(``advance``) moves the swarms by the previous step with the host's inputs, then builds the
neighbour sets and desired inputs of the next step and stops before moving, exporting the state;
the host solves one QP per agent with OSQP (``AgentQP``: one OSQP problem per agent, set up once
with a fixed dense sparsity and updated every step, warm-started from its previous solution;
eps 1e-10 relative to a_max, polished; a solve that does not reach OSQP's "solved" status is
retried from a cold start, then with 3e5 iterations). A QP that OSQP finds primal infeasible, or
an agent with a neighbour at d <= D_s, brakes (F = -v_i).

cbc_solver = "kernel" (the default): the QP is solved exactly in the kernel
(``tiring.kernels.avoid.cbc``), many steps per launch, and every answer checks itself: a
solution must be feasible and satisfy KKT within ``check_tolerance`` x a_max (1e-9 in f64,
1e-4 in f32), a brake must come with a certificate of infeasibility (exact up to round-off).

The fallback design. An agent whose in-kernel answer fails its check is flagged, and its swarm
*holds* at that step: its inputs are computed but it does not move, and it sits out the rest of
the launch while the other swarms go on. After the launch the host finishes every flagged agent
with its OSQP problem (exactly the "osqp" stage's solve), and the next launch first moves the
held swarms by that step with those inputs, then continues; launches repeat up to the chunk's
target step until no swarm holds. So a flagged agent gets the reference answer at the very step
where the check failed, and nothing is approximated silently; each such agent-step counts one in
``fallbacks`` (Result.fallbacks). The cost is one host round trip per launch that saw a flag.
What fails the check in practice: RVO2's linear program (tiring.kernels.halfplane) treats lines
within 1e-5 rad as parallel, so it can ignore a constraint that crosses another inside the box,
or call a thin feasible sliver infeasible. QPs at the feasibility boundary (feasible or
infeasible by less than ~1e-10 a_max: CBC deadlocks at large c_r ride hdot = -h^3/c_r) are
decided in the kernel, up to round-off; OSQP decides those within its own tolerance, so there the
two solvers may brake differently. How rare fallbacks are: benchmarks/README.md "CBC (issue 5)".

Brakes (``brakes``) count braking agent-steps from both sides (kernel and OSQP).
"""
import contextlib
import os
import sys
import time

import numpy as np

from .errors import SimulationError
from .params import Params, cbc_safety_bound, safety_distance

# the in-kernel check's tolerance relative to a_max, by precision; a negative value sends every
# QP to OSQP (tests use that to exercise the fallback path)
CHECK_TOLERANCE = {"f64": 1e-9, "f32": 1e-4}
check_tolerance = None  # overrides CHECK_TOLERANCE when set (a float)

OSQP_SETTINGS = dict(eps_abs=1e-10, eps_rel=1e-10, eps_prim_inf=1e-9, eps_dual_inf=1e-9,
                     max_iter=20000, polishing=True, polish_refine_iter=10, verbose=False,
                     warm_starting=True)
OSQP_MAX_ITER_HARD = 300_000  # the last retry of a QP that did not converge (see AgentQP)
OSQP_STEPS_PER_CHUNK = 64  # steps between progress calls in the "osqp" stage

FLAG_SOLVED, FLAG_OSQP, FLAG_BRAKE = 0, 1, 2
BIG = 1e20  # |bound| above this is passed to OSQP as +-infinity / -1e20


# --------------------------------------------------------------------------------------------
# the safety bound


def safety_bound_ok(plist) -> np.ndarray:
    """Per parameter set, whether l_r >= D_s + (cbrt(4 c_r a_max) + 2 v_max)^2 / (4 a_max)
    (the paper's condition for CBC to guarantee safety); [len(plist)] bool."""
    return np.array([cbc_safety_bound(p.sensing, p.radius, p.cautiousness, p.a_max, p.v0)
                     for p in plist], dtype=bool)


# --------------------------------------------------------------------------------------------
# constraints on the host (float64, SPEC formula as written)


def constraints(pos, vel, mask, radius, caut, a_max):
    """Every agent's CBC constraints, normalised: n_ij . u <= bn_ij for j in N_i.

    pos, vel [S, N, 2]; mask [S, N, N] bool (j in N_i); radius, caut, a_max [S].
    Returns n [S, N, N, 2] (n_ij = -dp/d, 0 where d = 0), bn [S, N, N] (+inf where j is not a
    neighbour), brake [S, N] bool (a neighbour at d <= D_s).
    """
    pos = np.asarray(pos, np.float64)
    vel = np.asarray(vel, np.float64)
    dp = pos[:, :, None, :] - pos[:, None, :, :]
    dv = vel[:, :, None, :] - vel[:, None, :, :]
    d = np.sqrt(np.sum(dp * dp, axis=-1))
    d_s = safety_distance(np.asarray(radius, np.float64))[:, None, None]
    a = np.asarray(a_max, np.float64)[:, None, None]
    c = np.asarray(caut, np.float64)[:, None, None]
    brake = np.any(mask & (d <= d_s), axis=2)
    ok = mask & (d > d_s)
    with np.errstate(all="ignore"):
        pdv = np.sum(dp * dv, axis=-1)
        root = np.sqrt(4.0 * a * (d - d_s))
        h = pdv / d + root
        b = d * h ** 3 / c + np.sum(dv * dv, axis=-1) - pdv ** 2 / d ** 2 + 2.0 * a * pdv / root
        bn = b / d
        n = np.where((d > 0)[..., None], -dp / d[..., None], 0.0)
    bn = np.where(ok, bn, np.inf)
    bn = np.where(np.isnan(bn), -np.inf, bn)  # only reachable for broken states: brake
    return n, bn, brake


def neighbour_mask_from_lists(nbr, count, N):
    """[S, N, N] bool from the kernel's lists nbr [S, N, K], count [S, N]."""
    S, _, K = nbr.shape
    valid = np.arange(K)[None, None, :] < count[:, :, None]
    mask = np.zeros((S, N, N), dtype=bool)
    s_idx, i_idx, k_idx = np.nonzero(valid)
    mask[s_idx, i_idx, nbr[s_idx, i_idx, k_idx]] = True
    return mask


def neighbour_mask(pos, sensing):
    """SPEC 2.1 on the host: j in N_i iff j != i and |p_i - p_j| <= l_r; [S, N, N] bool."""
    dp = pos[:, :, None, :] - pos[:, None, :, :]
    d2 = np.sum(dp * dp, axis=-1)
    l_r = np.asarray(sensing, np.float64)[:, None, None]
    N = pos.shape[1]
    return (d2 <= l_r * l_r) & ~np.eye(N, dtype=bool)[None] & (l_r > 0)


# --------------------------------------------------------------------------------------------
# OSQP


@contextlib.contextmanager
def _quiet():
    """OSQP's C code prints "Polishing not needed ..." to stdout whatever `verbose` says:
    point file descriptor 1 at /dev/null while it runs (stdout carries data in the CLI)."""
    try:
        sys.stdout.flush()
        fd = sys.stdout.fileno()
    except (AttributeError, ValueError, OSError):
        fd = 1
    saved = os.dup(fd)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, fd)
        yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)
        os.close(devnull)


class AgentQP:
    """One agent's QP as one OSQP problem, set up once and updated every solve.

    min 1/2 |u|^2 - u*.u subject to rows 0 .. N-2: n_j . u <= bn_j (one row per other agent j,
    in ascending j; bound +inf when j is not a neighbour) and rows N-1, N: -a_max <= u_x, u_y <=
    a_max, posed in units of a_max. The sparsity is dense and fixed, so every step is an update
    (q, A values, bounds) and a warm-started solve (OSQP's default: from the previous solution).
    """

    def __init__(self, N: int):
        import osqp
        from scipy import sparse

        self.N = N
        m = N + 1
        self.m = m
        P = sparse.csc_matrix(np.eye(2))
        # dense pattern, column-major: Ax[:m] is column 0, Ax[m:] column 1 (ones for the setup so
        # that no entry is dropped as a structural zero)
        A = sparse.csc_matrix((np.ones(2 * m), np.tile(np.arange(m), 2), np.array([0, m, 2 * m])),
                              shape=(m, 2))
        self.Ax = np.zeros(2 * m)
        self.Ax[N - 1] = 1.0  # box rows: A[N-1, 0] = 1, A[N, 1] = 1
        self.Ax[m + N] = 1.0
        self.infty = float(osqp.constant("OSQP_INFTY"))
        self.lower = np.full(m, -self.infty)
        self.upper = np.full(m, self.infty)
        # algebra named: the default probes (imports) the CUDA and MKL backends on every construction
        self.prob = osqp.OSQP(algebra="builtin")
        with _quiet():
            self.prob.setup(P, np.zeros(2), A, self.lower, self.upper, **OSQP_SETTINGS)
        # the compiled solver's own update/solve (osqp >= 1.0): the Python wrapper's bookkeeping
        # costs more than the solve of a problem this small
        self._solver = getattr(self.prob, "_solver", None)
        st = osqp.SolverStatus
        self.solved = {int(st.OSQP_SOLVED), int(st.OSQP_SOLVED_INACCURATE),
                       int(st.OSQP_MAX_ITER_REACHED)}
        self.infeasible = {int(st.OSQP_PRIMAL_INFEASIBLE), int(st.OSQP_PRIMAL_INFEASIBLE_INACCURATE)}
        self.accurate = int(st.OSQP_SOLVED)

    def solve(self, ustar, n_rows, bn_rows, a_max):
        """n_rows [N-1, 2], bn_rows [N-1] (inf: no constraint). -> (u [2], or None when OSQP
        finds the QP primal infeasible; accurate: OSQP's status is "solved")."""
        N, m = self.N, self.m
        self.Ax[: N - 1] = n_rows[:, 0]
        self.Ax[m: m + N - 1] = n_rows[:, 1]
        # solved in units of a_max (u = a_max x, box |x| <= 1): OSQP's tolerances then mean
        # "relative to a_max", and ADMM converges for any a_max (unscaled, a_max = 1e3 stalled)
        up = self.upper
        up[: N - 1] = np.clip(bn_rows / a_max, -BIG, self.infty)
        up[N - 1:] = 1.0
        self.lower[N - 1:] = -1.0
        q = -np.asarray(ustar, np.float64) / a_max
        status, x = self._solve(q, up)
        if status != self.accurate:
            # a warm start can stall ADMM (seen: max_iter from another agent's solution, where a
            # cold start needs ~150 iterations): retry from zero; ill-conditioned vertices (two
            # nearly parallel active lines far from u*) can need ~1e5 iterations: allow them
            self.prob.warm_start(x=np.zeros(2), y=np.zeros(m))
            status, x = self._solve(q, up)
            if status != self.accurate and status not in self.infeasible:
                self.prob.warm_start(x=np.zeros(2), y=np.zeros(m))
                self.prob.update_settings(max_iter=OSQP_MAX_ITER_HARD)
                status, x = self._solve(q, up)
                self.prob.update_settings(max_iter=OSQP_SETTINGS["max_iter"])
        if status in self.infeasible:
            self.prob.warm_start(x=np.zeros(2), y=np.zeros(m))
            return None, True
        if status not in self.solved:
            raise SimulationError(f"OSQP failed on a CBC QP (status {status})")
        return np.array(x, dtype=np.float64) * a_max, status == self.accurate

    def _solve(self, q, up):
        if self._solver is not None:
            self._solver.update_data_vec(q=q, l=self.lower, u=up)
            self._solver.update_data_mat(P_x=None, P_i=None, A_x=self.Ax, A_i=None)
            self._solver.solve()
            return int(self._solver.info.status_val), self._solver.solution.x
        self.prob.update(q=q, Ax=self.Ax, l=self.lower, u=up)
        res = self.prob.solve(raise_error=False)
        return int(res.info.status_val), res.x


def _clip(u, a):
    norm = np.sqrt(u @ u)
    return u * (a / norm) if norm > a else u


class OSQPStage:
    """The host side of a run or a control call: one AgentQP per key (swarm, agent), lazily."""

    def __init__(self, N: int, a_max):
        self.N = N
        self.a_max = np.asarray(a_max, np.float64)
        self.problems: dict = {}
        self.others = [np.array([j for j in range(N) if j != i]) for i in range(N)]
        self.solves = 0
        self.inaccurate = 0
        self.seconds = 0.0

    def problem(self, key):
        qp = self.problems.get(key)
        if qp is None:
            qp = self.problems[key] = AgentQP(self.N)
        return qp

    def finish(self, agents, pos, vel, ustar, mask, radius, caut, shared_key=None):
        """F (before the clip) and brake flags of the agents [(s, i), ...]; pos, vel, ustar
        [S, N, 2], mask [S, N, N] (neighbours), radius, caut [S]. -> (F [len, 2], brake [len]).
        ``shared_key``: one OSQP problem for all agents (control calls) instead of one each."""
        t0 = time.perf_counter()
        swarms = sorted({s for s, _ in agents})
        index = {s: k for k, s in enumerate(swarms)}
        sl = np.asarray(swarms, dtype=np.int64)
        n, bn, pre = constraints(pos[sl], vel[sl], mask[sl], np.asarray(radius)[sl],
                                 np.asarray(caut)[sl], self.a_max[sl])
        F = np.zeros((len(agents), 2))
        brake = np.zeros(len(agents), dtype=bool)
        with _quiet():
            for row, (s, i) in enumerate(agents):
                k = index[s]
                if pre[k, i]:
                    brake[row] = True
                    F[row] = -vel[s, i]
                    continue
                o = self.others[i]
                qp = self.problem(shared_key if shared_key is not None else (s, i))
                u, accurate = qp.solve(ustar[s, i], n[k, i, o], bn[k, i, o], self.a_max[s])
                self.solves += 1
                self.inaccurate += 0 if accurate else 1
                if u is None:
                    brake[row] = True
                    F[row] = -vel[s, i]
                else:
                    F[row] = u
        self.seconds += time.perf_counter() - t0
        return F, brake


# --------------------------------------------------------------------------------------------
# kernels


def _make_kernels(mode: str, force: bool):
    import taichi as ti

    from .kernels import neighbours, step
    from .kernels.common import clip, desired_inputs, vec2
    from .kernels.avoid import cbc

    build_neighbours = neighbours.for_mode(mode)
    move = step.make_advance(mode)  # integrate, collisions, history, metrics, records

    @ti.kernel
    def advance(sw: ti.template(), n_iter: ti.i32, target: ti.i32, record_every: ti.i32,
                record_base: ti.i32, resume: ti.types.ndarray(dtype=ti.i32, ndim=1),
                u_in: ti.types.ndarray(dtype=ti.f64, ndim=3),
                take: ti.types.ndarray(dtype=ti.i32, ndim=2),
                add: ti.types.ndarray(dtype=ti.i32, ndim=2),
                state: ti.types.ndarray(dtype=ti.f64, ndim=3),
                flag: ti.types.ndarray(dtype=ti.i32, ndim=2),
                nbr: ti.types.ndarray(dtype=ti.i32, ndim=3),
                hold: ti.types.ndarray(dtype=ti.i32, ndim=1)):
        """Advance every swarm towards step `target` (at most n_iter steps).

        A swarm held by the previous launch with resume[s] != 0 first takes the host's inputs
        u_in[s, i] for the agents with take[s, i], adds add[s] to (brakes, fallbacks) and moves
        by its held step. A swarm whose step has an agent flagged for OSQP holds before moving;
        for it, state[s, i] = (pos, vel, u*), flag[s, i], nbr[s, i] = (count, neighbours...) and
        hold[s] = 1 are exported (hold[s] = 0 for the others)."""
        for s in range(sw.S):
            resumable = resume[s] != 0 and sw.cbc_hold[s] != 0
            for _ in range(n_iter + 1):  # + 1: the resumed step
                k = sw.step[s]
                go = False
                if resumable:
                    for i in range(sw.N):
                        if take[s, i] != 0:
                            sw.u[s, i] = vec2(u_in[s, i, 0], u_in[s, i, 1])
                    sw.brakes[s] += add[s, 0]
                    sw.fallbacks[s] += add[s, 1]
                    sw.cbc_hold[s] = 0
                    resumable = False
                    go = True
                elif k < sw.n_steps[s] and k < target and sw.failed_step[s] < 0 \
                        and sw.cbc_hold[s] == 0:
                    build_neighbours(sw, s)
                    desired_inputs(sw, s, k)
                    held = 0
                    for i in range(sw.N):
                        if ti.static(force):
                            sw.cbc_flag[s, i] = FLAG_OSQP
                            held = 1
                        else:
                            sw.u[s, i] = clip(cbc.avoid(sw, s, i, sw.ustar[s, i]), sw.a_max[s])
                            if sw.cbc_flag[s, i] == FLAG_OSQP:
                                held = 1
                    if held != 0:
                        sw.cbc_hold[s] = 1  # wait for the host (the next launch resumes)
                    else:
                        go = True
                if go:
                    move(sw, s, k, record_every, record_base)
            hold[s] = sw.cbc_hold[s]
            if sw.cbc_hold[s] != 0:
                for i in range(sw.N):
                    for c in ti.static(range(2)):
                        state[s, i, c] = ti.cast(sw.pos[s, i][c], ti.f64)
                        state[s, i, 2 + c] = ti.cast(sw.vel[s, i][c], ti.f64)
                        state[s, i, 4 + c] = ti.cast(sw.ustar[s, i][c], ti.f64)
                    flag[s, i] = sw.cbc_flag[s, i]
                    count = sw.nbr_count[s, i]
                    nbr[s, i, 0] = count
                    for k in range(count):
                        nbr[s, i, 1 + k] = sw.nbr[s, i, k]

    @ti.kernel
    def solve_only(sw: ti.template(), do_clip: ti.i32):
        """F (clipped or not) for every agent of sw.pos, sw.vel, sw.ustar; flags in cbc_flag."""
        for s in range(sw.S):
            build_neighbours(sw, s)
            for i in range(sw.N):
                f = cbc.avoid(sw, s, i, sw.ustar[s, i])
                if do_clip != 0:
                    f = clip(f, sw.a_max[s])
                sw.u[s, i] = f

    return advance, solve_only


def _kernels(mode: str, force: bool):
    from .kernels import cache

    return cache.kernel(("cbc", mode, force), lambda: _make_kernels(mode, force))


def _tolerance(precision: str) -> float:
    return float(check_tolerance) if check_tolerance is not None else CHECK_TOLERANCE[precision]


FAST_PATH = True  # the in-kernel fast path for far, slowly approaching neighbours (avoid/cbc.py)


def skip_thresholds(plist):
    """(D1^2, (S1/4)^2) per swarm for the kernel's exact fast path: S1 = cbrt(4.571 a_max c_r),
    D1 = D_s + S1^2 / (4 a_max) (see tiring/kernels/avoid/cbc.py)."""
    a = np.array([p.a_max for p in plist], dtype=np.float64)
    c = np.array([p.cautiousness for p in plist], dtype=np.float64)
    d_s = safety_distance(np.array([p.radius for p in plist], dtype=np.float64))
    s1 = np.cbrt(4.571 * a * c)
    d1 = d_s + s1 * s1 / (4.0 * a)
    return d1 * d1, (s1 / 4.0) ** 2


def _load_cbc(sw, plist, precision, fdt):
    """The CBC fields of the state: tolerance, fast-path thresholds, no swarm held."""
    S = len(plist)
    sw.cbc_tol.from_numpy(np.full(S, _tolerance(precision), dtype=fdt))
    d2, q2 = skip_thresholds(plist)
    if not FAST_PATH:
        d2 = np.zeros(S)
    sw.cbc_skip_d2.from_numpy(d2.astype(fdt))
    sw.cbc_skip_q2.from_numpy(q2.astype(fdt))
    sw.cbc_hold.from_numpy(np.zeros(S, dtype=np.int32))


# --------------------------------------------------------------------------------------------
# control


def kernel_solve(params: Params, pos, vel, ustar, *, clip: bool = False, arch=None,
                 precision="f64"):
    """The in-kernel answer alone: (F [B, N, 2] float64, flag [B, N] int) with flag 0 solved and
    checked, 1 failed its check (the OSQP stage would finish it), 2 brake. ``clip=False`` returns
    F before the 2-norm clip. For tests and diagnostics."""
    from . import engine, runtime

    arch, precision = runtime.check(arch, precision)
    runtime.ensure(arch, precision)
    pos = np.asarray(pos, np.float64)
    B, N = pos.shape[:2]
    fdt = np.float64 if precision == "f64" else np.float32
    mode = engine.neighbour_mode(params)
    S = engine.padded_size(B) if hasattr(engine, "padded_size") else B
    arrays = [pos, np.asarray(vel, np.float64), np.asarray(ustar, np.float64)]
    plist = [params] * S
    arrays = [np.concatenate([x, np.repeat(x[:1], S - B, axis=0)]) for x in arrays]
    sw = engine._state(S, N, 1, N - 1, 1, precision == "f64")
    engine._load_swarm_data(sw, plist, fdt)
    _load_cbc(sw, plist, precision, fdt)
    sw.pos.from_numpy(arrays[0].astype(fdt))
    sw.vel.from_numpy(arrays[1].astype(fdt))
    sw.ustar.from_numpy(arrays[2].astype(fdt))
    _kernels(mode, False)[1](sw, 1 if clip else 0)
    return sw.u.to_numpy().astype(np.float64)[:B], sw.cbc_flag.to_numpy()[:B], sw


def control(params: Params, pos, vel, ustar, *, arch=None, precision="f64") -> np.ndarray:
    """One application of CBC and the clip: u [B, N, 2] float64 (SPEC 7 ``tiring.control``).

    cbc_solver "osqp": every agent by OSQP (neighbour sets on the host, SPEC 2.1).
    cbc_solver "kernel": the in-kernel solver, agents failing its check finished by OSQP.
    """
    pos = np.asarray(pos, np.float64)
    vel = np.asarray(vel, np.float64)
    ustar = np.asarray(ustar, np.float64)
    B, N = pos.shape[:2]
    a = params.a_max
    radius, caut, amax = (np.full(B, x) for x in (params.radius, params.cautiousness, a))
    stage = OSQPStage(N, amax)
    if params.cbc_solver == "osqp":
        mask = neighbour_mask(pos, np.full(B, params.sensing))
        agents = [(s, i) for s in range(B) for i in range(N)]
        F, _ = stage.finish(agents, pos, vel, ustar, mask, radius, caut, shared_key=0)
        return np.array([_clip(f, a) for f in F]).reshape(B, N, 2)
    u, flag, sw = kernel_solve(params, pos, vel, ustar, clip=True, arch=arch, precision=precision)
    agents = [tuple(x) for x in np.argwhere(flag == FLAG_OSQP)]
    if agents:
        mask = neighbour_mask_from_lists(sw.nbr.to_numpy()[:B], sw.nbr_count.to_numpy()[:B], N)
        F, _ = stage.finish(agents, pos, vel, ustar, mask, radius, caut, shared_key=0)
        for (s, i), f in zip(agents, F):
            u[s, i] = _clip(f, a)
    return u


# --------------------------------------------------------------------------------------------
# runs


def run_batch(plist, seeds, *, arch=None, precision=None, record_every=None,
              initial_positions=None, initial_velocities=None, progress=None) -> dict:
    """Run S = len(plist) CBC swarms (both solvers); the contract of ``tiring.engine.run_batch``,
    plus ``cbc_safe [S]`` (the paper's safety bound holds), ``osqp_solves``, ``osqp_inaccurate``
    (solves that ended without OSQP's "solved" status) and ``osqp_seconds``."""
    from . import engine, runtime
    from .initial import initial_state

    engine.validate_batch(plist)
    seeds = engine.parse_seeds(seeds)
    arch, precision = runtime.check(arch, precision)
    S, N = len(plist), plist[0].n_agents
    pos0 = np.empty((S, N, 2))
    vel0 = np.empty((S, N, 2))
    for s, (p, seed) in enumerate(zip(plist, seeds)):
        pos0[s], vel0[s] = initial_state(N, p.radius, p.sensing, p.v0, seed)
    if initial_positions is not None:
        pos0 = engine._check_initial("initial_positions", initial_positions, S, N)
    if initial_velocities is not None:
        vel0 = engine._check_initial("initial_velocities", initial_velocities, S, N)
    runtime.ensure(arch, precision)
    mode = engine.neighbour_mode(plist[0])
    K = engine.initial_neighbour_capacity(plist[0], mode)
    while True:
        out = _run(plist, seeds, pos0, vel0, mode, K, precision, record_every, progress)
        if out is not None:
            out["cbc_safe"] = safety_bound_ok(plist)
            return out
        K = min(N - 1, 2 * K)


class _Exchange:
    """Host buffers between `advance` launches of one run (see ``_answer_held``)."""

    def __init__(self, S, N, K):
        self.state = np.zeros((S, N, 6))
        self.flag = np.zeros((S, N), dtype=np.int32)
        self.nbr = np.zeros((S, N, K + 1), dtype=np.int32)
        self.hold = np.zeros(S, dtype=np.int32)
        self.resume = np.zeros(S, dtype=np.int32)
        self.u = np.zeros((S, N, 2))
        self.take = np.zeros((S, N), dtype=np.int32)
        self.add = np.zeros((S, 2), dtype=np.int32)

    def launch(self, advance, sw, n, target, record_every, base):
        advance(sw, n, target, record_every, base, self.resume, self.u, self.take, self.add,
                self.state, self.flag, self.nbr, self.hold)


def _answer_held(sw, ex, stage, plist_arrays, N, is_osqp):
    """After a launch: solve the flagged agents of the held swarms with OSQP and stage their
    inputs and counters for the next launch (which moves them). False when none was held."""
    ex.resume[:] = ex.hold
    held = np.nonzero(ex.hold)[0]
    if held.size == 0:
        return False
    sub = ex.flag[held] == FLAG_OSQP
    agents = [(int(held[a]), int(i)) for a, i in zip(*np.nonzero(sub))]
    pos, vel, ustar = ex.state[..., 0:2], ex.state[..., 2:4], ex.state[..., 4:6]
    nb = ex.nbr[held]
    mask = np.zeros((sw.S, N, N), dtype=bool)
    mask[held] = neighbour_mask_from_lists(nb[..., 1:], nb[..., 0], N)
    radius, caut, amax = plist_arrays
    F, brake = stage.finish(agents, pos, vel, ustar, mask, radius, caut)
    ex.take[:] = 0
    ex.add[:] = 0
    for (s, i), f, b in zip(agents, F, brake):
        ex.u[s, i] = _clip(f, amax[s])
        ex.take[s, i] = 1
        ex.add[s, 0] += int(b)
        if not is_osqp:
            ex.add[s, 1] += 1
    return True


def _run(plist, seeds, pos0, vel0, mode, K, precision, record_every, progress):
    from . import engine

    N = pos0.shape[1]
    sw, plist, fdt, S_real = engine.prepare(plist, pos0, vel0, K, precision, record_every)
    S = len(plist)
    is_osqp = plist[0].cbc_solver == "osqp"
    advance = _kernels(mode, is_osqp)[0]
    ex = _Exchange(S, N, K)
    _load_cbc(sw, plist, precision, fdt)
    plist_arrays = tuple(np.array([getattr(p, name) for p in plist], dtype=np.float64)
                         for name in ("radius", "cautiousness", "a_max"))
    stage = OSQPStage(N, plist_arrays[2])

    total = max(p.n_steps for p in plist)
    records = ([pos0.copy()[:, None]], [vel0.copy()[:, None]])
    done, chunk = 0, (OSQP_STEPS_PER_CHUNK if is_osqp else 16)
    t_start = time.perf_counter()
    while done < total:
        n = min(chunk, total - done, engine.CHUNK_MAX)
        target = done + n
        base = done // record_every + 1 if record_every else 0
        t0 = time.perf_counter()
        while True:
            ex.launch(advance, sw, n, target, record_every or 0, base)
            if not _answer_held(sw, ex, stage, plist_arrays, N, is_osqp):
                break
        if not engine.after_launch(sw, plist, seeds, K, done, n, record_every, records):
            return None
        elapsed = time.perf_counter() - t0
        done += n
        if progress is not None:
            progress(done, total)
        if not is_osqp:
            chunk = engine.next_chunk(chunk, elapsed)
    return engine.results(sw, plist, fdt, S_real, record_every, records,
                          wall_seconds=time.perf_counter() - t_start, neighbour_mode=mode,
                          neighbour_capacity=K, osqp_solves=stage.solves,
                          osqp_inaccurate=stage.inaccurate, osqp_seconds=stage.seconds)
