"""Test helper (tests/test_spatial_hash.py): run one neighbour search and one collision pass of the engine on given positions.

``check`` (and its parts ``neighbour_lists``, ``collision_pass``) runs the very Taichi functions a
simulation uses (``tiring.kernels.neighbours.for_mode`` and ``tiring.kernels.collisions.for_mode``:
all pairs or the spatial hash) on B swarms that share ``params`` and returns numpy arrays.
``brute_force`` (and its parts ``brute_neighbours``, ``brute_collisions``) is the numpy reference
(SPEC 2.1 and 2.5 written out directly over every pair).

No ``from __future__ import annotations`` here: it breaks Taichi kernel annotations.
"""

import numpy as np

from tiring import engine, runtime
from tiring.params import Params


def _prepare(params: Params, positions, K, precision, velocities=None):
    pos = np.asarray(positions, dtype=np.float64)
    B, N = pos.shape[0], pos.shape[1]
    if N != params.n_agents:
        raise ValueError(f"positions: {N} agents but params.n_agents = {params.n_agents}")
    runtime.ensure("cpu", precision)
    is64 = precision == "f64"
    float_type = np.float64 if is64 else np.float32
    K = N - 1 if K is None else K
    from tiring.kernels.state import BatchShape

    state = engine.swarm_state(BatchShape(B, N, 1, K, 1, is64), params)
    vel = np.ones_like(pos) if velocities is None else np.asarray(velocities, dtype=np.float64)
    engine.load_swarm_data(state, [params] * B, float_type, agents=(pos, vel))
    return state


def _kernel(kind: str, mode: str):
    import taichi as ti
    from tiring.kernels import cache, collisions, neighbours

    def build():
        build_neighbours = neighbours.for_mode(mode)
        collide = collisions.for_mode(mode)

        if kind == "neighbours":
            @ti.kernel
            def run(state: ti.template()):
                for s in range(state.S):
                    build_neighbours(state, s)
        else:
            @ti.kernel
            def run(state: ti.template()):
                for s in range(state.S):
                    collide(state, s, 0)

        return run

    return cache.kernel(("neighbour_check", kind, mode), build)


def check(params: Params, positions, mode: str, *, K: int | None = None, precision: str = "f64",
          velocities=None) -> dict:
    """Neighbour lists, then one SPEC 2.5 collision pass (as step 0), for B swarms [B, N, 2].

    Returns numpy arrays: ``nbr [B, N, K]`` and ``count [B, N]`` (agent i's neighbours are
    ``nbr[b, i, :count[b, i]]``), ``need [B]`` (the largest count before capacity K, default N - 1,
    cut it), then after the collision pass ``positions``, ``velocities``, ``respawned [B, N]`` (0/1),
    ``collisions [B]``, ``min_d2 [B]`` (squared length; the float type's max when no pair
    counted), and ``nbr_next``, ``count_next``: the lists as the collision pass leaves them (the
    hash builds the next step's lists there, from the positions before any respawn).
    """
    state = _prepare(params, positions, K, precision, velocities)
    _kernel("neighbours", mode)(state)
    out = {"nbr": state.nbr.to_numpy(), "count": state.nbr_count.to_numpy(),
           "need": state.nbr_need.to_numpy()}
    _kernel("collisions", mode)(state)
    out.update({
        "positions": state.pos.to_numpy().astype(np.float64),
        "velocities": state.vel.to_numpy().astype(np.float64),
        "respawned": state.respawned.to_numpy(),
        "collisions": state.collisions.to_numpy(),
        "min_d2": state.min_d2.to_numpy().astype(np.float64),
        "nbr_next": state.nbr.to_numpy(),
        "count_next": state.nbr_count.to_numpy(),
    })
    return out


def neighbour_lists(params: Params, positions, mode: str, *, K: int | None = None,
                    precision: str = "f64"):
    """(nbr [B, N, K], count [B, N], need [B]) from ``check``."""
    out = check(params, positions, mode, K=K, precision=precision)
    return out["nbr"], out["count"], out["need"]


def collision_pass(params: Params, positions, mode: str, *, precision: str = "f64",
                   velocities=None) -> dict:
    """The collision-pass part of ``check``."""
    out = check(params, positions, mode, precision=precision, velocities=velocities)
    return {k: out[k] for k in ("positions", "velocities", "respawned", "collisions", "min_d2")}


def _blocks(p: np.ndarray, block: int = 1024):
    """(rows i0:i1, squared distances [i1 - i0, N]) of one swarm, computed as dx*dx + dy*dy."""
    for i0 in range(0, len(p), block):
        dx = p[i0:i0 + block, None, 0] - p[None, :, 0]
        dy = p[i0:i0 + block, None, 1] - p[None, :, 1]
        dx *= dx
        dy *= dy
        dx += dy
        yield i0, dx


def brute_force(positions, sensing: float, radius: float, *, cutoff: float | None = None,
                collide: bool = True) -> dict:
    """SPEC 2.1 and 2.5 on one swarm's positions [N, 2] (numpy, float64, every pair).

    Returns ``neighbours`` ([i] -> ascending array of j != i with |p_i - p_j|^2 <= l_r^2),
    ``pairs`` (the respawned (i, j) in the order handled), ``positions`` after the respawns,
    ``respawned [N]`` and ``min_d2``: the smallest squared distance over all pairs before any
    respawn, restricted to d^2 < cutoff^2 when ``cutoff`` is given (inf when no pair counts).
    """
    p = np.array(positions, dtype=np.float64)
    N = len(p)
    r = radius
    limit2 = 4 * r * r
    min_d2 = np.inf
    rows = [np.zeros(0, dtype=np.int64) for _ in range(N)]
    close = []  # (i, j), i < j, d^2 < 4 r^2, in (i, j) order
    for i0, d2 in _blocks(p):
        n = len(d2)
        own = (np.arange(n), np.arange(i0, i0 + n))
        if sensing > 0:
            ok = d2 <= sensing * sensing
            ok[own] = False
            ii, jj = np.nonzero(ok)
            split = np.searchsorted(ii, np.arange(1, n))
            for k, js in enumerate(np.split(jj, split)):
                rows[i0 + k] = js
        upper = np.arange(N)[None, :] > np.arange(i0, i0 + n)[:, None]
        ok = upper if cutoff is None else upper & (d2 < cutoff * cutoff)
        if ok.any():
            min_d2 = min(min_d2, float(d2[ok].min()))
        ii, jj = np.nonzero(upper & (d2 < limit2))
        close.extend(zip((ii + i0).tolist(), jj.tolist()))
    respawned = np.zeros(N, dtype=bool)
    pairs = []
    r_safe = None
    if collide and r > 0:
        # agents that have not respawned have not moved, so the pairs found above stay valid
        for i, j in close:
            if respawned[i] or respawned[j]:
                continue
            if r_safe is None:
                r_safe = p.min(axis=0)
            p[i] = r_safe - 4 * r
            p[j] = r_safe - 8 * r
            r_safe = r_safe - 8 * r
            respawned[i] = respawned[j] = True
            pairs.append((i, j))
    if r <= 0:
        min_d2 = np.inf
    return {"neighbours": rows, "pairs": pairs, "positions": p, "min_d2": min_d2,
            "respawned": respawned}


def brute_neighbours(positions, sensing: float) -> list[list[np.ndarray]]:
    """[b][i] -> ascending array of j != i with |p_i - p_j|^2 <= l_r^2 (numpy, float64)."""
    return [brute_force(p, sensing, 0.0)["neighbours"] for p in np.asarray(positions, dtype=float)]


def brute_collisions(positions, radius: float, *, cutoff: float | None = None,
                     collide: bool = True) -> dict:
    """The SPEC 2.5 part of ``brute_force`` for one swarm's positions [N, 2]."""
    out = brute_force(positions, 0.0, radius, cutoff=cutoff, collide=collide)
    return {k: out[k] for k in ("pairs", "positions", "min_d2", "respawned")}
