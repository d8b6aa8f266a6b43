"""CBC's stage in the engine: the in-kernel QP, the held swarms, and the OSQP answers to them.

Every CBC run (``Params(algorithm="cbc")``, both ``cbc_solver`` values) and every CBC
``tiring.control`` goes through ``CBCStage`` (``tiring.registry`` names it; ``tiring.engine``
drives it like any stage, see ``tiring.stage``). The QP maths on the host is ``tiring.cbc_qp``,
the kernels are ``tiring.kernels.cbc_step``.

cbc_solver = "osqp" (the reference, the paper's method): every step, one kernel launch moves the
swarms by the previous step with the host's inputs, then builds the neighbour sets and desired
inputs of the next step and holds before moving, exporting the state; the host solves one QP per
agent with OSQP (``cbc_qp.AgentQP``, one OSQP problem per agent, warm-started from its previous
solution). A QP that OSQP finds primal infeasible, or an agent with a neighbour at d <= D_s,
brakes (F = -v_i).

cbc_solver = "kernel" (the default): the QP is solved exactly in the kernel
(``tiring.kernels.avoid.cbc``), many steps per launch, and every answer checks itself: a
solution must be feasible and satisfy KKT within ``CHECK_TOLERANCE`` x a_max (1e-9 in f64,
1e-4 in f32), a brake must come with a certificate of infeasibility (exact up to round-off).

The fallback design. An agent whose in-kernel answer fails its check is flagged, and its swarm
*holds* at that step: its inputs are computed but it does not move, and it sits out the rest of
the launch while the other swarms go on. After the launch the host sends every flagged agent to
its OSQP problem (exactly the "osqp" stage's solve), and a later launch first moves the held
swarm by that step with those inputs, then continues. So a flagged agent gets the reference
answer at the very step where the check failed, and nothing is approximated silently; each such
agent-step counts one in ``fallbacks`` (Result.fallbacks). The answers are computed in a child
process (``tiring.osqp_worker``; ``OSQP_IN_CHILD``) while the next launches go on: a held swarm
may lag behind the chunk's target until its answer is back, and is caught up by the launch that
resumes it; the run's last chunk, and every chunk of a run with records, ends with every swarm
at the target. The answers are the same bit for bit as in this process (each agent's problem
sees the same solves in the same order), but they no longer stop the kernels. At quick-paper's
N = 40 cell the run's end is set by one deadlocked swarm (c_r = 246, seed 1): 3 939 held steps,
3 930 of them within 12 059 steps, one agent each: 510 s of OSQP that must run one after the
other; no placement of the answers shortens that chain, so the cell is not faster in children
(benchmarks/README.md, "CBC's OSQP answers beside the launches"). What a sweep does instead is
run its next tasks beside the chain: ``advance_steps`` yields where ``advance`` would wait, and
``tiring.sweep`` starts the next launch meanwhile.
What fails the check in practice: RVO2's linear program (tiring.kernels.halfplane) treats lines
within 1e-5 rad as parallel, so it can ignore a constraint that crosses another inside the box,
or call a thin feasible sliver infeasible. QPs at the feasibility boundary (feasible or
infeasible by less than ~1e-10 a_max: CBC deadlocks at large c_r ride hdot = -h^3/c_r) are
decided in the kernel, up to round-off; OSQP decides those within its own tolerance, so there the
two solvers may brake differently. How rare fallbacks are: benchmarks/README.md, section CBC.

Brakes (``brakes``) count braking agent-steps from both sides (kernel and OSQP).
"""
import weakref

import numpy as np

from . import cbc_qp, osqp_worker, registry
from .kernels.avoid.cbc import FLAG_OSQP
from .params import Params, cbc_safety_bound, safety_distance

# the in-kernel check's tolerance relative to a_max, by precision; a negative value sends every
# QP to OSQP
CHECK_TOLERANCE = {"f64": 1e-9, "f32": 1e-4}
OSQP_STEPS_PER_CHUNK = 64  # steps per launch (and between progress calls) of the "osqp" solver
# the in-kernel solver's held agents are answered in a child process beside the launches
# (tiring.osqp_worker; the same answers); False: in this process, between launches
OSQP_IN_CHILD = True


def osqp_lanes() -> int:
    """Child processes for the held agents' answers: as many as the CPU threads of the kernels,
    1 on a GPU, so that deadlocks in several swarms are answered side by side (quick-paper's
    N = 40 cell gained nothing from a second child: one swarm's chain of answers sets its end;
    benchmarks/README.md)."""
    from . import runtime

    return runtime.cpu_thread_count() or 1


def safety_bound_ok(swarm_params) -> np.ndarray:
    """Per parameter set, whether l_r >= D_s + (cbrt(4 c_r a_max) + 2 v_max)^2 / (4 a_max)
    (the paper's condition for CBC to guarantee safety); [len(swarm_params)] bool."""
    return np.array([cbc_safety_bound(p.sensing, p.radius, p.cautiousness, p.a_max, p.v0)
                     for p in swarm_params], dtype=bool)


def skip_thresholds(swarm_params):
    """(D1^2, (S1/4)^2) per swarm for the kernel's exact fast path: S1 = cbrt(4.571 a_max c_r),
    D1 = D_s + S1^2 / (4 a_max) (see tiring/kernels/avoid/cbc.py)."""
    a = np.array([p.a_max for p in swarm_params], dtype=np.float64)
    c = np.array([p.cautiousness for p in swarm_params], dtype=np.float64)
    d_s = safety_distance(np.array([p.radius for p in swarm_params], dtype=np.float64))
    s1 = np.cbrt(4.571 * a * c)
    d1 = d_s + s1 * s1 / (4.0 * a)
    return d1 * d1, (s1 / 4.0) ** 2


def _tolerance(precision: str) -> float:
    return float(CHECK_TOLERANCE[precision])


def _kernel(kind: str, mode: str, force: bool = False, rule=None):
    from .kernels import cache, cbc_step

    if kind == "run":
        return cache.kernel(("cbc run", mode, force, rule.name, rule.origin),
                            lambda: cbc_step.make_run_kernel(mode, force, rule))
    return cache.kernel(("cbc solve", mode), lambda: cbc_step.make_solve_kernel(mode))


class _Exchange:
    """Host buffers between ``advance`` launches of one run (see ``CBCStage._answer_held``)."""

    def __init__(self, S, N, K):
        from .kernels import cbc_step as c

        # three buffers the kernel takes (columns: tiring.kernels.cbc_step), and views of them
        self.swarm_io = np.zeros((S, 5), dtype=np.int32)
        self.agent_f = np.zeros((S, N, 8))
        self.agent_i = np.zeros((S, N, K + 3), dtype=np.int32)
        self.resume, self.hold = self.swarm_io[:, c.RESUME], self.swarm_io[:, c.HOLD]
        self.add = self.swarm_io[:, c.ADD_BRAKES:c.ADD_FALLBACKS + 1]
        self.step = self.swarm_io[:, c.STEP]
        self.u, self.state = self.agent_f[..., c.U_IN:c.U_IN + 2], self.agent_f[..., c.STATE:]
        self.take, self.flag = self.agent_i[..., c.TAKE], self.agent_i[..., c.FLAG]
        self.nbr = self.agent_i[..., c.COUNT:]  # (count, neighbours...)

    def launch(self, advance, state, steps):
        """One ``advance`` launch; ``steps`` = (n_iter, target, record_every, record_base)."""
        advance(state, steps, self.swarm_io, self.agent_f, self.agent_i)


class CBCStage:
    """CBC's stage (``tiring.stage`` describes the interface): loads the CBC fields of the state
    (check tolerance, fast-path thresholds, no swarm held) and answers held agents with OSQP."""

    chunk = None  # the "osqp" solver's runs: OSQP_STEPS_PER_CHUNK

    def __init__(self, state, swarm_params, mode: str, precision: str, float_type):
        self.state, self.swarm_params, self.mode = state, swarm_params, mode
        self.is_osqp = swarm_params[0].cbc_solver == "osqp"
        self.rule = registry.get_rule(swarm_params[0].rule)
        self.chunk = OSQP_STEPS_PER_CHUNK if self.is_osqp else None
        S = len(swarm_params)
        state.cbc_tol.from_numpy(np.full(S, _tolerance(precision), dtype=float_type))
        d2, q2 = skip_thresholds(swarm_params)
        state.cbc_skip_d2.from_numpy(d2.astype(float_type))
        state.cbc_skip_q2.from_numpy(q2.astype(float_type))
        state.cbc_hold.from_numpy(np.zeros(S, dtype=np.int32))
        self.radius, self.caut, self.a_max = (
            np.array([getattr(p, name) for p in swarm_params], dtype=np.float64)
            for name in ("radius", "cautiousness", "a_max"))
        self.qp = cbc_qp.OSQPStage(state.N, self.a_max)
        self.exchange = None
        self.total = max(p.n_steps for p in swarm_params)  # the run's steps (the engine's)
        self.answers = None  # tiring.osqp_worker.Inline or Worker, from the first held swarm
        self.tickets = 0
        self.sent = {}  # ticket -> (swarms, agents) of the answers in flight
        self.waiting = set()  # the swarms whose answers are in flight
        self.counts = np.zeros(3)  # OSQP solves, inaccurate solves, seconds of the run

    # ---- runs ----

    def advance(self, n: int, target: int, record_every: int, record_base: int):
        """Launches up to step ``target`` and hands the held swarms' agents to OSQP between
        them. With records, and in the run's last chunk, it returns with every swarm at
        ``target``; otherwise a swarm whose answer is still being computed (in the child
        process, ``tiring.osqp_worker``) may lag behind it, and a later launch resumes it and
        catches it up."""
        for wait in self.advance_steps(n, target, record_every, record_base):
            wait(None)

    def advance_steps(self, n: int, target: int, record_every: int, record_base: int):
        """``advance`` as a generator (``tiring.stage``): where it would wait for answers, it
        yields ``wait`` instead, so that the caller may run something else meanwhile (another
        batch's launches: ``tiring.sweep``) and resume it later."""
        state = self.state
        if self.exchange is None:
            self.exchange = _Exchange(state.S, state.N, state.K)
        kernel = _kernel("run", self.mode, self.is_osqp, self.rule)
        settle = record_every != 0 or target >= self.total
        lag = max(n, self._resume_answered(target))
        while lag or (settle and self.waiting):
            if lag:
                self.exchange.launch(kernel, state, (lag, target, record_every, record_base))
                self._send_held()
            else:
                yield self.wait
            lag = self._resume_answered(target)

    def wait(self, timeout: float | None) -> None:
        """Return once an answer in flight is back, or after ``timeout`` seconds (None: no
        limit)."""
        if self.answers is not None:
            self.answers.wait(timeout)

    def _send_held(self) -> None:
        """After a launch: send the flagged agents of the swarms that newly hold to OSQP, one
        request per lane (swarm s always to lane s % lanes)."""
        ex, N = self.exchange, self.state.N
        held = [int(s) for s in np.nonzero(ex.hold)[0] if s not in self.waiting]
        if not held:
            return
        if self.answers is None:
            in_child = OSQP_IN_CHILD and not self.is_osqp
            self.answers = osqp_worker.answerer(self.qp, in_child, osqp_lanes())
            weakref.finalize(self, self.answers.close)
        lanes = self.answers.lanes
        for lane in range(lanes):
            new = [s for s in held if s % lanes == lane]
            if not new:
                continue
            sub = ex.flag[new] == FLAG_OSQP
            agents = [(new[a], int(i)) for a, i in zip(*np.nonzero(sub))]
            rows = ex.state[new]
            nb = ex.nbr[new]
            mask = cbc_qp.neighbour_mask_from_lists(nb[..., 1:], nb[..., 0], N)
            self.tickets += 1
            self.waiting.update(new)
            self.sent[self.tickets] = (new, agents)
            request = (agents, new, (rows[..., 0:2], rows[..., 2:4], rows[..., 4:6], mask,
                                     self.radius[new], self.caut[new]))
            self.answers.send(self.tickets, request, lane)

    def _resume_answered(self, target: int) -> int:
        """Stage the answers that are back for the next launch, which resumes their swarms: the
        steps it needs to bring them to ``target``, 0 when none is back."""
        ex = self.exchange
        ex.resume[:] = 0
        if self.answers is None:
            return 0
        lag = 0
        for ticket, F, brake, counts in self.answers.receive(False):
            swarms, agents = self.sent.pop(ticket)
            self.counts += counts
            ex.take[swarms] = 0
            ex.add[swarms] = 0
            for (s, i), f, b in zip(agents, F, brake):
                ex.u[s, i] = cbc_qp.clip(f, self.a_max[s])
                ex.take[s, i] = 1
                ex.add[s, 0] += int(b)
                if not self.is_osqp:
                    ex.add[s, 1] += 1
            ex.resume[swarms] = 1
            self.waiting.difference_update(swarms)
            lag = max(lag, target - int(ex.step[swarms].min()))
        return lag

    def extra(self, S_real: int) -> dict:
        """``cbc_safe [S]`` (the paper's safety bound holds), ``osqp_solves``,
        ``osqp_inaccurate`` (solves that ended without OSQP's "solved" status), ``osqp_seconds``."""
        solves, inaccurate, seconds = self.counts
        return {"osqp_solves": int(solves), "osqp_inaccurate": int(inaccurate),
                "osqp_seconds": float(seconds),
                "cbc_safe": safety_bound_ok(self.swarm_params[:S_real])}

    # ---- control ----

    def solve(self, clip: bool):
        """The in-kernel answer alone for the loaded state: (F [S, N, 2] float64, flag [S, N])
        with flag 0 solved and checked, 1 failed its check, 2 brake; F before the 2-norm clip
        unless ``clip``."""
        _kernel("solve", self.mode)(self.state, 1 if clip else 0)
        return self.state.u.to_numpy().astype(np.float64), self.state.cbc_flag.to_numpy()

    def control(self, pos, vel, ustar) -> np.ndarray:
        """cbc_solver "osqp": every agent by OSQP (neighbour sets on the host, SPEC 2.1).
        cbc_solver "kernel": the in-kernel solver, agents failing its check finished by OSQP.
        One OSQP problem serves every agent of the call."""
        B, N = pos.shape[:2]
        a = self.swarm_params[0].a_max
        radius, caut = self.radius[:B], self.caut[:B]
        if self.is_osqp:
            mask = cbc_qp.neighbour_mask(pos, np.full(B, self.swarm_params[0].sensing))
            agents = [(s, i) for s in range(B) for i in range(N)]
            F, _ = self.qp.finish(agents, (pos, vel, ustar), mask, radius, caut, shared_key=0)
            return np.array([cbc_qp.clip(f, a) for f in F]).reshape(B, N, 2)
        u, flag = self.solve(clip=True)
        u, flag = u[:B], flag[:B]
        agents = [tuple(x) for x in np.argwhere(flag == FLAG_OSQP)]
        if agents:
            state = self.state
            mask = cbc_qp.neighbour_mask_from_lists(state.nbr.to_numpy()[:B], state.nbr_count.to_numpy()[:B], N)
            F, _ = self.qp.finish(agents, (pos, vel, ustar), mask, radius, caut, shared_key=0)
            for (s, i), f in zip(agents, F):
                u[s, i] = cbc_qp.clip(f, a)
        return u



def kernel_solve(params: Params, pos, vel, ustar, *, clip: bool = False, arch=None,
                 precision="f64"):
    """The in-kernel answer alone for B states: (F [B, N, 2] float64, flag [B, N] int, the
    state) with flag 0 solved and checked, 1 failed its check (the OSQP stage would finish it),
    2 brake. ``clip=False`` returns F before the 2-norm clip. For tests and diagnostics."""
    from . import engine

    stage, (pos, _, _) = engine.control_stage(params, pos, vel, ustar, arch=arch,
                                              precision=precision)
    F, flag = stage.solve(clip)
    B = pos.shape[0]
    return F[:B], flag[:B], stage.state
