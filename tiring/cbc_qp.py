"""CBC's quadratic program on the host: numpy and OSQP, no Taichi (the paper's per-agent solve).

For agent i with neighbours N_i, CBC's input is F = argmin |u - u*|^2 subject to one linear
constraint n_ij . u <= bn_ij per neighbour (``constraints``, SPEC formula in float64) and the box
|u_x|, |u_y| <= a_max; a neighbour at d <= D_s, or a QP that OSQP finds primal infeasible, brakes
(F = -v_i). ``AgentQP`` is one agent's QP as one OSQP problem, set up once with a fixed dense
sparsity and updated every step, warm-started from its previous solution (eps 1e-10 relative to
a_max, polished; a solve that does not reach OSQP's "solved" status is retried from a cold start,
then with 3e5 iterations). ``OSQPStage`` finishes a list of agents with one AgentQP each.

The cbc_solver = "osqp" runs answer every agent here; the in-kernel solver
(``tiring.kernels.avoid.cbc``) sends here only the agents whose answer fails its own check
(``tiring.cbc_stage``).
"""
import contextlib
import os
import sys
import time

import numpy as np

from .errors import SimulationError
from .params import safety_distance

OSQP_SETTINGS = dict(eps_abs=1e-10, eps_rel=1e-10, eps_prim_inf=1e-9, eps_dual_inf=1e-9,
                     max_iter=20000, polishing=True, polish_refine_iter=10, verbose=False,
                     warm_starting=True)
OSQP_MAX_ITER_HARD = 300_000  # the last retry of a QP that did not converge (see AgentQP)
BIG = 1e20  # |bound| above this is passed to OSQP as +-infinity / -1e20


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


@contextlib.contextmanager
def stdout_silenced():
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
        with stdout_silenced():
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


def clip(u, a):
    """u [2] scaled to 2-norm a when it is longer (SPEC 2.3, as the kernels' clip)."""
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

    def finish(self, agents, state, mask, radius, caut, shared_key=None):
        """F (before the clip) and brake flags of the agents [(s, i), ...]; ``state`` = (pos,
        vel, ustar), each [S, N, 2]; mask [S, N, N] (neighbours), radius, caut [S]. -> (F [len,
        2], brake [len]). ``shared_key``: one OSQP problem for all agents (control calls)
        instead of one each."""
        swarms = sorted({s for s, _ in agents})
        sl = np.asarray(swarms, dtype=np.int64)
        pos, vel, ustar = state
        rows = (pos[sl], vel[sl], ustar[sl], mask[sl], np.asarray(radius)[sl],
                np.asarray(caut)[sl])
        return self.finish_rows(agents, swarms, rows, shared_key=shared_key)

    def finish_rows(self, agents, swarms, rows, *, shared_key=None):
        """``finish`` given only the rows of the agents' swarms: ``swarms`` ascending, ``rows`` =
        (pos, vel, ustar [len(swarms), N, 2], mask [len(swarms), N, N], radius, caut
        [len(swarms)]), row k of each belonging to swarm swarms[k]; agents [(s, i), ...] name
        swarms, not rows (the problems stay keyed by swarm). Each agent's answer depends on its
        own rows and its problem's previous solves only (``tiring.osqp_worker`` relies on it)."""
        pos, vel, ustar, mask, radius, caut = rows
        t0 = time.perf_counter()
        index = {s: k for k, s in enumerate(swarms)}
        sl = np.asarray(swarms, dtype=np.int64)
        n, bn, pre = constraints(pos, vel, mask, radius, caut, self.a_max[sl])
        F = np.zeros((len(agents), 2))
        brake = np.zeros(len(agents), dtype=bool)
        with stdout_silenced():
            for row, (s, i) in enumerate(agents):
                k = index[s]
                if pre[k, i]:
                    brake[row] = True
                    F[row] = -vel[k, i]
                    continue
                o = self.others[i]
                qp = self.problem(shared_key if shared_key is not None else (s, i))
                u, accurate = qp.solve(ustar[k, i], n[k, i, o], bn[k, i, o], self.a_max[s])
                self.solves += 1
                self.inaccurate += 0 if accurate else 1
                if u is None:
                    brake[row] = True
                    F[row] = -vel[k, i]
                else:
                    F[row] = u
        self.seconds += time.perf_counter() - t0
        return F, brake
