"""Spatial hash (issue 3): neighbour sets and collision passes equal brute force; whole runs with
the hash forced on and off are identical; neighbour-list overflow grows the lists and redoes."""
import numpy as np
import pytest

import tiring
import neighbour_check as nc
from tiring import engine
from tiring.memory import HASH_LIST_PACKED_MAX, HASH_LIST_START, neighbour_list_start, packing_bound

# (sensing l_r, radius r): no sensing, l_r < 2r, l_r > 2r
CASES = [(0.0, 0.05), (0.04, 0.05), (0.3, 0.05)]
K_MAX = 128


def states(N: int, h: float, r: float, rng) -> np.ndarray:
    """Four swarms [4, N, 2]: random (about 5 agents per h-disc, far from the origin), clumped
    (a tight clump with coincident agents inside the random cloud), spread (sparse over a wide box,
    so the cells outnumber the buckets and are hashed) and sprawled (a few agents 1e5 away, so the
    cell count per axis hits its cap)."""
    L = np.sqrt(N * np.pi * h * h / 5.0)
    out = np.empty((4, N, 2))
    out[0] = rng.uniform(0, L, (N, 2)) + [1000.0, -500.0]
    out[1] = rng.uniform(0, L, (N, 2)) - [3.0e3, 7.0e3]
    m = min(N, 60)
    centre = out[1, 0]
    ang = rng.uniform(0, 2 * np.pi, m)
    rad = 1.5 * r * np.sqrt(rng.uniform(0, 1, m))
    out[1, :m] = centre + np.stack([rad * np.cos(ang), rad * np.sin(ang)], axis=1)
    out[1, m // 2] = out[1, 0]  # coincident agents
    if N > 2:
        out[1, -1] = out[1, 1]
    out[1] = out[1][rng.permutation(N)]
    out[2] = rng.uniform(0, 30 * L, (N, 2))
    out[3] = rng.uniform(0, L, (N, 2))
    far = max(1, N // 50)
    out[3, :far] = rng.uniform(-1e5, 1e5, (far, 2))
    out[3] = out[3][rng.permutation(N)]
    return out


def assert_lists(out, ref, b, which=""):
    count = out["count" + which][b]
    for i, want in enumerate(ref):
        got = out["nbr" + which][b, i, :count[i]]
        assert np.array_equal(got, want), (which, b, i, got, want)
    if not which:
        assert out["need"][b] == max((len(w) for w in ref), default=0)


@pytest.mark.parametrize("N", [2, 50, 500, 5000])
def test_hash_equals_brute_force(N):
    rng = np.random.default_rng(N)
    K = min(N - 1, K_MAX)
    for lr, r in CASES:
        h = max(lr, 2 * r)
        pos = states(N, h, r, rng)
        p = tiring.Params(algorithm="potential", n_agents=N, sensing=lr, radius=r)
        out = nc.check(p, pos, "hash", K=K)
        for b in range(len(pos)):
            col = nc.brute_force(pos[b], lr, r, cutoff=h)
            ref = col["neighbours"]
            assert max((len(w) for w in ref), default=0) <= K
            assert_lists(out, ref, b)
            if lr > 0:  # the lists the collision pass builds for the next step
                assert_lists(out, ref, b, "_next")
            assert out["collisions"][b] == len(col["pairs"])
            assert np.array_equal(out["respawned"][b].astype(bool), col["respawned"])
            assert np.array_equal(out["positions"][b], col["positions"])
            assert np.all(out["velocities"][b][col["respawned"]] == 0)
            assert np.all(out["velocities"][b][~col["respawned"]] == 1)
            if np.isfinite(col["min_d2"]):
                assert out["min_d2"][b] == pytest.approx(col["min_d2"], rel=1e-12, abs=1e-300)
            else:
                assert out["min_d2"][b] == np.finfo(np.float64).max
        if N >= 50 and lr > 0:
            assert out["collisions"][1] > 0 and out["need"][1] >= 20  # the clump did its job


def test_hash_equals_all_pairs_kernel():
    """Bit for bit against the all-pairs kernels (same arithmetic); min_d2 wherever it is below
    max(l_r, 2r), which is all the hash promises."""
    N = 500
    rng = np.random.default_rng(7)
    for lr, r in CASES:
        h = max(lr, 2 * r)
        pos = states(N, h, r, rng)
        p = tiring.Params(algorithm="potential", n_agents=N, sensing=lr, radius=r)
        a = nc.check(p, pos, "hash", K=K_MAX)
        b = nc.check(p, pos, "all_pairs", K=K_MAX)
        assert np.array_equal(a["count"], b["count"])
        for s in range(len(pos)):
            for i in range(N):
                c = a["count"][s, i]
                assert np.array_equal(a["nbr"][s, i, :c], b["nbr"][s, i, :c])
        for key in ("need", "positions", "velocities", "respawned", "collisions"):
            assert np.array_equal(a[key], b[key]), key
        close = b["min_d2"] < h * h
        assert np.array_equal(a["min_d2"][close], b["min_d2"][close])
        assert np.all(a["min_d2"][~close] == np.finfo(np.float64).max)


FIELDS = ("lam", "fatness", "tangentness", "collisions", "collisions_window", "brakes",
          "min_distance", "ring_radius", "speed", "positions", "velocities")


def run_both(params, seeds, **kw):
    a = tiring.simulate(params.replace(neighbours="hash"), seeds, **kw)
    b = tiring.simulate(params.replace(neighbours="all_pairs"), seeds, **kw)
    assert a.extra["neighbour_mode"] == "hash" and b.extra["neighbour_mode"] == "all_pairs"
    for name in FIELDS:
        x, y = getattr(a, name), getattr(b, name)
        assert np.array_equal(x, y), name
    return a, b


# The potential tests first, gyro's after them: the engine keeps the four states it made last
# (each with its compiled kernels), so potential's two N = 200 states (hash K = 32, all pairs
# K = 199) serve the overflow tests too instead of being built again after gyro's two.

def test_whole_run_identical_potential():
    """N = 200 from the SPEC 5 lattice (pairs exactly l_r apart at the start), low cautiousness so
    that agents collide and respawn (the grid follows them to the lower left)."""
    p = tiring.Params(algorithm="potential", n_agents=200, radius=0.05, sensing=0.25,
                      cautiousness=0.05, t_end=40, window=20)
    a, _ = run_both(p, [0, 1], record_every=400)
    assert np.all(a.collisions > 0)
    assert np.all(a.min_distance < 0.25)  # below max(l_r, 2r): the hash's value is exact


def test_overflow_grows_and_redoes():
    """A clump of 100 agents inside one sensing disc needs 99 neighbours per agent: the hash starts
    with capacity 32, notices, grows to 128 and redoes the batch; the result equals all-pairs."""
    N = 200
    p = tiring.Params(algorithm="potential", n_agents=N, radius=0.05, sensing=0.25,
                      cautiousness=0.05, t_end=3, window=1)
    rng = np.random.default_rng(5)
    pos, vel = tiring.initial.initial_state(N, 0.05, 0.25, 0.12, 5)
    pos[:100] = rng.uniform(-0.08, 0.08, (100, 2))  # all 100 within 0.23 of each other
    pos[100:] += 10.0
    assert neighbour_list_start(p.replace(neighbours="hash")) < 99
    a, _ = run_both(p, [5], initial_positions=pos[None], initial_velocities=vel[None],
                    record_every=400)
    assert a.extra["neighbour_capacity"] >= 99
    assert a.collisions[0] > 0


@pytest.mark.parametrize("algorithm", ["potential", "cbc"])
def test_overflow_past_the_cap_stops_with_an_error(monkeypatch, algorithm):
    """Growing the lists would pass TIRING_MAX_NEIGHBOUR_MB: the engine stops and says so (CBC,
    whose stage holds swarms for OSQP, grows its lists through the same engine)."""
    N = 200
    p = tiring.Params(algorithm=algorithm, n_agents=N, radius=0.05, sensing=0.25,
                      cautiousness=0.05, t_end=0.5, window=0.1, neighbours="hash")
    pos, vel = tiring.initial.initial_state(N, 0.05, 0.25, 0.12, 5)
    pos[:100] = np.random.default_rng(5).uniform(-0.08, 0.08, (100, 2))
    monkeypatch.setenv("TIRING_MAX_NEIGHBOUR_MB", "0.1")
    with pytest.raises(tiring.SimulationError, match="TIRING_MAX_NEIGHBOUR_MB"):
        tiring.simulate(p, [5], initial_positions=pos[None], initial_velocities=vel[None],
                        record_every=400)


def test_whole_run_identical_gyro_ties():
    """gyro picks the first nearest neighbour in index order: on the start lattice every agent has
    up to four nearest neighbours at exactly the same distance."""
    p = tiring.Params(algorithm="gyro", n_agents=200, radius=0.02, sensing=0.3,
                      cautiousness=0.5, t_end=15, window=5)
    run_both(p, [3], record_every=400)


def test_auto_mode_uses_crossover():
    assert engine.neighbour_mode(tiring.Params(n_agents=engine.HASH_CROSSOVER - 1)) == "all_pairs"
    assert engine.neighbour_mode(tiring.Params(n_agents=engine.HASH_CROSSOVER)) == "hash"
    assert engine.neighbour_mode(tiring.Params(n_agents=10, neighbours="hash")) == "hash"
    assert engine.neighbour_mode(tiring.Params(n_agents=5000, neighbours="all_pairs")) == "all_pairs"


def test_list_start_is_the_packing_bound():
    """The hash's lists start at the packing bound where it is small: no placement of discs that
    do not overlap gives an agent more neighbours (the hexagonal packing of spacing 2r, the
    densest, centred on the agent or on a hole of the lattice, stays under it)."""
    p = tiring.Params(n_agents=100, radius=0.15, sensing=1.0, neighbours="hash")
    assert packing_bound(p) == 57 and neighbour_list_start(p) == 57
    r, l_r = p.radius, p.sensing
    k = np.arange(-12, 13)
    a, b = np.meshgrid(k, k)
    lattice = 2 * r * np.stack([a + b / 2, b * np.sqrt(3) / 2], axis=-1).reshape(-1, 2)
    for centre in ([0.0, 0.0], [r, r / np.sqrt(3)], [r, 0.0]):  # on a disc, a hole, an edge
        d = np.linalg.norm(lattice - lattice[np.argmin(np.linalg.norm(lattice - centre, axis=1))],
                           axis=1)
        assert 0 < np.sum((d > 0) & (d <= l_r)) <= packing_bound(p)
    # point agents, or a bound over HASH_LIST_PACKED_MAX (small discs, wide sensing): grow on demand
    assert neighbour_list_start(p.replace(radius=0.0)) == HASH_LIST_START
    assert packing_bound(p.replace(radius=0.05)) > HASH_LIST_PACKED_MAX
    assert neighbour_list_start(p.replace(radius=0.05)) == HASH_LIST_START
    assert neighbour_list_start(p.replace(n_agents=20)) == 19  # never over N - 1


def test_crowded_start_keeps_its_first_lists():
    """Figure 7's cell at N = 80 (r = 0.15, l_r = 1) from the SPEC start: agents collide and
    respawn, the lists never pass the packing bound, so the batch is never redone, and the run
    equals all pairs."""
    p = tiring.Params(algorithm="gyro", n_agents=80, radius=0.15, sensing=1.0, cautiousness=0.05,
                      t_end=30, window=10)
    a, b = run_both(p, [0, 1])
    assert a.extra["neighbour_capacity"] == neighbour_list_start(p.replace(neighbours="hash"))
    assert np.all(a.collisions > 0)
