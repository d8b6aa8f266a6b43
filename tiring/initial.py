"""Initial states (SPEC section 5): a square spiral on a lattice and random headings."""
from __future__ import annotations

import numpy as np


def spiral_lattice(n: int) -> np.ndarray:
    """The first ``n`` points of the square spiral (0,0), (1,0), (1,1), (0,1), (-1,1), ...

    Returns [n, 2] float64, lattice units.
    """
    pts = np.zeros((n, 2))
    x = y = 0
    dx, dy = 1, 0
    leg, k, steps_in_leg, legs_done = 1, 1, 0, 0
    while k < n:
        x, y = x + dx, y + dy
        pts[k] = (x, y)
        k += 1
        steps_in_leg += 1
        if steps_in_leg == leg:
            steps_in_leg = 0
            dx, dy = -dy, dx  # turn left
            legs_done += 1
            if legs_done % 2 == 0:
                leg += 1
    return pts


def spacing(radius: float, sensing: float) -> float:
    """Lattice spacing max(5 r, l_r), or 0.1 when that is 0."""
    s = max(5.0 * radius, sensing)
    return s if s > 0 else 0.1


def initial_state(n_agents: int, radius: float, sensing: float, v0: float, seed: int):
    """Positions [N, 2] (length units) and velocities [N, 2] (length/s) for one seed.

    Headings are uniform in [0, 2 pi) from ``numpy.random.default_rng(seed)``; every agent starts at
    speed v0. The seed alone fixes them, whatever batch the swarm runs in.
    """
    pos = spiral_lattice(n_agents) * spacing(radius, sensing)
    heading = np.random.default_rng(int(seed)).uniform(0.0, 2.0 * np.pi, n_agents)
    vel = v0 * np.stack([np.cos(heading), np.sin(heading)], axis=1)
    return pos, vel
