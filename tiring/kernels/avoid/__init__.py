"""One module per built-in collision-avoidance method (SPEC section 4).

``tiring.registry`` declares each (``Method``: c_r range, counters, scratch fields, stage, and
``avoid = "tiring.kernels.avoid.<name>:avoid"``) through the same contract as a plug-in; that
contract, what an ``avoid`` may read and write, is docs/METHODS.md. Every module defines::

    @ti.func
    def avoid(state: ti.template(), s, i, u_star) -> vec2   # F before the clip, length/s^2
"""
