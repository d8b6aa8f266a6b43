"""One module per collision-avoidance method (SPEC section 4); ``tiring.registry`` lists them.

Every module defines::

    NEEDS_NEIGHBOURS: bool
    @ti.func
    def avoid(sw: ti.template(), s, i, u_star) -> vec2   # F before the clip, length/s^2

reading agent i's own state ``sw.pos[s, i]``, ``sw.vel[s, i]``, its neighbours
``sw.nbr[s, i, :sw.nbr_count[s, i]]`` (ascending indices, current non-delayed states) and the
swarm's data (``sw.caut[s]``, ``sw.sensing[s]``, ``sw.radius[s]``, ``sw.dt[s]``, ``sw.a_max[s]``,
``sw.v0[s]``). Counters such as ``sw.brakes[s]`` may be incremented. It must not write any
agent's state: all inputs of a step are computed before any agent moves.
"""
