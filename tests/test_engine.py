"""The engine against physics (SPEC 3), the respawn rule (SPEC 2.5) and an independent numpy model."""
import numpy as np
import pytest

import tiring
from tiring import reference
from tiring.params import Params


def test_ring_radius_and_lambda_match_physics():
    w, s, radius = reference.ring_state()
    assert abs(radius - 3.716) < 1e-3
    res = tiring.simulate(Params(algorithm="none", radius=0.0, t_end=6000, window=1000), range(4))
    assert np.all(np.abs(res.ring_radius - radius) / radius < 0.01)
    assert np.all(res.lam > 0.95)
    assert np.all(np.abs(res.speed - s) / s < 0.01)
    assert np.all(res.collisions == 0)


@pytest.mark.parametrize("algorithm,radius,sensing,caut", [
    ("none", 0.0, 1.0, 1.0),
    ("potential", 0.1, 0.5, 0.2),
    ("gyro", 0.1, 0.5, 0.3),
    ("potential", 0.0, 0.0, 0.5),
])
def test_trajectory_matches_numpy_model(algorithm, radius, sensing, caut):
    p = Params(algorithm=algorithm, radius=radius, sensing=sensing, cautiousness=caut,
               t_end=400 * (min(radius / 0.24, 0.015) if radius else 0.015), window=1.0)
    n = p.n_steps
    res = tiring.simulate(p, [3, 4], record_every=1)
    ref_p, ref_v, counts = reference.simulate(p, [3, 4], n)
    assert res.positions.shape == (2, n + 1, 20, 2)
    np.testing.assert_allclose(res.positions, ref_p, atol=1e-9)
    np.testing.assert_allclose(res.velocities, ref_v, atol=1e-9)
    np.testing.assert_array_equal(res.collisions, counts)


def _one_step(pos, vel, radius, n_agents):
    """Run one step with u = 0 (alpha = beta = 0) from a crafted state; return (pos, vel, res)."""
    p = Params(algorithm="none", n_agents=n_agents, radius=radius, alpha=0.0, beta=0.0,
               dt=0.01, t_end=0.01, window=0.01)
    res = tiring.simulate(p, [0], record_every=1, initial_positions=pos[None],
                          initial_velocities=vel[None])
    return res.positions[0, -1], res.velocities[0, -1], res


def _far(n, start=10.0):
    return np.array([[start + 3.0 * k, 5.0] for k in range(n)])


def test_respawn_head_on_pair():
    r = 0.1
    pos = np.vstack([[[0.0, 0.0], [0.25, 0.0]], _far(2)])
    vel = np.zeros((4, 2))
    vel[0], vel[1] = [3.0, 0.0], [-3.0, 0.0]  # after the move: at 0.03 and 0.22, 0.19 < 2r
    p1, v1, res = _one_step(pos, vel, r, 4)
    moved = pos + 0.01 * vel
    corner = moved.min(axis=0)
    np.testing.assert_allclose(p1[0], corner - 4 * r, atol=1e-12)
    np.testing.assert_allclose(p1[1], corner - 8 * r, atol=1e-12)
    np.testing.assert_array_equal(v1[:2], 0.0)
    np.testing.assert_allclose(p1[2:], moved[2:], atol=1e-12)
    assert res.collisions[0] == 1
    assert res.collisions_window[0] == 1
    assert abs(res.min_distance[0] - 0.19) < 1e-9


def test_respawn_two_pairs_in_one_step():
    r = 0.1
    pos = np.array([[0.0, 0.0], [0.15, 0.0], [5.0, 5.0], [5.0, 5.15], [20.0, 0.0]])
    vel = np.zeros((5, 2))
    vel[4] = [0.0, -100.0]  # agent 4 moves to y = -1: it defines the corner's y
    p1, v1, res = _one_step(pos, vel, r, 5)
    moved = pos + 0.01 * vel
    corner = moved.min(axis=0)  # (0, -1)
    np.testing.assert_allclose(p1[0], corner - 4 * r)
    np.testing.assert_allclose(p1[1], corner - 8 * r)
    corner2 = corner - 8 * r  # the second pair sees the first pair's respawned agents
    np.testing.assert_allclose(p1[2], corner2 - 4 * r)
    np.testing.assert_allclose(p1[3], corner2 - 8 * r)
    np.testing.assert_allclose(p1[4], moved[4])
    np.testing.assert_array_equal(v1[:4], 0.0)
    np.testing.assert_allclose(v1[4], vel[4])
    assert res.collisions[0] == 2


def test_respawn_agent_touching_two_others():
    r = 0.1
    # agent 1 touches 0 and 2; agents 0 and 2 are 0.3 apart. Pair (0, 1) respawns; (1, 2) is skipped.
    pos = np.array([[0.0, 0.0], [0.15, 0.0], [0.3, 0.0], [9.0, 9.0]])
    vel = np.zeros((4, 2))
    p1, v1, res = _one_step(pos, vel, r, 4)
    corner = pos.min(axis=0)
    np.testing.assert_allclose(p1[0], corner - 4 * r)
    np.testing.assert_allclose(p1[1], corner - 8 * r)
    np.testing.assert_allclose(p1[2], pos[2])
    np.testing.assert_allclose(p1[3], pos[3])
    assert res.collisions[0] == 1


def test_no_collisions_when_disabled():
    pos = np.array([[0.0, 0.0], [0.15, 0.0]])
    p = Params(algorithm="none", n_agents=2, radius=0.1, alpha=0.0, beta=0.0, dt=0.01, t_end=0.01,
               window=0.01, collisions=False)
    res = tiring.simulate(p, [0], initial_positions=pos[None], initial_velocities=np.zeros((1, 2, 2)))
    assert res.collisions[0] == 0
    assert abs(res.min_distance[0] - 0.15) < 1e-12


def test_delay_buffer_uses_positions_d_steps_back():
    """u* at step k uses the positions of time k - D: compare with a direct formula."""
    p = Params(algorithm="none", n_agents=3, alpha=0.5, beta=0.0, delay=0.03, dt=0.01,
               t_end=0.05, window=0.01)
    assert p.delay_steps == 3
    res = tiring.simulate(p, [1], record_every=1)
    P, V = res.positions[0], res.velocities[0]
    for k in range(p.n_steps):
        delayed = P[max(k - 3, 0)]
        ustar = 0.5 / 2 * (delayed.sum(0) - delayed - 2 * P[k])
        u = reference.clip(ustar, p.a_max)
        np.testing.assert_allclose(V[k + 1], V[k] + 0.01 * u, atol=1e-13)
        np.testing.assert_allclose(P[k + 1], P[k] + 0.01 * V[k + 1], atol=1e-13)


def test_seed_alone_equals_seed_in_mixed_batch():
    base = Params(algorithm="potential", radius=0.1, sensing=0.5, cautiousness=0.3, t_end=60, window=20)
    alone = tiring.simulate(base, [7])
    rng = np.random.default_rng(0)
    swarm_params = [base.replace(radius=float(rng.uniform(0.02, 0.2)), sensing=float(rng.uniform(0, 1)),
                          cautiousness=float(rng.uniform(0, 1))) for _ in range(64)]
    swarm_params.insert(17, base)
    seeds = list(range(100, 117)) + [7] + list(range(117, 164))
    out = tiring.run_batch(swarm_params, seeds)
    for m in ("lam", "fatness", "tangentness", "collisions", "min_distance", "ring_radius", "speed"):
        assert out[m][17] == getattr(alone, m)[0], m


def test_initial_state_is_spiral_with_seeded_headings():
    from tiring.initial import initial_state

    pos, vel = initial_state(5, 0.1, 0.3, 0.12, 3)
    np.testing.assert_allclose(pos, 0.5 * np.array([[0, 0], [1, 0], [1, 1], [0, 1], [-1, 1]]))
    np.testing.assert_allclose(np.linalg.norm(vel, axis=1), 0.12)
    heading = np.random.default_rng(3).uniform(0, 2 * np.pi, 5)
    np.testing.assert_allclose(vel[:, 0], 0.12 * np.cos(heading))
    pos0, _ = initial_state(3, 0.0, 0.0, 0.12, 0)
    np.testing.assert_allclose(pos0[1], [0.1, 0.0])


def test_nan_in_state_stops_with_swarm_and_step():
    p = Params(algorithm="none", n_agents=2, a_max=1e300, t_end=1.0, window=0.5)
    vel = np.full((2, 2, 2), 1e3)
    vel[0] = 0.01
    with pytest.raises(tiring.SimulationError, match=r"swarm 1 \(seed 9\) at step"):
        tiring.simulate(p, [8, 9], initial_velocities=vel)


def test_time_step_and_delay_rule():
    assert Params(radius=0.0).time_step == 0.015
    assert Params(radius=0.0).delay_steps == 167
    assert Params(radius=0.001).time_step == pytest.approx(0.001 / 0.24)
    assert Params(radius=0.2).time_step == 0.015
    assert Params(algorithm="gyro").t_end == 32000
    assert Params(algorithm="orca").t_end == 12000


@pytest.mark.parametrize("n_agents,history,capacity,records,precision,algorithm", [
    # the f64 cases first: each change of precision restarts Taichi (tiring.runtime.ensure)
    (20, 192, 19, 1, "f64", "orca"), (70, 128, 32, 1, "f64", "none"), (2, 64, 1, 3, "f32", "cbc"),
    (300, 64, 32, 5, "f32", "orca"), (20, 64, 19, 1, "f32", "cbc"),
])
def test_memory_model_counts_the_allocated_fields(n_agents, history, capacity, records, precision,
                                                  algorithm):
    """tiring.memory.state_bytes + declared_bytes equals the bytes of every field of an allocated
    SwarmState, per swarm (counted from the fields themselves: shape x components x dtype size);
    a state holds the fields its method declares (ORCA's, CBC's) and no other method's."""
    import taichi as ti

    from tiring import engine, registry, runtime
    from tiring.kernels.state import BatchShape
    from tiring.memory import StateShape, declared_bytes, float_bytes, state_bytes

    runtime.ensure("cpu", precision)
    S = 3
    state = engine.swarm_state(BatchShape(S, n_agents, history, capacity, records, precision == "f64"),
                            Params(algorithm=algorithm, n_agents=max(n_agents, 2)))
    sizes = {ti.i32: 4, ti.f32: 4, ti.f64: 8}
    total = 0
    for value in vars(state).values():
        if isinstance(value, ti.Field):
            components = value.n * value.m if isinstance(value, ti.MatrixField) else 1
            total += int(np.prod(value.shape)) * components * sizes[value.dtype]
    shape = StateShape(n_agents, history, capacity, records, float_bytes=float_bytes(precision))
    model = state_bytes(shape) + declared_bytes(shape, registry.get(algorithm),
                                                registry.get_rule("ring"))
    assert total == S * model
    others = {f.name for m in registry.METHODS.values() if m.name != algorithm for f in m.scratch}
    own = {f.name for f in registry.get(algorithm).scratch}
    assert not any(hasattr(state, name) for name in others - own)


def test_swarm_block_gives_every_thread_work(monkeypatch):
    """Blocks of the swarm loop: 16 swarms where each thread gets 2 of them, a power of two that
    still gives each thread 2 blocks in smaller batches, Taichi's default on a GPU."""
    from tiring import runtime

    for threads, S, block in ((2, 240, 16), (2, 64, 16), (2, 32, 8), (2, 16, 4), (2, 3, 1),
                              (16, 1024, 16), (16, 256, 8), (1, 16, 8)):
        monkeypatch.setattr(runtime, "cpu_thread_count", lambda t=threads: t)
        b = runtime.swarm_block(S)
        assert b == block, (threads, S)
        assert b & (b - 1) == 0 and (S // b >= 2 * threads or b == 1)
    monkeypatch.setattr(runtime, "cpu_thread_count", lambda: None)
    assert runtime.swarm_block(4096) is None


def _pool_span(swarms: int, block: int, threads: int) -> int:
    """Brute force: Taichi's pool hands blocks of ``block`` swarms out in order, each to the
    thread that is free first (the lowest such thread on a tie); the swarms each cost 1. Returns
    when the last thread finishes."""
    free = [0] * threads
    for first in range(0, swarms, block):
        t = min(range(threads), key=lambda k: (free[k], k))
        free[t] += min(block, swarms - first)
    return max(free)


def test_idle_share_matches_the_pool():
    """``runtime.idle_share``: the idle share of a swarm loop's threads equals the brute-force
    pool's, for batches with and without padding and partial last blocks; quick-paper's task of
    240 swarms on 2 threads leaves 1/16, two of them none."""
    from tiring import engine, runtime

    for threads in (1, 2, 3, 4, 16):
        for swarms in list(range(1, 70)) + [240, 480, 720, 1000]:
            for slots in (swarms, engine.padded_size(swarms, 20)):
                b = runtime.block_for(slots, threads)
                span = _pool_span(swarms, b, threads)
                want = 1 - swarms / (threads * span)
                assert runtime.idle_share(swarms, slots, threads) == pytest.approx(want, abs=1e-12), \
                    (threads, swarms, slots)
    assert runtime.idle_share(240, 240, 2) == pytest.approx(1 / 16)
    assert runtime.idle_share(480, 480, 2) == 0.0
