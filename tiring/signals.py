"""SIGINT and SIGTERM while the command line runs: raised as ``Interrupted``, but never in the
middle of a store's bookkeeping.

``raising()`` (used by ``tiring.cli.main``) makes both signals raise ``tiring.errors.Interrupted``
in the main thread. ``protected()`` marks a short write that must not be cut in two (a session
record, the ``done`` marks): a signal that arrives inside it is held and raised when it ends.
zarr writes through a background event loop, so an exception raised while the main thread waits
for a write would leave that write running and let it land after whatever the ``finally`` blocks
write next (the session record saying "interrupted" could be overwritten by the one it replaces).
Outside the command line (the Python API) nothing here is installed and ``protected()`` does
nothing.
"""
from __future__ import annotations

import contextlib
import signal
import threading

from .errors import Interrupted

SIGNALS = (signal.SIGINT, signal.SIGTERM)
_state = {"depth": 0, "pending": None, "raised": None}


def _handler(signum, frame):
    if _state["depth"] > 0:
        if _state["pending"] is None:
            _state["pending"] = signum
        return
    _state["raised"] = signum
    raise Interrupted(signum)


def check() -> None:
    """Raise ``Interrupted`` again for a signal already raised inside ``raising()`` whose exception
    a library swallowed: Taichi's ``ti.func`` and ``ti.kernel`` decorators catch everything (a bare
    ``except``) while a kernel module is imported, and a run whose first launch imported its
    kernels then went on to its end and exited 0. Called between launches (``Progress.update``)
    and when a command returns; does nothing outside the main thread or without such a signal."""
    signum = _state["raised"]
    if signum is None or threading.current_thread() is not threading.main_thread():
        return
    if _state["depth"] > 0:
        if _state["pending"] is None:
            _state["pending"] = signum
        return
    raise Interrupted(signum)


@contextlib.contextmanager
def raising():
    """While inside, SIGINT and SIGTERM raise ``Interrupted`` (main thread only; the previous
    handlers come back afterwards)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _state["raised"] = None
    previous = {s: signal.signal(s, _handler) for s in SIGNALS}
    try:
        yield
    finally:
        _state["raised"] = None
        for s, handler in previous.items():
            signal.signal(s, handler)


@contextlib.contextmanager
def protected():
    """A signal arriving inside is raised when the block ends (not inside it)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _state["depth"] += 1
    try:
        yield
    finally:
        _state["depth"] -= 1
        if _state["depth"] == 0 and _state["pending"] is not None:
            signum, _state["pending"] = _state["pending"], None
            raise Interrupted(signum)


def settle(timeout: float = 10.0) -> None:
    """Let the reads and writes that zarr's background loop still runs finish (at most
    ``timeout`` seconds): after an interruption the main thread stopped waiting for them, and
    the interpreter's exit would cut them off mid-way (with a traceback on stderr)."""
    import asyncio
    import sys

    mod = sys.modules.get("zarr.core.sync")
    loop = getattr(mod, "loop", [None])[0] if mod is not None else None
    if loop is None or loop.is_closed() or not loop.is_running():
        return

    async def wait_all():
        others = [t for t in asyncio.all_tasks() if t is not asyncio.current_task()]
        if others:
            await asyncio.wait(others, timeout=timeout)

    try:
        asyncio.run_coroutine_threadsafe(wait_all(), loop).result(timeout + 1.0)
    except Exception:  # noqa: BLE001 - best effort: the exit goes on
        pass
