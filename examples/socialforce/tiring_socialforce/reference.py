"""Independent numpy models of the example's method and rule (no Taichi), for tests.

Arrays: positions, velocities, desired inputs [B, N, 2] float64 (length, length/s, length/s^2).
They are written from the formulas in ``social.py`` and ``flock.py``'s docstrings, not from their
code: pairwise arrays [B, N, N, 2], masks instead of loops.
"""
from __future__ import annotations

import math

import numpy as np

FIELD_OF_VIEW_WEIGHT = 0.5
HALF_VIEW_DEGREES = 100.0
RANGE_PER_SENSING = 0.25
K_ALIGN = 0.2
K_SEPARATE = 2e-4
SOFTENING = 0.01


def clip(u, a_max):
    """Each [.., 2] vector scaled to 2-norm a_max when longer."""
    norm = np.linalg.norm(u, axis=-1, keepdims=True)
    return np.where(norm > a_max, u * (a_max / np.where(norm > 0, norm, 1.0)), u)


def neighbours(pos, sensing):
    """[B, N, N] bool: j is a neighbour of i (j != i, |p_i - p_j| <= l_r; none for l_r = 0)."""
    n = pos.shape[1]
    d = np.linalg.norm(pos[:, :, None] - pos[:, None, :], axis=-1)
    return (d <= sensing) & ~np.eye(n, dtype=bool) & (sensing > 0)


def social_force(pos, vel, u_desired, *, radius, sensing, cautiousness, a_max):
    """F [B, N, 2] of the social force model (social.py), before the clip."""
    n = pos.shape[1]
    dp = pos[:, :, None] - pos[:, None, :]  # [B, i, j, 2]: p_i - p_j
    d = np.linalg.norm(dp, axis=-1)
    index = np.arange(n)
    sign = np.where(index[:, None] < index[None, :], 1.0, -1.0)  # coincident: +x for the lower
    unit = np.where(d[..., None] > 0, dp / np.where(d > 0, d, 1.0)[..., None],
                    np.stack([sign, np.zeros_like(sign)], axis=-1)[None])
    # the angle between the heading and the direction to the neighbour, p_j - p_i = -dp
    speed = np.linalg.norm(vel, axis=-1)[:, :, None]  # [B, i, 1]
    heading_dot = -np.einsum("bik,bijk->bij", vel, dp)
    inside = heading_dot >= speed * d * math.cos(math.radians(HALF_VIEW_DEGREES))
    weight = np.where(inside | (speed == 0) | (d == 0), 1.0, FIELD_OF_VIEW_WEIGHT)
    magnitude = cautiousness * a_max * np.exp((2 * radius - d) / (RANGE_PER_SENSING * sensing)
                                              if sensing > 0 else -np.inf)
    terms = np.where(neighbours(pos, sensing)[..., None], (weight * magnitude)[..., None] * unit, 0.0)
    return u_desired + terms.sum(axis=2)


def flock_desired(pos, vel, pos_delayed, *, sensing, alpha, beta, v0):
    """u* [B, N, 2] of the flocking rule (flock.py) from the current state and the delayed
    positions p(t - t_d) [B, N, 2]."""
    n = pos.shape[1]
    speed2 = np.sum(vel * vel, axis=-1, keepdims=True)
    out = beta * (v0 * v0 - speed2) * vel
    others = pos_delayed.sum(axis=1, keepdims=True) - pos_delayed  # sum over j != i of p_j(t - t_d)
    out = out + alpha / (n - 1) * (others - (n - 1) * pos)
    mask = neighbours(pos, sensing)
    count = mask.sum(axis=2)[..., None]  # [B, N, 1]
    mean_v = np.einsum("bij,bjk->bik", mask.astype(float), vel) / np.maximum(count, 1)
    dp = pos[:, :, None] - pos[:, None, :]
    push = np.where(mask[..., None], dp / (np.sum(dp * dp, axis=-1, keepdims=True) + SOFTENING ** 2), 0.0)
    local = K_ALIGN * (mean_v - vel) + K_SEPARATE * push.sum(axis=2)
    return out + np.where(count > 0, local, 0.0)


def polarisation(vel):
    """[B] |sum_i v_i/|v_i|| / N (agents at rest count 0)."""
    speed = np.linalg.norm(vel, axis=-1, keepdims=True)
    unit = np.where(speed > 0, vel / np.where(speed > 0, speed, 1.0), 0.0)
    return np.linalg.norm(unit.sum(axis=1), axis=-1) / vel.shape[1]


def near_misses(pos, *, radius, sensing):
    """[B] the agents of one state with a neighbour closer than D_s = 2.1 r (social.py's counter
    adds this for the state at the start of every step)."""
    d = np.linalg.norm(pos[:, :, None] - pos[:, None, :], axis=-1)
    close = neighbours(pos, sensing) & (d < 2.1 * radius)
    return close.any(axis=2).sum(axis=1)
