"""The all-pairs mode's Verlet pair lists (tiring/kernels/pairs.py) change nothing: the same
trajectories, bit for bit, as the plain all-pairs scan, through respawns and list rebuilds."""
import numpy as np
import pytest

import tiring
from tiring.kernels import cache, pairs


def _run(monkeypatch, max_n, params, seeds):
    monkeypatch.setattr(pairs, "MAX_N", max_n)
    cache.clear()  # states (and so kernels) are built again with or without pair lists
    try:
        res = tiring.simulate(params, seeds, record_every=50, precision="f64")
        state = next(iter(cache._states.values()))
        listed = state.pair_count.to_numpy()[: len(seeds)] if state.pair_lists else None
    finally:
        cache.clear()
    return res, listed


@pytest.mark.parametrize("algorithm,caut", [("potential", 0.02), ("orca", 2.68)])
def test_pair_lists_exact(monkeypatch, algorithm, caut):
    p = tiring.Params(algorithm=algorithm, radius=0.15, sensing=1.0, cautiousness=caut,
                      t_end=45.0, window=20.0)
    seeds = list(range(12))
    ref, none = _run(monkeypatch, 0, p, seeds)
    got, listed = _run(monkeypatch, 64, p, seeds)
    assert none is None and listed is not None
    np.testing.assert_array_equal(got.positions, ref.positions)
    np.testing.assert_array_equal(got.velocities, ref.velocities)
    for name in ("lam", "collisions", "min_distance", "lp3"):
        np.testing.assert_array_equal(getattr(got, name), getattr(ref, name))
    if algorithm == "potential":
        assert ref.collisions.sum() > 0  # respawns happened (the lists were rebuilt after them)
    # the lists are in use and leave pairs out (a spread swarm has fewer than all 190 listed)
    assert np.all(listed >= 0) and np.any(listed < 190)


def _lattice_crowd(S, N, spacing, seed=0):
    """[S, N, 2] positions: the N points of a hexagonal lattice nearest its centre, jittered by
    1% of the spacing, and [S, N, 2] velocities of speed 0.5 in random directions."""
    rng = np.random.default_rng(seed)
    pts = np.array([(i * spacing + (j % 2) * spacing / 2, j * spacing * np.sqrt(0.75))
                    for j in range(-6, 7) for i in range(-6, 7)])
    pts = pts[np.argsort((pts ** 2).sum(1), kind="stable")[:N]]
    pos = pts[None] + rng.normal(0.0, 0.01 * spacing, (S, N, 2))
    angle = rng.uniform(0.0, 2 * np.pi, (S, N))
    return pos, 0.5 * np.stack([np.cos(angle), np.sin(angle)], -1)


def test_orca_lists_exact_in_a_crowd(monkeypatch):
    """N = 40 in a tight lattice: agents with more than orca.SMALL_SORT neighbours take their
    half-planes from the pair pass by list slot (orca.agent_lines); the same trajectories bit for
    bit as the per-agent path without pair lists (lines in list order instead of RVO2's differ
    by ~1e-14 here)."""
    from tiring.kernels.avoid import orca

    p = tiring.Params(algorithm="orca", n_agents=40, radius=0.15, sensing=1.0, cautiousness=1.35,
                      t_end=10.0, window=5.0)
    pos, vel = _lattice_crowd(8, 40, 0.4)
    runs = []
    for max_n in (0, 64):
        monkeypatch.setattr(pairs, "MAX_N", max_n)
        cache.clear()
        try:
            runs.append(tiring.simulate(p, range(8), record_every=50, precision="f64",
                                        initial_positions=pos, initial_velocities=vel))
        finally:
            cache.clear()
    ref, got = runs
    assert ref.extra["neighbour_mode"] == got.extra["neighbour_mode"] == "all_pairs"
    x = got.positions
    d = np.linalg.norm(x[:, :, :, None] - x[:, :, None, :], axis=-1)
    assert ((d <= p.sensing).sum(-1) - 1).max() > orca.SMALL_SORT
    np.testing.assert_array_equal(got.positions, ref.positions)
    np.testing.assert_array_equal(got.velocities, ref.velocities)
    np.testing.assert_array_equal(got.lp3, ref.lp3)
