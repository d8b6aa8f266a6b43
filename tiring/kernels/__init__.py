"""Taichi code only. Nothing here runs ``ti.init``: ``tiring.runtime.ensure`` does, once.

Modules: ``state`` (the fields of a batch of swarms), ``common`` (clip, desired input, small
helpers), ``neighbours`` (neighbour sets), ``step`` (one Euler step and the kernels built from it),
``cache`` (compiled kernels and allocated states, dropped when Taichi restarts), and ``avoid/``
(one module per collision-avoidance method, each defining ``avoid(sw, s, i, u_star) -> vec2``).
"""
