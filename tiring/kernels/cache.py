"""Compiled kernels and allocated swarm states, reused between simulations of the same shape.

Fields die with ``ti.reset``; ``tiring.runtime.ensure`` calls ``clear`` when it restarts Taichi.
"""
from __future__ import annotations

_kernels: dict = {}
_states: dict = {}


def kernel(key, build):
    if key not in _kernels:
        _kernels[key] = build()
    return _kernels[key]


def state(key, build):
    if key not in _states:
        # keep few states alive: each holds [S, H, N] history buffers
        if len(_states) >= 4:
            _states.pop(next(iter(_states)))
        _states[key] = build()
    return _states[key]


def clear():
    _kernels.clear()
    _states.clear()
