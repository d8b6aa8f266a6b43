"""Test helpers: run one neighbour search or one collision pass of the engine on given positions.

``neighbour_lists`` and ``collision_pass`` run the very Taichi functions a simulation uses
(``tiring.kernels.neighbours.all_pairs`` / ``tiring.kernels.spatial_hash``), for B swarms that share
``params``, and return numpy arrays. ``brute_neighbours`` and ``brute_collisions`` are the numpy
references (SPEC 2.1 and 2.5 written out directly).

No ``from __future__ import annotations`` here: it breaks Taichi kernel annotations.
"""

import numpy as np

from . import engine, runtime
from .params import Params


def _prepare(params: Params, positions, K, precision, velocities=None):
    pos = np.asarray(positions, dtype=np.float64)
    B, N = pos.shape[0], pos.shape[1]
    if N != params.n_agents:
        raise ValueError(f"positions: {N} agents but params.n_agents = {params.n_agents}")
    runtime.ensure("cpu", precision)
    is64 = precision == "f64"
    fdt = np.float64 if is64 else np.float32
    K = N - 1 if K is None else K
    sw = engine._state(B, N, 1, K, 1, is64)
    engine._load_swarm_data(sw, [params] * B, fdt)
    sw.pos.from_numpy(pos.astype(fdt))
    vel = np.ones_like(pos) if velocities is None else np.asarray(velocities, dtype=np.float64)
    sw.vel.from_numpy(vel.astype(fdt))
    return sw


def _kernel(kind: str, mode: str):
    import taichi as ti
    from .kernels import cache, step

    def build():
        if kind == "neighbours":
            func = step.neighbour_func(mode)

            @ti.kernel
            def run(sw: ti.template()):
                for s in range(sw.S):
                    func(sw, s)
        else:
            func = step.collision_func(mode)

            @ti.kernel
            def run(sw: ti.template()):
                for s in range(sw.S):
                    func(sw, s, 0)
        return run

    return cache.kernel(("neighbour_check", kind, mode), build)


def neighbour_lists(params: Params, positions, mode: str, *, K: int | None = None,
                    precision: str = "f64"):
    """Neighbour lists of positions [B, N, 2] built with ``mode`` ('all_pairs' or 'hash').

    Returns (nbr [B, N, K] int, count [B, N] int, need [B] int): agent i's neighbours are
    ``nbr[b, i, :count[b, i]]``; ``need`` is the largest count before the capacity K (default
    N - 1) cut it.
    """
    sw = _prepare(params, positions, K, precision)
    _kernel("neighbours", mode)(sw)
    return sw.nbr.to_numpy(), sw.nbr_count.to_numpy(), sw.nbr_need.to_numpy()


def collision_pass(params: Params, positions, mode: str, *, precision: str = "f64",
                   velocities=None) -> dict:
    """One SPEC 2.5 collision pass (as step 0) on positions [B, N, 2] with ``mode``.

    Returns positions and velocities after the respawns, ``respawned [B, N]`` (0/1),
    ``collisions [B]`` and ``min_d2 [B]`` (squared length; the float type's max when no pair
    counted).
    """
    sw = _prepare(params, positions, None, precision, velocities)
    _kernel("collisions", mode)(sw)
    return {
        "positions": sw.pos.to_numpy().astype(np.float64),
        "velocities": sw.vel.to_numpy().astype(np.float64),
        "respawned": sw.respawned.to_numpy(),
        "collisions": sw.collisions.to_numpy(),
        "min_d2": sw.min_d2.to_numpy().astype(np.float64),
    }


def brute_neighbours(positions, sensing: float) -> list[list[np.ndarray]]:
    """[b][i] -> ascending array of j != i with |p_i - p_j|^2 <= l_r^2 (numpy, float64)."""
    pos = np.asarray(positions, dtype=np.float64)
    out = []
    for p in pos:
        rows = []
        if sensing <= 0:
            rows = [np.zeros(0, dtype=np.int64) for _ in range(len(p))]
        else:
            for i in range(len(p)):
                dp = p[i] - p
                d2 = dp[:, 0] * dp[:, 0] + dp[:, 1] * dp[:, 1]
                ok = d2 <= sensing * sensing
                ok[i] = False
                rows.append(np.flatnonzero(ok))
        out.append(rows)
    return out


def brute_collisions(positions, radius: float, *, cutoff: float | None = None,
                     collide: bool = True) -> dict:
    """SPEC 2.5 on one swarm's positions [N, 2] (numpy): the pairs handled in (i, j) order.

    Returns ``pairs`` (the respawned (i, j) in order), ``positions`` after the respawns and
    ``min_d2``: the smallest squared distance over the pairs examined while neither agent had
    respawned, restricted to d^2 < cutoff^2 when ``cutoff`` is given (None: all pairs; inf when
    no pair counts).
    """
    p = np.array(positions, dtype=np.float64)
    N = len(p)
    r = radius
    limit2 = 4 * r * r
    respawned = np.zeros(N, dtype=bool)
    resp_rank = np.full(N, np.iinfo(np.int64).max)  # rank i*N + j of the pair that respawned it
    pairs = []
    r_safe = None
    orig = p.copy()
    # colliding candidates by rows (positions of agents that have not respawned do not change)
    for i in range(N - 1):
        if respawned[i] or not collide:
            continue
        dp = orig[i] - orig[i + 1:]
        d2 = dp[:, 0] * dp[:, 0] + dp[:, 1] * dp[:, 1]
        for jj in np.flatnonzero(d2 < limit2):
            j = i + 1 + jj
            if respawned[j]:
                continue
            if r_safe is None:
                r_safe = p.min(axis=0)
            p[i] = r_safe - 4 * r
            p[j] = r_safe - 8 * r
            r_safe = r_safe - 8 * r
            respawned[i] = respawned[j] = True
            resp_rank[i] = resp_rank[j] = i * N + j
            pairs.append((i, j))
            break
    min_d2 = np.inf
    for i in range(N - 1):
        dp = orig[i] - orig[i + 1:]
        d2 = dp[:, 0] * dp[:, 0] + dp[:, 1] * dp[:, 1]
        rank = i * N + np.arange(i + 1, N)
        ok = (rank <= resp_rank[i]) & (rank <= resp_rank[i + 1:])
        if cutoff is not None:
            ok &= d2 < cutoff * cutoff
        if ok.any():
            min_d2 = min(min_d2, float(d2[ok].min()))
    return {"pairs": pairs, "positions": p, "min_d2": min_d2, "respawned": respawned}
