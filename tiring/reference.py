"""A small, independent numpy model of the ring swarm (SPEC sections 2-4), vectorised over swarms.

It exists to check the Taichi kernels (tests compare trajectories and ``control`` outputs) and as
the speed anchor of ``tiring bench``. Arrays: positions and velocities [S, N, 2] float64.
Only the methods ``none``, ``potential`` and ``gyro`` are modelled here; ORCA is checked against
RVO2 (pyrvo) and CBC against OSQP.
"""
from __future__ import annotations

import numpy as np

from .initial import initial_state


def clip(u: np.ndarray, a_max: float) -> np.ndarray:
    """Scale each [.., 2] vector to 2-norm a_max when longer."""
    n = np.linalg.norm(u, axis=-1, keepdims=True)
    scale = np.where(n > a_max, a_max / np.where(n > 0, n, 1.0), 1.0)
    return u * scale


def desired(pos, vel, pos_delayed, alpha, beta, v0):
    """u* [S, N, 2] from current positions/velocities and delayed positions [S, N, 2]."""
    N = pos.shape[1]
    speed2 = np.sum(vel * vel, axis=-1, keepdims=True)
    total = pos_delayed.sum(axis=1, keepdims=True)
    attraction = total - pos_delayed - (N - 1) * pos
    return beta * (v0 * v0 - speed2) * vel + alpha / (N - 1) * attraction


def neighbour_mask(pos, sensing):
    """[S, N, N] bool: j is a neighbour of i (|p_i - p_j| <= l_r, j != i; none when l_r = 0)."""
    dp = pos[:, :, None, :] - pos[:, None, :, :]
    d2 = np.sum(dp * dp, axis=-1)
    N = pos.shape[1]
    mask = (d2 <= sensing * sensing) & ~np.eye(N, dtype=bool)[None]
    if sensing <= 0:
        mask[:] = False
    return mask


def potential(pos, vel, ustar, sensing, caut):
    """F for potential fields [S, N, 2]."""
    if sensing <= 0:
        return ustar.copy()
    N = pos.shape[1]
    dp = pos[:, :, None, :] - pos[:, None, :, :]  # p_i - p_j
    d = np.linalg.norm(dp, axis=-1)
    mask = neighbour_mask(pos, sensing)
    lower = np.arange(N)[:, None] < np.arange(N)[None, :]
    coincident = np.where(lower, 1.0, -1.0)[None, :, :, None] * np.array([1.0, 0.0])
    direction = np.where(d[..., None] > 0, dp / np.where(d > 0, d, 1.0)[..., None], coincident)
    U = 2.0 * caut / sensing * np.exp(-2.0 * d / sensing)
    return ustar + np.sum(np.where(mask[..., None], U[..., None] * direction, 0.0), axis=2)


def gyro(pos, vel, ustar, sensing, caut):
    """F for gyroscopic steering [S, N, 2] (nearest neighbour, first index on ties)."""
    out = ustar.copy()
    if sensing <= 0:
        return out
    S, N, _ = pos.shape
    mask = neighbour_mask(pos, sensing)
    dp = pos[:, None, :, :] - pos[:, :, None, :]  # p_j - p_i at [s, i, j]
    d2 = np.where(mask, np.sum(dp * dp, axis=-1), np.inf)
    nearest = np.argmin(d2, axis=2)  # first minimum on ties
    has = mask.any(axis=2)
    speed = np.linalg.norm(vel, axis=-1)
    ok = has & (speed > 0)
    s_idx, i_idx = np.nonzero(ok)
    j_idx = nearest[s_idx, i_idx]
    rel = pos[s_idx, j_idx] - pos[s_idx, i_idx]
    v = vel[s_idx, i_idx]
    cr = rel[:, 0] * v[:, 1] - rel[:, 1] * v[:, 0]
    side = np.where(cr >= 0, 1.0, -1.0)
    d = np.linalg.norm(rel, axis=-1)
    U = 2.0 * caut / sensing * np.exp(-2.0 * d / sensing)
    heading = v / speed[s_idx, i_idx][:, None]
    out[s_idx, i_idx] += np.stack([-heading[:, 1], heading[:, 0]], axis=1) * (side * U)[:, None]
    return out


AVOID = {"none": lambda pos, vel, ustar, sensing, caut: ustar, "potential": potential, "gyro": gyro}


def respawn(pos, vel, radius, counts):
    """SPEC 2.5 in place on [S, N, 2] arrays; counts [S] grows by the collisions of each swarm."""
    if radius <= 0:
        return
    S, N, _ = pos.shape
    dp = pos[:, :, None, :] - pos[:, None, :, :]
    d2 = np.sum(dp * dp, axis=-1)
    close = (d2 < 4 * radius * radius) & np.triu(np.ones((N, N), dtype=bool), 1)[None]
    for s in np.nonzero(close.any(axis=(1, 2)))[0]:
        done = np.zeros(N, dtype=bool)
        for i, j in zip(*np.nonzero(close[s])):  # row-major: (i, j) ascending
            if done[i] or done[j]:
                continue
            corner = pos[s].min(axis=0)
            pos[s, i] = corner - 4 * radius
            pos[s, j] = corner - 8 * radius
            vel[s, i] = vel[s, j] = 0.0
            done[i] = done[j] = True
            counts[s] += 1


def simulate(params, seeds, n_steps=None, initial_positions=None, initial_velocities=None):
    """Run ``params`` (none/potential/gyro) for ``n_steps`` steps; return (positions, velocities,
    collisions): [S, n_steps+1, N, 2] trajectories including the initial state, and [S] counts."""
    seeds = list(seeds)
    S, N = len(seeds), params.n_agents
    n_steps = params.n_steps if n_steps is None else n_steps
    pos = np.empty((S, N, 2))
    vel = np.empty((S, N, 2))
    for s, seed in enumerate(seeds):
        pos[s], vel[s] = initial_state(N, params.radius, params.sensing, params.v0, seed)
    if initial_positions is not None:
        pos = np.array(initial_positions, dtype=float)
    if initial_velocities is not None:
        vel = np.array(initial_velocities, dtype=float)
    D, dt = params.delay_steps, params.time_step
    history = [pos.copy()] * (D + 1)  # history[t mod (D+1)] = positions at time t (t <= 0: start)
    traj_p, traj_v = [pos.copy()], [vel.copy()]
    counts = np.zeros(S, dtype=int)
    avoid = AVOID[params.algorithm]
    for k in range(n_steps):
        delayed = history[(k + 1) % (D + 1)]  # time k - D
        ustar = desired(pos, vel, delayed, params.alpha, params.beta, params.v0)
        u = clip(avoid(pos, vel, ustar, params.sensing, params.cautiousness), params.a_max)
        vel = vel + dt * u
        pos = pos + dt * vel
        if params.collisions:
            respawn(pos, vel, params.radius, counts)
        history[(k + 1) % (D + 1)] = pos.copy()
        traj_p.append(pos.copy())
        traj_v.append(vel.copy())
    return np.stack(traj_p, axis=1), np.stack(traj_v, axis=1), counts


def ring_metrics(pos, vel):
    """Fatness Phi and tangentness tau (SPEC section 3) of states: positions and velocities
    [..., N, 2] (length units, length/s) -> two arrays [...]. Phi = 1 - r_min^2 / r_max^2 about the
    swarm's centre (1 if r_max = 0); tau = mean |unit(p - mu) . unit(v)|, a term with d = 0 or
    |v| = 0 counting 1. The one numpy form of these metrics (the engine's is in its kernels)."""
    pos = np.asarray(pos, dtype=float)
    vel = np.asarray(vel, dtype=float)
    mu = pos.mean(axis=-2, keepdims=True)
    x = pos - mu
    d = np.linalg.norm(x, axis=-1)
    speed = np.linalg.norm(vel, axis=-1)
    r_min, r_max = d.min(axis=-1), d.max(axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        phi = np.where(r_max > 0, 1 - r_min**2 / np.where(r_max > 0, r_max, 1) ** 2, 1.0)
        ok = (d > 0) & (speed > 0)
        cosang = np.abs(np.sum(x * vel, axis=-1)) / np.where(ok, d * speed, 1.0)
        tau = np.where(ok, cosang, 1.0).mean(axis=-1)
    return phi, tau


def ring_state(alpha=0.001, delay=2.5, beta=1.0, v0=0.12, n_agents=20):
    """The exact rotating ring of SPEC section 3: (angular speed w, speed s, radius s/w)."""
    from scipy.optimize import brentq

    N = n_agents
    f = lambda w: w * w - alpha * (1 + np.cos(w * delay) / (N - 1))
    w = brentq(f, 1e-9, 10 * np.sqrt(alpha) + 1e-6)
    s = np.sqrt(v0 * v0 + alpha * np.sin(w * delay) / (beta * (N - 1) * w))
    return w, s, s / w
