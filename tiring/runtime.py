"""The one place where Taichi is started.

``ensure(arch, precision)`` calls ``ti.init`` the first time a simulation needs it, and again (after
``ti.reset``) only when a later call asks for another arch or precision. Importing tiring never
starts Taichi. Precision is Taichi's ``default_fp``, so every ``float`` field and ``vec2`` in the
kernels follows it.
"""
from __future__ import annotations

import contextlib
import os
import sys

from .errors import ConfigError

ARCHS = ("cpu", "gpu", "auto")
PRECISIONS = ("f32", "f64")
DEFAULT_PRECISION = "f64"  # see README "Precision": f32 changes lambda by more than f64 noise
DEFAULT_ARCH = "cpu"

_current: tuple[str, str] | None = None
_actual_arch: str | None = None


def check(arch: str | None, precision: str | None) -> tuple[str, str]:
    arch = DEFAULT_ARCH if arch is None else arch
    precision = DEFAULT_PRECISION if precision is None else precision
    if arch not in ARCHS:
        raise ConfigError(f"arch: {arch!r} is not one of {', '.join(ARCHS)}")
    if precision not in PRECISIONS:
        raise ConfigError(f"precision: {precision!r} is not one of {', '.join(PRECISIONS)}")
    return arch, precision


def ensure(arch: str | None = None, precision: str | None = None):
    """Start (or restart) Taichi for ``arch`` and ``precision``; return the taichi module."""
    global _current, _actual_arch
    arch, precision = check(arch, precision)
    os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "0")  # keep stdout for data
    import taichi as ti

    if _current == (arch, precision):
        return ti
    if _current is not None:
        ti.reset()
        from .kernels import cache

        cache.clear()
    fp = ti.f64 if precision == "f64" else ti.f32
    kwargs = dict(default_fp=fp, default_ip=ti.i32, offline_cache=True, log_level=ti.WARN)
    threads = os.environ.get("TIRING_CPU_THREADS")
    if threads:
        kwargs["cpu_max_num_threads"] = int(threads)
    if arch == "cpu":
        _init(ti, ti.cpu, kwargs)
    elif arch == "gpu":
        _init(ti, ti.gpu, kwargs)
        if ti.lang.impl.current_cfg().arch == ti.cpu:
            ti.reset()
            _current = None
            raise ConfigError("arch: 'gpu' was asked for but Taichi found no CUDA, Vulkan or Metal device")
    else:
        _init(ti, ti.gpu, kwargs)
    _current = (arch, precision)
    _actual_arch = str(ti.lang.impl.current_cfg().arch).split(".")[-1]
    return ti


def _init(ti, arch, kwargs):
    # ti.init prints "[Taichi] Starting on arch=..." to stdout: send it to stderr
    with contextlib.redirect_stdout(sys.stderr):
        ti.init(arch=arch, **kwargs)


def current() -> tuple[str, str] | None:
    return _current


def actual_arch() -> str | None:
    """The backend Taichi runs on ('x64', 'cuda', ...), or None before the first simulation."""
    return _actual_arch
