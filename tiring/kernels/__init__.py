"""Taichi code only. Nothing here runs ``ti.init``: ``tiring.runtime.ensure`` does, once.

Modules: ``state`` (the fields of a batch of swarms), ``common`` (clip, desired input, D_s, small
helpers), ``step`` (one Euler step composed from the parts below, and the kernels built from it),
``neighbours`` (neighbour sets), ``pairs`` (the all-pairs mode's Verlet pair lists),
``spatial_hash`` (the grid, its cell walk, neighbour sets through it), ``collisions`` (the respawn
rule and the collision passes), ``halfplane`` (RVO2's linear programs), ``cbc_step`` (CBC's
step kernels: a swarm holds for the host's OSQP answers and resumes, driven by
``tiring.cbc_stage``), ``cache`` (compiled kernels and
allocated states, dropped when Taichi restarts), and ``avoid/`` (one module per
collision-avoidance method, each defining ``avoid(state, s, i, u_star) -> vec2``).
"""
