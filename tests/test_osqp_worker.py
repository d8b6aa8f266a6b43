"""tiring.osqp_worker: the child process answers CBC's held agents exactly as this process does,
and fails loudly, never silently.

The requests are random CBC states (two swarms of 8 agents, every agent sent, several rounds so
that each agent's OSQP problem is warm-started from its own previous solves); the reference is
``Inline``, the in-process answers every run used before the child existed.
"""
import os
import signal
import sys

import numpy as np
import pytest

from tiring import cbc_qp, osqp_worker
from tiring.errors import SimulationError

pytestmark = pytest.mark.skipif(os.name != "posix", reason="the child process is POSIX only")

N = 8
A_MAX = np.array([0.6, 0.6, 0.6])


def requests(rounds=4, seed=4):
    """[(agents, swarms, rows)] for swarms 0 and 2 of 3: crowded random states."""
    rng = np.random.default_rng(seed)
    swarms = [0, 2]
    out = []
    for _ in range(rounds):
        pos = rng.uniform(-0.4, 0.4, (2, N, 2))
        vel = rng.normal(0, 0.2, (2, N, 2))
        ustar = rng.normal(0, 1.0, (2, N, 2))
        mask = cbc_qp.neighbour_mask(pos, np.full(2, 1.0))
        rows = (pos, vel, ustar, mask, np.array([0.02, 0.02]), np.array([1.0, 100.0]))
        agents = [(s, i) for s in swarms for i in range(N)]
        out.append((agents, swarms, rows))
    return out


def answers(answerer, reqs):
    got = []
    for ticket, req in enumerate(reqs):
        answerer.send(ticket, req)
        got += answerer.receive(block=True)
    while len(got) < len(reqs):
        got += answerer.receive(block=True)
    return got


def test_child_answers_are_inline_bits():
    reqs = requests()
    inline = answers(osqp_worker.Inline(cbc_qp.OSQPStage(N, A_MAX)), reqs)
    worker = osqp_worker.answerer(cbc_qp.OSQPStage(N, A_MAX), in_child=True, lanes=1)
    assert isinstance(worker, osqp_worker.Worker)
    child = answers(worker, reqs)
    worker.close()
    assert [t for t, *_ in child] == list(range(len(reqs)))
    for (t1, F1, b1, c1), (t2, F2, b2, c2) in zip(inline, child):
        assert t1 == t2
        np.testing.assert_array_equal(F1, F2)
        np.testing.assert_array_equal(b1, b2)
        assert c1[:2] == c2[:2]  # solves, inaccurate
    assert sum(c[0] for *_, c in child) > 0 and any(not b.all() for _, _, b, _ in child)


def test_runs_share_the_child_and_keep_their_own_problems():
    """Two runs interleaved in one child: each gets what it would alone."""
    reqs = requests(rounds=3, seed=5)
    alone = answers(osqp_worker.Inline(cbc_qp.OSQPStage(N, A_MAX)), reqs)
    a = osqp_worker.Worker(N, A_MAX, 2)
    b = osqp_worker.Worker(N, A_MAX, 1)
    assert a.children[0] is b.children[0] and a.runs[0] != b.runs[0]
    for ticket, req in enumerate(reqs):
        a.send(ticket, req, lane=1)  # every request of run a in its second child
        b.send(ticket, req)
    got_a, got_b = [], []
    while len(got_a) < len(reqs) or len(got_b) < len(reqs):
        got_a += a.receive(block=len(got_a) < len(reqs))
        got_b += b.receive(block=len(got_b) < len(reqs))
    for got in (got_a, got_b):
        for (_, F1, _, _), (_, F2, _, _) in zip(alone, got):
            np.testing.assert_array_equal(F1, F2)
    a.close()
    b.close()


def test_child_ignores_ctrl_c_and_its_death_is_an_error():
    worker = osqp_worker.Worker(N, A_MAX, 1)
    proc = worker.children[0].proc
    proc.send_signal(signal.SIGINT)  # Ctrl-C reaches the whole process group: the parent's
    reqs = requests(rounds=1)
    assert len(answers(worker, reqs)) == 1 and proc.poll() is None
    proc.kill()
    proc.wait()
    worker.send(1, reqs[0])
    with pytest.raises(SimulationError, match="OSQP worker process ended"):
        worker.receive(block=True)
    again = osqp_worker.Worker(N, A_MAX, 1)  # the next run starts a new child
    assert again.children[0].proc is not proc and len(answers(again, reqs)) == 1
    again.close()


def test_no_child_means_inline(monkeypatch):
    """A child that cannot start (here: an interpreter that exits at once) leaves the run to
    answer in this process."""
    monkeypatch.setattr(osqp_worker._Child, "_current", {})
    monkeypatch.setattr(sys, "executable", "/bin/false")
    qp = cbc_qp.OSQPStage(N, A_MAX)
    assert isinstance(osqp_worker.answerer(qp, in_child=True, lanes=2), osqp_worker.Inline)
    assert isinstance(osqp_worker.answerer(qp, in_child=False), osqp_worker.Inline)
