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
