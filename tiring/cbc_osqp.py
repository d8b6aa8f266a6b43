"""CBC on the host: the paper's per-agent OSQP solve, the runner for both CBC solvers, the fallback.

Every CBC run (``Params(algorithm="cbc")``, both ``cbc_solver`` values) and every CBC
``tiring.control`` goes through this module (two one-line hooks in ``tiring.engine``).

cbc_solver = "osqp" (the reference, the paper's method): every step, a Taichi kernel builds the
neighbour sets and desired inputs of every swarm and stops before moving; the host solves one QP
per agent with OSQP (``AgentQP``: one OSQP problem per agent, set up once with a fixed sparsity
and updated every step, warm-started from its previous solution; tight tolerances, polished);
a second kernel integrates, handles collisions, the delay buffer, metrics and records. A QP that
OSQP finds primal infeasible, or an agent with a neighbour at d <= D_s, brakes (F = -v_i).

cbc_solver = "kernel" (the default): the QP is solved exactly in the kernel
(``tiring.kernels.avoid.cbc``), many steps per launch. The fallback design: the kernel checks its
own answer (feasibility and KKT, or a certificate of infeasibility with margin, tolerance
``check_tolerance`` x a_max). An agent whose answer fails the check is flagged, and its swarm
*holds* at that step: its inputs are computed but it does not move, and it sits out the rest of
the launch while the other swarms go on. After the launch the host finishes every flagged agent
with its OSQP problem (exactly the "osqp" stage's solve), writes its input, and a kernel moves the
held swarms by that step; the launch is then repeated up to the same target step so that held
swarms catch up. So a flagged agent gets the reference answer at the very step it arose, the
trajectory is what the "osqp" stage would give for that agent-step, and nothing is ever
approximated silently. Each such agent-step counts one in ``fallbacks`` (Result.fallbacks). The
cost is one host round trip per launch that saw a flag, which is negligible while flags are rare
(see benchmarks/README.md "CBC (issue 5)" for how rare they are on a demo grid).

Brakes (``brakes``) count braking agent-steps from both sides (kernel and OSQP).
"""
import contextlib
import os
import sys
import time

import numpy as np

from .errors import SimulationError
from .params import Params, cbc_safety_bound

# the in-kernel check's tolerance relative to a_max, by precision; a negative value sends every
# QP to OSQP (tests use that to exercise the fallback path)
CHECK_TOLERANCE = {"f64": 1e-9, "f32": 1e-4}
check_tolerance = None  # overrides CHECK_TOLERANCE when set (a float)

OSQP_SETTINGS = dict(eps_abs=1e-10, eps_rel=1e-10, eps_prim_inf=1e-9, eps_dual_inf=1e-9,
                     max_iter=200000, polishing=True, polish_refine_iter=10, verbose=False,
                     warm_starting=True)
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
    d_s = (2.1 * np.asarray(radius, np.float64))[:, None, None]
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
    a_max. The sparsity is dense and fixed, so every step is an update (q, A values, bounds) and a
    warm-started solve.
    """

    def __init__(self, N: int):
        import osqp
        from scipy import sparse

        self.N = N
        m = N + 1
        self.m = m
        P = sparse.csc_matrix(np.eye(2))
        # dense pattern, column-major: Ax[:m] is column 0, Ax[m:] column 1 (set to ones for the
        # setup so that no entry is dropped as a structural zero)
        A = sparse.csc_matrix((np.ones(2 * m), np.tile(np.arange(m), 2), np.array([0, m, 2 * m])),
                              shape=(m, 2))
        self.Ax = np.zeros(2 * m)
        self.Ax[N - 1] = 1.0  # box rows: A[N-1, 0] = 1, A[N, 1] = 1
        self.Ax[m + N] = 1.0
        self.lower = np.full(m, -np.inf)
        self.upper = np.full(m, np.inf)
        self.prob = osqp.OSQP()
        with _quiet():
            self.prob.setup(P, np.zeros(2), A, self.lower, self.upper, **OSQP_SETTINGS)
        self._statuses()

    def _statuses(self):
        import osqp

        st = osqp.SolverStatus
        self.solved = {int(st.OSQP_SOLVED), int(st.OSQP_SOLVED_INACCURATE),
                       int(st.OSQP_MAX_ITER_REACHED)}
        self.infeasible = {int(st.OSQP_PRIMAL_INFEASIBLE), int(st.OSQP_PRIMAL_INFEASIBLE_INACCURATE)}
        self.accurate = int(st.OSQP_SOLVED)

    def solve(self, ustar, n_rows, bn_rows, a_max):
        """n_rows [N-1, 2], bn_rows [N-1] (inf: no constraint). -> (u [2] or None if infeasible,
        accurate: bool)."""
        N, m = self.N, self.m
        self.Ax[: N - 1] = n_rows[:, 0]
        self.Ax[m: m + N - 1] = n_rows[:, 1]
        up = self.upper
        up[: N - 1] = np.where(bn_rows >= BIG, np.inf, np.maximum(bn_rows, -BIG))
        up[N - 1:] = a_max
        self.lower[N - 1:] = -a_max
        self.prob.update(q=-np.asarray(ustar, np.float64), Ax=self.Ax, l=self.lower, u=up)
        res = self.prob.solve()
        status = int(res.info.status_val)
        if status in self.infeasible:
            self.prob.warm_start(x=np.zeros(2), y=np.zeros(m))
            return None, True
        if status not in self.solved:
            raise SimulationError(f"OSQP failed on a CBC QP: {res.info.status}")
        return np.array(res.x, dtype=np.float64), status == self.accurate


def _rows(n, bn, i):
    """Agent i's rows over the other agents j != i in ascending order."""
    keep = np.arange(n.shape[0]) != i
    return n[keep], bn[keep]


def _clip(u, a):
    norm = np.sqrt(u @ u)
    return u * (a / norm) if norm > a else u


class OSQPStage:
    """The host side of a run or a control call: OSQP problems per (swarm, agent), lazily."""

    def __init__(self, N: int, a_max):
        self.N = N
        self.a_max = np.asarray(a_max, np.float64)
        self.problems: dict = {}
        self.solves = 0
        self.inaccurate = 0
        self.seconds = 0.0

    def problem(self, key):
        qp = self.problems.get(key)
        if qp is None:
            qp = self.problems[key] = AgentQP(self.N)
        return qp

    def finish(self, agents, pos, vel, ustar, mask, radius, caut, shared_key=None):
        """F (pre-clip) and brake flags for the agents [(s, i), ...] of swarms given by the arrays
        pos, vel, ustar [S, N, 2], mask [S, N, N], radius, caut [S]. -> (F [len, 2], brake [len])."""
        t0 = time.perf_counter()
        swarms = sorted({s for s, _ in agents})
        index = {s: k for k, s in enumerate(swarms)}
        sl = np.asarray(swarms)
        n, bn, pre = constraints(pos[sl], vel[sl], mask[sl], np.asarray(radius)[sl],
                                 np.asarray(caut)[sl], self.a_max[sl])
        F = np.zeros((len(agents), 2))
        brake = np.zeros(len(agents), dtype=bool)
        with _quiet():
            for row, (s, i) in enumerate(agents):
                k = index[s]
                if pre[k, i]:
                    brake[row] = True
                    continue
                nr, br = _rows(n[k, i], bn[k, i], i)
                qp = self.problem(shared_key if shared_key is not None else (s, i))
                u, accurate = qp.solve(ustar[s, i], nr, br, self.a_max[s])
                self.solves += 1
                self.inaccurate += 0 if accurate else 1
                if u is None:
                    brake[row] = True
                else:
                    F[row] = u
        for row in np.nonzero(brake)[0]:
            s, i = agents[row]
            F[row] = -np.asarray(vel[s, i], np.float64)
        self.seconds += time.perf_counter() - t0
        return F, brake


# --------------------------------------------------------------------------------------------
# kernels


def _make_kernels(mode: str, force: bool):
    import taichi as ti

    from .kernels import step
    from .kernels.common import clip, desired_inputs
    from .kernels.avoid import cbc

    build_neighbours = step.neighbour_func(mode)
    collide = step.collision_func(mode)

    @ti.func
    def move(sw: ti.template(), s, k, record_every, record_base):
        step.integrate(sw, s, k)
        collide(sw, s, k)
        step.push_history(sw, s, k)
        step.sample_metrics(sw, s, k)
        if record_every > 0:
            if (k + 1) % record_every == 0:
                slot = (k + 1) // record_every - record_base
                for i in range(sw.N):
                    sw.rec_pos[s, slot, i] = sw.pos[s, i]
                    sw.rec_vel[s, slot, i] = sw.vel[s, i]
        sw.step[s] = k + 1

    @ti.kernel
    def run(sw: ti.template(), n_iter: ti.i32, target: ti.i32, record_every: ti.i32,
            record_base: ti.i32):
        for s in range(sw.S):
            for _ in range(n_iter):
                k = sw.step[s]
                if k < sw.n_steps[s] and k < target and sw.failed_step[s] < 0 \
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
                        sw.cbc_hold[s] = 1  # the host finishes the flagged agents, then `finish`
                    else:
                        move(sw, s, k, record_every, record_base)

    @ti.kernel
    def finish(sw: ti.template(), record_every: ti.i32, record_base: ti.i32):
        for s in range(sw.S):
            if sw.cbc_hold[s] != 0:
                move(sw, s, sw.step[s], record_every, record_base)
                sw.cbc_hold[s] = 0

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

    return run, finish, solve_only


def _kernels(mode: str, force: bool):
    from .kernels import cache

    return cache.kernel(("cbc", mode, force), lambda: _make_kernels(mode, force))


def _tolerance(precision: str) -> float:
    return float(check_tolerance) if check_tolerance is not None else CHECK_TOLERANCE[precision]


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
    sw = engine._state(B, N, 1, N - 1, 1, precision == "f64")
    engine._load_swarm_data(sw, [params] * B, fdt)
    sw.cbc_tol.from_numpy(np.full(B, _tolerance(precision), dtype=fdt))
    sw.pos.from_numpy(pos.astype(fdt))
    sw.vel.from_numpy(np.asarray(vel, np.float64).astype(fdt))
    sw.ustar.from_numpy(np.asarray(ustar, np.float64).astype(fdt))
    _kernels(mode, False)[2](sw, 1 if clip else 0)
    return sw.u.to_numpy().astype(np.float64), sw.cbc_flag.to_numpy(), sw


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
        mask = neighbour_mask_from_lists(sw.nbr.to_numpy(), sw.nbr_count.to_numpy(), N)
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


def _resolve_held(sw, stage, plist_arrays, N, is_osqp):
    """Finish the flagged agents of held swarms with OSQP; update u, brakes and fallbacks."""
    hold = sw.cbc_hold.to_numpy()
    held = np.nonzero(hold)[0]
    if held.size == 0:
        return False
    flag = sw.cbc_flag.to_numpy()
    agents = [(int(s), int(i)) for s in held for i in np.nonzero(flag[s] == FLAG_OSQP)[0]]
    pos = sw.pos.to_numpy().astype(np.float64)
    vel = sw.vel.to_numpy().astype(np.float64)
    ustar = sw.ustar.to_numpy().astype(np.float64)
    mask = neighbour_mask_from_lists(sw.nbr.to_numpy(), sw.nbr_count.to_numpy(), N)
    radius, caut, amax = plist_arrays
    F, brake = stage.finish(agents, pos, vel, ustar, mask, radius, caut)
    u = sw.u.to_numpy()
    brakes = sw.brakes.to_numpy()
    fallbacks = sw.fallbacks.to_numpy()
    for (s, i), f, b in zip(agents, F, brake):
        u[s, i] = _clip(f, amax[s])
        brakes[s] += int(b)
        if not is_osqp:
            fallbacks[s] += 1
    sw.u.from_numpy(u)
    sw.brakes.from_numpy(brakes)
    sw.fallbacks.from_numpy(fallbacks)
    return True


def _run(plist, seeds, pos0, vel0, mode, K, precision, record_every, progress):
    from . import engine

    S, N = pos0.shape[0], pos0.shape[1]
    is64 = precision == "f64"
    fdt = np.float64 if is64 else np.float32
    is_osqp = plist[0].cbc_solver == "osqp"
    D = max(p.delay_steps for p in plist)
    H = ((D + 1 + 63) // 64) * 64
    R = (engine.CHUNK_MAX // record_every + 2) if record_every else 1
    sw = engine._state(S, N, H, K, R, is64)
    run, finish, _ = _kernels(mode, is_osqp)

    engine._load_swarm_data(sw, plist, fdt)
    sw.cbc_tol.from_numpy(np.full(S, _tolerance(precision), dtype=fdt))
    sw.cbc_hold.from_numpy(np.zeros(S, dtype=np.int32))
    sw.pos.from_numpy(pos0.astype(fdt))
    sw.vel.from_numpy(vel0.astype(fdt))
    sw.hist.from_numpy(np.broadcast_to(pos0[:, None], (S, H, N, 2)).astype(fdt))
    plist_arrays = tuple(np.array([getattr(p, name) for p in plist], dtype=np.float64)
                         for name in ("radius", "cautiousness", "a_max"))
    stage = OSQPStage(N, plist_arrays[2])

    total = max(p.n_steps for p in plist)
    records_p, records_v = [pos0.copy()[:, None]], [vel0.copy()[:, None]]
    done, chunk = 0, (OSQP_STEPS_PER_CHUNK if is_osqp else 16)
    t_start = time.perf_counter()
    while done < total:
        n = min(chunk, total - done, engine.CHUNK_MAX)
        target = done + n
        base = done // record_every + 1 if record_every else 0
        t0 = time.perf_counter()
        while True:
            run(sw, n, target, record_every or 0, base)
            if not _resolve_held(sw, stage, plist_arrays, N, is_osqp):
                break
            finish(sw, record_every or 0, base)
        failed = sw.failed_step.to_numpy()
        elapsed = time.perf_counter() - t0
        if K < N - 1 and int(sw.nbr_need.to_numpy().max()) > K:
            return None
        if np.any(failed >= 0):
            s = int(np.argmax(failed >= 0))
            k = int(failed[s])
            raise SimulationError(
                f"non-finite state in swarm {s} (seed {seeds[s]}) at step {k} "
                f"(t = {(k + 1) * plist[s].time_step:.6g} s)")
        if record_every:
            count = (done + n) // record_every - (done // record_every)
            if count:
                records_p.append(sw.rec_pos.to_numpy()[:, :count].astype(np.float64))
                records_v.append(sw.rec_vel.to_numpy()[:, :count].astype(np.float64))
        done += n
        if progress is not None:
            progress(done, total)
        if not is_osqp:
            if elapsed < engine.CHUNK_SECONDS / 2:
                chunk = min(engine.CHUNK_MAX, chunk * 2)
            elif elapsed > engine.CHUNK_SECONDS * 2 and chunk > 16:
                chunk //= 2
    wall = time.perf_counter() - t_start

    n_samples = np.maximum(sw.n_samples.to_numpy(), 1)
    fat = sw.sum_phi.to_numpy() / n_samples
    tan = sw.sum_tau.to_numpy() / n_samples
    radii = np.array([p.radius for p in plist])
    min_d = np.sqrt(sw.min_d2.to_numpy().astype(np.float64))
    min_d[radii == 0] = np.nan
    out = {
        "lam": 1.0 - np.maximum(fat, tan),
        "fatness": fat,
        "tangentness": tan,
        "collisions": sw.collisions.to_numpy().astype(np.int64),
        "collisions_window": sw.collisions_window.to_numpy().astype(np.int64),
        "brakes": sw.brakes.to_numpy().astype(np.int64),
        "min_distance": min_d,
        "ring_radius": sw.sum_radius.to_numpy() / n_samples,
        "speed": sw.sum_speed.to_numpy() / n_samples,
        "lp3": sw.lp3.to_numpy().astype(np.int64),
        "fallbacks": sw.fallbacks.to_numpy().astype(np.int64),
        "dt": np.array([p.time_step for p in plist]),
        "delay_steps": np.array([p.delay_steps for p in plist]),
        "wall_seconds": wall,
        "neighbour_mode": mode,
        "neighbour_capacity": K,
        "osqp_solves": stage.solves,
        "osqp_inaccurate": stage.inaccurate,
        "osqp_seconds": stage.seconds,
    }
    if record_every:
        out["positions"] = np.concatenate(records_p, axis=1)
        out["velocities"] = np.concatenate(records_v, axis=1)
        out["times"] = np.arange(out["positions"].shape[1]) * record_every * plist[0].time_step
    return out
