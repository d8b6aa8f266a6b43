"""The one place where Taichi is started.

``ensure(arch, precision)`` calls ``ti.init`` the first time a simulation needs it, and again (after
``ti.reset``) only when a later call asks for another arch or precision. Importing tiring never
starts Taichi. Precision is Taichi's ``default_fp``, so every ``float`` field and ``vec2`` in the
kernels follows it.

Threads. On CPU, Taichi's default splits a kernel's outermost range-for into
``cpu_max_num_threads`` blocks of at least 512 iterations, so a batch of fewer than 1024 swarms ran
on one thread. ``make_cpu_multithreading_loop=False`` leaves the loop to Taichi's thread pool,
which hands out blocks of ``default_cpu_block_dim`` iterations (32): a batch of up to 32 swarms
still ran on one thread, 48 on 1.5. One swarm per block is no better: neighbouring swarms' scalars
(``step``, the counters and accumulators, [S] fields) share cache lines that two threads then write
at every step (potential N = 20: 14-27% more CPU). So the engine's swarm loops take their block
from ``swarm_block``: 16 swarms (a 64-byte line of i32 or two of f64 per block, none shared) where
a batch has at least 2 such blocks per thread, fewer for small batches, so that every thread gets
work (benchmarks/README.md "Swarms to threads"). ``TIRING_CPU_THREADS`` sets the thread count
(default: every core Taichi sees).

Offline cache. Taichi's kernel cache does not key on every compile setting (a kernel built with
the multithreading pass was served to a run without it), so each combination of the settings
that shape code gets its own cache directory under Taichi's cache path
(``TI_OFFLINE_CACHE_FILE_PATH`` or ``~/.cache/taichi/ticache``): ``settings_key`` names it.
"""
from __future__ import annotations

import contextlib
import hashlib
import os
import sys

from .errors import ConfigError

ARCHS = ("cpu", "gpu", "auto")  # auto: the GPU where there is one, else the CPU
PRECISIONS = ("f32", "f64")
DEFAULT_PRECISION = "f64"  # see README "Precision": f32 changes lambda by more than f64 noise
DEFAULT_ARCH = "cpu"

_current: tuple[str, str] | None = None
_actual_arch: str | None = None


def check(arch: str | None, precision: str | None) -> tuple[str, str]:
    """(arch, precision) with the defaults filled in; ConfigError for an unknown one, and for
    ``gpu`` where no GPU backend is found (``gpu_backend``: probed once per process)."""
    arch = DEFAULT_ARCH if arch is None else arch
    precision = DEFAULT_PRECISION if precision is None else precision
    if arch not in ARCHS:
        raise ConfigError(f"arch: {arch!r} is not one of {', '.join(ARCHS)}")
    if precision not in PRECISIONS:
        raise ConfigError(f"precision: {precision!r} is not one of {', '.join(PRECISIONS)}")
    if arch == "gpu" and gpu_backend() is None:
        raise ConfigError("arch: 'gpu' was asked for but Taichi found no CUDA, Vulkan or Metal "
                          "device here (use --arch cpu, or auto to take a GPU only where there is one)")
    return arch, precision


_PROBE = ("import os, sys\n"
          "os.environ['ENABLE_TAICHI_HEADER_PRINT'] = '0'\n"
          "import taichi as ti\n"
          "ti.init(arch=ti.gpu, log_level=ti.ERROR, offline_cache=False)\n"
          "print('tiring-backend', str(ti.lang.impl.current_cfg().arch).split('.')[-1])\n")
_gpu_probe: list = []  # [backend name or None] once probed


def gpu_backend() -> str | None:
    """The GPU backend Taichi finds ('cuda', 'vulkan', 'metal', ...), or None. Asked in a child
    process (``ti.init(arch=ti.gpu)`` crashes the process on some machines without a GPU, and
    cannot be undone in this one), once per process; a child that crashes or finds only the CPU
    means None."""
    if not _gpu_probe:
        import subprocess

        env = {k: v for k, v in os.environ.items() if k != "TI_OFFLINE_CACHE_FILE_PATH"}
        try:
            out = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True,
                                 timeout=300, env=env, stdin=subprocess.DEVNULL)
            words = [l.split() for l in out.stdout.splitlines() if l.startswith("tiring-backend ")]
            found = words[-1][1] if out.returncode == 0 and words else None
        except (OSError, subprocess.SubprocessError):
            found = None
        _gpu_probe.append(None if found in (None, "x64", "arm64", "cpu") else found)
    return _gpu_probe[0]


def ensure(arch: str | None = None, precision: str | None = None):
    """Start (or restart) Taichi for ``arch`` and ``precision``; return the taichi module."""
    global _current, _actual_arch
    arch, precision = check(arch, precision)
    os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "0")  # keep stdout for data
    from . import signals

    with signals.protected():  # taichi turns an exception inside its import into ImportError
        import taichi as ti

    if _current == (arch, precision):
        return ti
    if _current is not None:
        ti.reset()
        from .kernels import cache

        cache.clear()
    kwargs = init_kwargs(ti, arch, precision)
    # 'auto': the GPU where the probe found one, else the CPU ('gpu' without one was refused)
    _init(ti, ti.cpu if arch == "cpu" or gpu_backend() is None else ti.gpu, kwargs)
    _current = (arch, precision)
    _actual_arch = str(ti.lang.impl.current_cfg().arch).split(".")[-1]
    return ti


def cores() -> int:
    """The CPU cores this process may run on (its affinity; the machine's count where that is
    unknown): the default number of worker processes of a sweep or a tune."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def cpu_threads() -> int | None:
    """The thread count asked for with TIRING_CPU_THREADS (None: Taichi's default, every core)."""
    from . import env

    return env.value("TIRING_CPU_THREADS")


def settings_key(arch: str, precision: str, kwargs: dict) -> str:
    """A short name for the settings that shape compiled code (the offline cache's directory)."""
    import taichi as ti

    shaping = {k: v for k, v in kwargs.items() if k not in ("log_level", "offline_cache",
                                                              "offline_cache_file_path")}
    text = repr((ti.__version__, arch, precision, sorted((k, str(v)) for k, v in shaping.items())))
    return f"{arch}-{precision}-" + hashlib.sha1(text.encode()).hexdigest()[:12]


def init_kwargs(ti, arch: str, precision: str) -> dict:
    """The ``ti.init`` keyword arguments for ``arch`` and ``precision`` (without ``arch``)."""
    fp = ti.f64 if precision == "f64" else ti.f32
    kwargs = dict(default_fp=fp, default_ip=ti.i32, offline_cache=True, log_level=ti.WARN,
                  make_cpu_multithreading_loop=False)
    threads = cpu_threads()
    if threads:
        kwargs["cpu_max_num_threads"] = threads
    base = os.environ.get("TI_OFFLINE_CACHE_FILE_PATH") or ti.lang.impl.default_cfg().offline_cache_file_path
    kwargs["offline_cache_file_path"] = os.path.join(base, settings_key(arch, precision, kwargs))
    return kwargs


def _init(ti, arch, kwargs):
    # the cache path is an argument here; Taichi warns when the variable it overrides is also set
    saved = os.environ.pop("TI_OFFLINE_CACHE_FILE_PATH", None)
    try:
        # ti.init prints "[Taichi] Starting on arch=..." to stdout: send it to stderr
        with contextlib.redirect_stdout(sys.stderr):
            ti.init(arch=arch, **kwargs)
    finally:
        if saved is not None:
            os.environ["TI_OFFLINE_CACHE_FILE_PATH"] = saved


SWARM_BLOCK = 16  # swarms per block of the engine's swarm loops on CPU (``swarm_block``)
SWARM_BLOCKS_PER_THREAD = 2  # the fewest blocks a thread gets where the batch allows


def swarm_block(S: int) -> int | None:
    """The block of a kernel's swarm loop over ``S`` swarm slots (``ti.loop_config(block_dim=)``,
    after ``ensure``): on CPU SWARM_BLOCK, or for a batch of fewer than SWARM_BLOCKS_PER_THREAD
    such blocks per thread the power of two that gives each thread that many (at least 1);
    None (Taichi's default) on a GPU."""
    threads = cpu_thread_count()
    return None if threads is None else block_for(S, threads)


def block_for(S: int, threads: int) -> int:
    """``swarm_block`` for ``S`` swarm slots on ``threads`` CPU threads."""
    per = max(1, S // (SWARM_BLOCKS_PER_THREAD * threads))
    return min(SWARM_BLOCK, 1 << (per.bit_length() - 1))


def idle_share(swarms: int, slots: int, threads: int) -> float:
    """The share of ``threads`` threads' time that a swarm loop over ``slots`` slots, ``swarms``
    of them stepping (the rest padding, which costs nothing), leaves idle at its end when every
    swarm costs the same. Taichi's pool hands out the blocks (``block_for(slots, threads)``) one
    at a time in order, each to the first free thread: the full blocks go round the threads, so
    the busiest holds ceil(full / threads) of them, and the last, partial block goes to a thread
    with floor(full / threads). A sweep task of 240 swarms on 2 threads is 15 blocks of 16: one
    thread idles for a block at the end of every launch, 1/16 of the time; two such tasks, 30
    blocks, leave none (``tiring.sweep._launch_groups``)."""
    b = block_for(slots, threads)
    full, part = divmod(swarms, b)
    span = max(-(-full // threads) * b, (full // threads) * b + part)
    return 1.0 - swarms / (threads * span) if span else 0.0


def cpu_thread_count() -> int | None:
    """Threads of Taichi's CPU backend (after ``ensure``); None when it runs on a GPU."""
    import taichi as ti

    cfg = ti.lang.impl.current_cfg()
    return int(cfg.cpu_max_num_threads) if cfg.arch in (ti.x64, ti.arm64) else None


def current() -> tuple[str, str] | None:
    return _current


def actual_arch() -> str | None:
    """The backend Taichi runs on ('x64', 'cuda', ...), or None before the first simulation."""
    return _actual_arch


_machine: dict = {}


def provenance(precision: str) -> dict:
    """What computes here: host, CPU model, tiring version and git commit (None outside a
    checkout), Taichi version, the backend Taichi runs on (after ``ensure``) and the precision.
    The machine and version parts are read once per process."""
    if not _machine:
        import platform
        import socket
        from importlib import metadata

        from . import __version__

        cpu = platform.processor() or platform.machine()
        try:
            with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
                names = [l.split(":", 1)[1].strip() for l in f if l.startswith("model name")]
            cpu = names[0] if names else cpu
        except OSError:
            pass
        try:
            taichi_version = metadata.version("taichi")
        except metadata.PackageNotFoundError:
            taichi_version = None
        _machine.update(host=socket.gethostname(), cpu=cpu, tiring_version=__version__,
                        tiring_commit=_commit(), taichi_version=taichi_version)
    return {**_machine, "arch": actual_arch(), "precision": precision}


def _commit() -> str | None:
    """The git commit of the checkout tiring runs from (None when it is not one)."""
    import subprocess

    here = os.path.dirname(os.path.abspath(__file__))
    try:
        out = subprocess.run(["git", "-C", here, "rev-parse", "--short=12", "HEAD"],
                             capture_output=True, text=True, timeout=10, stdin=subprocess.DEVNULL)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None if out.returncode == 0 else None
