"""The wide path (agents of a swarm in parallel, ``tiring.kernels.wide``) against the default path:
bit-identical metrics and trajectories in f64, through collisions with respawns (more colliding
pairs than the hash's pair buffer holds), neighbour lists that overflow and grow, ORCA's linear
program 3, both neighbour modes and the all-pairs mode's pair lists; and the engine's choice."""
import numpy as np
import pytest

import tiring
from tiring import ConfigError, Params, runtime, stage
from tiring.initial import initial_state
from tiring.result import METRICS


def crowd(n_swarms, n_agents, box, seed=0):
    """Agents uniform in a box x box square, random velocities up to 0.1 (crowded: collisions,
    many neighbours)."""
    rng = np.random.default_rng(seed)
    pos = rng.uniform(0.0, box, (n_swarms, n_agents, 2))
    vel = rng.uniform(-0.1, 0.1, (n_swarms, n_agents, 2))
    return pos, vel


def both_paths(monkeypatch, params, pos, vel, record_every=20):
    """(default, wide) results of the same batch; checks that the wide stage ran."""
    launches = []
    advance = stage.WideStage.advance
    monkeypatch.setattr(stage.WideStage, "advance",
                        lambda self, n, *a: launches.append(n) or advance(self, n, *a))
    out = {}
    for path in ("off", "on"):
        monkeypatch.setenv("TIRING_WIDE", path)
        out[path] = tiring.simulate(params, range(pos.shape[0]), record_every=record_every,
                                    initial_positions=pos, initial_velocities=vel)
        assert bool(launches) == (path == "on")
    assert sum(launches) >= params.n_steps
    return out["off"], out["on"]


def assert_identical(a, b):
    for m in METRICS:
        np.testing.assert_array_equal(getattr(a, m), getattr(b, m), err_msg=m)
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.velocities, b.velocities)


CASES = [
    # (algorithm, neighbours, c_r, l_r): l_r = 1 gives about 40 neighbours (the hash's lists
    # start at 32 and grow), 0.6 about 15
    ("potential", "hash", 0.3, 1.0),
    ("gyro", "hash", 0.3, 0.6),
    ("orca", "hash", 2.0, 0.6),
    ("none", "hash", 0.0, 0.6),
    ("potential", "all_pairs", 0.3, 0.6),
    ("orca", "all_pairs", 2.0, 0.6),
]


@pytest.mark.parametrize("algorithm,mode,caut,sensing", CASES)
def test_wide_path_is_bit_identical(monkeypatch, algorithm, mode, caut, sensing):
    N = 320
    p = Params(algorithm=algorithm, n_agents=N, radius=0.1, sensing=sensing, cautiousness=caut,
               neighbours=mode)
    p = p.replace(t_end=p.time_step * 80, window=p.time_step * 40)
    pos, vel = crowd(2, N, 5.0)
    a, b = both_paths(monkeypatch, p, pos, vel)
    assert_identical(a, b)
    assert a.collisions.min() > 64  # the first step alone overflows the hash's pair buffer
    if sensing == 1.0:
        assert a.extra["neighbour_capacity"] > 32  # the lists overflowed and grew
    if algorithm == "orca":
        assert a.lp3.min() > 0


def test_wide_path_reuses_the_scans_lists(monkeypatch):
    """A sparse swarm (the SPEC start): most steps have no respawn, so the collision scan fills
    the next step's lists in parallel and the agents sort their own before their inputs."""
    from tiring.kernels import cache

    p = Params(algorithm="orca", n_agents=600, radius=0.15, sensing=1.0, cautiousness=2.0,
               neighbours="hash")
    p = p.replace(t_end=p.time_step * 150, window=p.time_step * 50)
    pos, vel = initial_state(600, 0.15, 1.0, p.v0, 0)
    a, b = both_paths(monkeypatch, p, pos[None], vel[None])
    assert_identical(a, b)
    wide = [sw for sw in cache._states.values() if sw.blocks > 1 and sw.N == 600]
    # the last step's scan left lists for the (never run) next step
    assert wide and int(wide[-1].grid_nbr_tag.to_numpy()[0]) == p.n_steps + 1


def test_wide_path_with_pair_lists(monkeypatch):
    """N <= pairs.MAX_N in the all-pairs mode: the serial pair-list pass inside the wide step."""
    p = Params(algorithm="potential", n_agents=40, radius=0.1, sensing=1.0, cautiousness=0.3,
               neighbours="all_pairs")
    p = p.replace(t_end=p.time_step * 150, window=p.time_step * 50)
    pos, vel = crowd(3, 40, 1.5, seed=1)
    a, b = both_paths(monkeypatch, p, pos, vel)
    assert_identical(a, b)
    assert a.collisions.min() > 0


def test_engine_picks_the_wide_path(monkeypatch):
    monkeypatch.setattr(runtime, "cpu_thread_count", lambda: 16)
    big = Params(algorithm="orca", n_agents=stage.WIDE_MIN_N)
    monkeypatch.delenv("TIRING_WIDE", raising=False)
    assert stage.stage_for(big, 15)[0] is stage.WideStage
    assert stage.stage_for(big, 16)[0] is stage.KernelStage  # a swarm per thread: default
    small = big.replace(n_agents=stage.WIDE_MIN_N - 1)
    assert stage.stage_for(small, 1)[0] is stage.KernelStage
    cbc = big.replace(algorithm="cbc")
    assert stage.stage_for(cbc, 1)[0] is not stage.WideStage  # CBC keeps its own stage
    monkeypatch.setattr(runtime, "cpu_thread_count", lambda: stage.WIDE_MIN_THREADS - 1)
    assert stage.stage_for(big, 1)[0] is stage.KernelStage  # too few threads for it to pay
    monkeypatch.setattr(runtime, "cpu_thread_count", lambda: 16)
    monkeypatch.setenv("TIRING_WIDE", "on")
    cls, blocks = stage.stage_for(small, 64)
    assert cls is stage.WideStage and blocks == -(-small.n_agents // 64)
    monkeypatch.setenv("TIRING_WIDE", "off")
    assert stage.stage_for(big, 1)[0] is stage.KernelStage
    monkeypatch.setattr(runtime, "cpu_thread_count", lambda: None)  # a GPU backend
    monkeypatch.setenv("TIRING_WIDE", "auto")
    assert stage.stage_for(big, 1)[0] is stage.KernelStage


def test_bad_wide_setting_is_one_line(monkeypatch):
    monkeypatch.setenv("TIRING_WIDE", "sometimes")
    with pytest.raises(ConfigError, match=r"^TIRING_WIDE: 'sometimes' is not one of auto, on, off$"):
        stage.wide_setting()
