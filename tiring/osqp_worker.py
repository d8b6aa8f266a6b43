"""The OSQP answers to held CBC swarms, in this process or in a child process beside the kernels.

Why a child process. Taichi holds the GIL for a whole kernel launch (measured: an OSQP solve
started in a Python thread waits until the launch returns), so answers computed in the
engine's process leave every kernel thread idle while they run. In the paper's N = 40 crowd
they are about half of a task: 20 swarms of quick-paper's N = 40 cell (c_r 90 and 246, 12000 s)
took 483 s of OSQP in a 600 s run, 6 328 QPs, most of which OSQP cannot finish to 1e-10 and
stops at its 3e5-iteration retry (~0.12 s each). ``Worker`` solves them in child processes,
one per lane, while the kernels go on with the other swarms (``tiring.cbc_stage`` sends swarm s
to lane s % lanes and lets a held swarm lag behind its chunk until its answer is back).

Same answers, bit for bit. Every (swarm, agent) has its own OSQP problem, warm-started from its
own previous solve (``cbc_qp.OSQPStage``), a swarm's requests always go to the same lane, and
each lane answers them in the order they were sent, so an agent's sequence of solves -- and
so every answer -- is the same wherever and whenever they run
(tests/test_cbc.py::test_osqp_worker_same_bits). ``Inline`` answers at once in the calling
process, as every run did before.

The child is ``python -c`` importing this module from the same tiring (no multiprocessing: a
Dask worker is a daemonic process, which multiprocessing forbids to have children, and "spawn"
would re-run a user's unguarded script). It ignores SIGINT (Ctrl-C is the parent's to handle)
and exits when the parent closes its end of the pipe, or dies. Messages are pickles, each after
its length (8 bytes, little-endian); the parent writes from a thread, so a large request never
blocks a launch.
"""
from __future__ import annotations

import os
import pickle
import queue
import select
import signal
import struct
import subprocess
import sys
import threading
import time

from .errors import SimulationError

_HEADER = struct.Struct("<Q")
START_SECONDS = 60.0  # the longest a child may take to start (import numpy and tiring.cbc_qp)


def _read_exact(fd: int, n: int) -> bytes | None:
    """n bytes from fd, or None at end of file."""
    chunks, left = [], n
    while left:
        b = os.read(fd, left)
        if not b:
            return None
        chunks.append(b)
        left -= len(b)
    return b"".join(chunks)


def _frame(obj) -> bytes:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    return _HEADER.pack(len(data)) + data


def _write(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]


def _read_frame(fd: int):
    """The next message from fd; EOFError at end of file."""
    head = _read_exact(fd, _HEADER.size)
    body = None if head is None else _read_exact(fd, _HEADER.unpack(head)[0])
    if body is None:
        raise EOFError
    return pickle.loads(body)


def _answer(qp, request) -> tuple:
    """(F, brake, (solves, inaccurate, seconds) of this request) from ``qp``
    (``cbc_qp.OSQPStage``) for ``request`` = the arguments of ``OSQPStage.finish_rows``."""
    before = (qp.solves, qp.inaccurate, qp.seconds)
    F, brake = qp.finish_rows(*request)
    return F, brake, (qp.solves - before[0], qp.inaccurate - before[1], qp.seconds - before[2])


class Inline:
    """Answers in the calling process, at once: ``send`` solves, ``receive`` hands them over."""

    lanes = 1

    def __init__(self, qp):
        self.qp = qp  # cbc_qp.OSQPStage
        self._done = []

    def send(self, ticket, request, lane: int = 0) -> None:
        """Solve ``request`` = (agents, swarms, rows): the arguments of
        ``cbc_qp.OSQPStage.finish_rows``."""
        self._done.append((ticket, *_answer(self.qp, request)))

    def receive(self, block: bool) -> list:
        """The answers ready: [(ticket, F [len(agents), 2], brake [len(agents)], (solves,
        inaccurate, seconds))], in the order sent."""
        done, self._done = self._done, []
        return done

    def wait(self, timeout: float | None) -> None:
        """Every answer is ready at once (``send`` computed it): nothing to wait for."""

    def close(self) -> None:
        pass


class Worker:
    """One run's requests to the shared child processes (``_Child``), one per lane: the same
    interface as ``Inline``. A swarm's requests always go to the same lane (``send``'s caller
    picks it), so each lane answers its swarms in the order sent."""

    def __init__(self, N: int, a_max, lanes: int):
        self.children = [_Child.get(k) for k in range(lanes)]
        self.runs = [child.open(N, a_max) for child in self.children]
        self.lanes = lanes
        self.pending = 0

    def send(self, ticket, request, lane: int = 0) -> None:
        """As ``Inline.send``, answered later in child ``lane`` (the arrays are copied now)."""
        self.children[lane].send(("finish", self.runs[lane], ticket, request))
        self.pending += 1

    def receive(self, block: bool) -> list:
        """As ``Inline.receive``; with ``block`` and requests pending, waits for at least one."""
        if block:
            self.wait(None)
        while self._read(0.0):
            pass
        done = [answer for child, run in zip(self.children, self.runs) for answer in child.take(run)]
        self.pending -= len(done)
        return done

    def wait(self, timeout: float | None) -> None:
        """Return once an answer to this run is back (``receive`` then has it), or after
        ``timeout`` seconds (None: no limit); at once when none is pending."""
        deadline = None if timeout is None else time.monotonic() + timeout
        pairs = list(zip(self.children, self.runs))
        while self.pending > 0 and not any(child.inbox[run] for child, run in pairs):
            left = None if deadline is None else deadline - time.monotonic()
            if left is not None and left <= 0:
                return
            self._read(left)

    def _read(self, timeout: float | None) -> bool:
        """Read one answer from each child that has one within ``timeout`` seconds (into its
        run's inbox, whichever run it is for); whether any had one."""
        ready, _, _ = select.select([child.fd_in for child in self.children], [], [], timeout)
        for child in self.children:
            if child.fd_in in ready:
                child.read_one()
        return bool(ready)

    def close(self) -> None:
        """Drop this run's problems in the children (answers still in flight are discarded)."""
        for child, run in zip(self.children, self.runs):
            child.close_run(run)


def answerer(qp, in_child: bool, lanes: int = 1):
    """For the problems of ``qp`` (a new ``cbc_qp.OSQPStage``): a ``Worker`` over ``lanes``
    child processes when ``in_child`` and they start (POSIX), else ``Inline``."""
    if in_child and os.name == "posix":
        try:
            return Worker(qp.N, qp.a_max, max(1, lanes))
        except OSError:
            pass
    return Inline(qp)


class _Child:
    """A child process (one per lane), shared by every run of this process and started by
    the first that needs it."""

    _current: dict = {}  # lane -> _Child

    @classmethod
    def get(cls, lane: int) -> "_Child":
        """The running child of ``lane`` (a new one after it died, or in a forked process);
        OSError when none starts."""
        child = cls._current.get(lane)
        if child is None or child.pid != os.getpid() or child.proc.poll() is not None:
            cls._current.pop(lane, None)
            child = cls._current[lane] = cls()
        return child

    def __init__(self):
        root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        code = (f"import sys; sys.path.insert(0, {root!r}); "
                "from tiring.osqp_worker import _main; _main()")
        self.pid = os.getpid()
        self.proc = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE)
        self.fd_in = self.proc.stdout.fileno()
        # the child says it is ready once it has imported tiring.cbc_qp: a child that cannot
        # (another interpreter, a broken environment) is an OSError, and the run answers inline
        ready, _, _ = select.select([self.fd_in], [], [], START_SECONDS)
        try:
            hello = _read_frame(self.fd_in) if ready else None
        except EOFError:
            hello = None
        if hello != ("ready",):
            self.proc.kill()
            self.proc.wait()
            raise OSError("the OSQP worker process did not start")
        self.inbox: dict = {}  # run -> [answers]
        self.runs = 0
        self.outbox: queue.SimpleQueue = queue.SimpleQueue()
        self.writer = threading.Thread(target=self._write_loop, daemon=True,
                                       name="tiring-osqp-writer")
        self.writer.start()

    def _write_loop(self) -> None:
        fd = self.proc.stdin.fileno()
        while True:
            data = self.outbox.get()
            try:
                _write(fd, data)
            except OSError:  # the child died: receive() reports it
                return

    def open(self, N: int, a_max) -> int:
        self.runs += 1
        self.inbox[self.runs] = []
        self.send(("open", self.runs, N, a_max))
        return self.runs

    def send(self, msg) -> None:
        self.outbox.put(_frame(msg))  # pickled here: the writer thread then needs no GIL to write

    def close_run(self, run: int) -> None:
        if self.inbox.pop(run, None) is not None and self.proc.poll() is None:
            self.send(("close", run))

    def read_one(self) -> None:
        """Read one answer into its run's inbox (SimulationError when the child is gone)."""
        try:
            run, ticket, answer = _read_frame(self.fd_in)
        except EOFError:
            raise SimulationError(
                f"the OSQP worker process ended (exit status {self.proc.wait()})") from None
        if run in self.inbox:  # a closed run's late answers are dropped
            self.inbox[run].append((ticket, answer))

    def take(self, run: int) -> list:
        """The run's answers read so far; SimulationError for a request the child could not
        answer (OSQP's failure)."""
        done, self.inbox[run] = self.inbox[run], []
        for _, answer in done:
            if isinstance(answer, str):
                raise SimulationError(answer)
        return [(ticket, *answer) for ticket, answer in done]


def _main() -> None:
    """The child: answer requests until the parent closes the pipe."""
    from . import cbc_qp

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    fd_in = sys.stdin.fileno()
    fd_out = os.dup(sys.stdout.fileno())  # the channel; fd 1 (where OSQP prints) -> /dev/null
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    _write(fd_out, _frame(("ready",)))
    stages: dict = {}
    while True:
        try:
            msg = _read_frame(fd_in)
        except EOFError:
            return
        kind, run = msg[0], msg[1]
        if kind == "open":
            stages[run] = cbc_qp.OSQPStage(msg[2], msg[3])
        elif kind == "close":
            stages.pop(run, None)
        else:
            ticket, request = msg[2], msg[3]
            qp = stages[run]
            try:
                answer = _answer(qp, request)
            except SimulationError as e:
                answer = str(e)
            try:
                _write(fd_out, _frame((run, ticket, answer)))
            except OSError:  # the parent is gone
                return
