"""Cooperation between processes that write one sweep store: a lock and per-task claims.

Several ``tiring run --grid G --out STORE`` processes (the jobs of a SLURM array, say) may fill
one store on a shared filesystem. Each claims a task before running it by creating
``STORE/.tiring-claims/task-<index>.json`` with ``O_CREAT | O_EXCL`` (atomic on local
filesystems and on NFS v3 and later), so no task runs twice; it removes the claim once the task's
cells are marked done. Short read-modify-write updates shared by all writers (the ``done`` mask
of an algorithm is one chunk; the group attributes hold every session) happen under
``STORE/.tiring-lock``, taken the same way.

A claim or lock is *stale*, and is taken over, when its holder is gone: on the same host, when
its process no longer exists; on any host, when the file has not been refreshed for ``ttl``
seconds (claims: ``TIRING_CLAIM_TTL``, default 600; the holder refreshes its claims every ttl/4
from a background thread). So a writer killed with kill -9 blocks its task for at most ttl
seconds, and not at all for a process on the same host. Hosts' clocks must agree to well under
the ttl.
"""
from __future__ import annotations

import json
import os
import socket
import threading
import time
import uuid

from .errors import SimulationError

CLAIMS_DIR = ".tiring-claims"
LOCK_FILE = ".tiring-lock"
DEFAULT_CLAIM_TTL = 600.0
LOCK_TTL = 60.0  # a lock is held for milliseconds; one this old belongs to a dead writer
LOCK_WAIT = 300.0  # give up (SimulationError) after waiting this long for the lock
HOST = socket.gethostname()


def claim_ttl() -> float:
    from . import env

    return env.value("TIRING_CLAIM_TTL")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, ValueError):
        return True
    return True


def _read(path: str) -> dict | None:
    try:
        with open(path, encoding="utf-8") as f:
            info = json.load(f)
        return info if isinstance(info, dict) else {}
    except FileNotFoundError:
        return None
    except (OSError, ValueError):
        return {}  # being written, or garbage: judged by its age alone


def holder_gone(path: str, info: dict, ttl: float) -> bool:
    """Whether the holder of the claim or lock ``path`` (its contents ``info``) is gone."""
    if info.get("host") == HOST and isinstance(info.get("pid"), int) and not _alive(info["pid"]):
        return True
    try:
        age = time.time() - os.stat(path).st_mtime
    except FileNotFoundError:
        return False
    return age > ttl


def _create(path: str, info: dict) -> bool:
    """Create ``path`` holding ``info`` if it does not exist; False when it does."""
    try:
        fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
    except FileExistsError:
        return False
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        json.dump(info, f)
    return True


def _take_over(path: str, seen: dict) -> None:
    """Remove the stale file ``path`` whose contents were ``seen``. The rename is atomic, so of
    several processes taking it over only one removes it; if what was renamed is not what was
    judged stale (its holder was replaced meanwhile), it is put back."""
    tomb = f"{path}.stale-{uuid.uuid4().hex[:8]}"
    try:
        os.rename(path, tomb)
    except FileNotFoundError:
        return
    now = _read(tomb)
    if seen and now and now.get("token") != seen.get("token"):
        try:
            os.link(tomb, path)
        except OSError:
            pass
    try:
        os.unlink(tomb)
    except FileNotFoundError:
        pass


def _identity(**extra) -> dict:
    return {"pid": os.getpid(), "host": HOST, "time": time.time(), "token": uuid.uuid4().hex, **extra}


class StoreLock:
    """``with StoreLock(store_path):`` serialises short updates between the store's writers."""

    def __init__(self, store_path: str):
        self.path = os.path.join(store_path, LOCK_FILE)
        self.depth = 0
        self.token = None

    def __enter__(self):
        if self.depth == 0:
            deadline = time.monotonic() + LOCK_WAIT
            pause = 0.002
            while True:
                info = _identity()
                if _create(self.path, info):
                    self.token = info["token"]
                    break
                seen = _read(self.path)
                if seen is not None and holder_gone(self.path, seen, LOCK_TTL):
                    _take_over(self.path, seen)
                    continue
                if time.monotonic() > deadline:
                    raise SimulationError(f"store: {self.path!r} has been locked for over "
                                          f"{LOCK_WAIT:g} s by {seen}; is a writer stuck?")
                time.sleep(pause)
                pause = min(2 * pause, 0.05)
        self.depth += 1
        return self

    def __exit__(self, *exc):
        self.depth -= 1
        if self.depth == 0:
            if (_read(self.path) or {}).get("token") == self.token:
                try:
                    os.unlink(self.path)
                except FileNotFoundError:
                    pass
            self.token = None


class Claims:
    """This process's claims on the tasks of one store, refreshed by a background thread."""

    def __init__(self, store_path: str, session: str, ttl: float | None = None):
        self.folder = os.path.join(store_path, CLAIMS_DIR)
        self.session = session
        self.ttl = claim_ttl() if ttl is None else float(ttl)
        self.held: dict[int, str] = {}  # task index -> token
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._refresh, name="tiring-claims", daemon=True)
        self._thread.start()

    def _path(self, index: int) -> str:
        return os.path.join(self.folder, f"task-{index}.json")

    def try_claim(self, index: int) -> bool:
        """Claim task ``index``; False while another live writer holds it."""
        path = self._path(index)
        for _ in range(3):
            info = _identity(session=self.session, task=index)
            try:
                created = _create(path, info)
            except FileNotFoundError:  # the folder is made on first use (and may be removed)
                os.makedirs(self.folder, exist_ok=True)
                continue
            if created:
                with self._lock:
                    self.held[index] = info["token"]
                return True
            seen = _read(path)
            if seen is None:
                continue  # released meanwhile: try again
            if not holder_gone(path, seen, self.ttl):
                return False
            _take_over(path, seen)
        return False

    def holder(self, index: int) -> dict | None:
        """Who holds task ``index`` (None when nobody, or when the holder is gone)."""
        path = self._path(index)
        seen = _read(path)
        if seen is None or holder_gone(path, seen, self.ttl):
            return None
        return seen

    def release(self, index: int) -> None:
        with self._lock:
            token = self.held.pop(index, None)
        path = self._path(index)
        if token is not None and (_read(path) or {}).get("token") == token:
            try:
                os.unlink(path)
            except FileNotFoundError:
                pass

    def close(self) -> None:
        """Release every claim still held and stop refreshing; remove the folder when empty."""
        self._stop.set()
        self._thread.join(timeout=5)
        for index in list(self.held):
            self.release(index)
        try:
            os.rmdir(self.folder)
        except OSError:
            pass  # another writer's claims are still there (or it never existed)

    def _refresh(self) -> None:
        while not self._stop.wait(max(0.05, self.ttl / 4)):
            with self._lock:
                paths = [self._path(i) for i in self.held]
            for p in paths:
                try:
                    os.utime(p)
                except OSError:
                    pass


def active_writers(store_path: str) -> list[dict]:
    """The writers (sessions) holding live claims on the store: [{"host", "pid", "session",
    "tasks"}]."""
    folder = os.path.join(store_path, CLAIMS_DIR)
    try:
        names = sorted(os.listdir(folder))
    except OSError:
        return []
    ttl = claim_ttl()
    writers: dict[tuple, dict] = {}
    for name in names:
        path = os.path.join(folder, name)
        info = _read(path) if name.startswith("task-") and name.endswith(".json") else None
        if not info or holder_gone(path, info, ttl):
            continue
        key = info.get("session") or (info.get("host"), info.get("pid"))
        w = writers.setdefault(key, {"host": info.get("host"), "pid": info.get("pid"),
                                     "session": info.get("session"), "tasks": 0})
        w["tasks"] += 1
    return list(writers.values())
