"""The split step (tiring/kernels/split_step.py): one swarm's step over every thread gives the
one-thread-per-swarm kernel's results bit for bit (f64), and the engine takes it only where the
rule in ``tiring.stage.split_path`` says.

Each comparison runs one batch twice in this process, TIRING_SPLIT_STEP=off (the engine's kernel)
and on (the split step, with this process's threads and 4 blocks per thread), and compares every
array of the results: metrics, counters, window metrics, min_distance, the recorded states
(record_every) and the neighbour capacity the batch ended with. The starts are crowded (random
positions in a small box), so that agents collide and respawn from the first steps, and neighbour
pairs cross the blocks' boundaries. Small N (400) keeps the file fast.
"""
import dataclasses
import pathlib
import sys
from types import SimpleNamespace

import numpy as np
import pytest

import tiring
from tiring import engine, registry, stage

N = 400
STEPS = 160
EXAMPLE = pathlib.Path(__file__).resolve().parent.parent / "examples" / "socialforce"


def crowded(seed, side):
    """[1, N, 2] positions uniform in a side x side box."""
    return np.random.default_rng(seed).uniform(0.0, side, (1, N, 2))


def both_paths(monkeypatch, params, starts, record_every=5):
    """The batch's results with the split step off and on; asserts that each path ran."""
    out = {}
    real = stage.split_kernel
    for setting in ("off", "on"):
        monkeypatch.setenv("TIRING_SPLIT_STEP", setting)
        taken = []
        monkeypatch.setattr(stage, "split_kernel", lambda *a: taken.append(a) or real(*a))
        out[setting] = engine.run_batch(params, list(range(len(params))), precision="f64",
                                        record_every=record_every,
                                        initial_positions=np.concatenate(starts))
        assert bool(taken) == (setting == "on")
    return out["off"], out["on"]


def assert_identical(a, b):
    assert set(a) == set(b)
    for key, value in a.items():
        if isinstance(value, np.ndarray):
            assert value.dtype == b[key].dtype, key
            assert np.array_equal(value, b[key], equal_nan=True), key
        else:
            assert value == b[key] or key == "wall_seconds", key


def base(algorithm, **kw):
    kw.setdefault("cautiousness", 0.05)
    return tiring.Params(algorithm=algorithm, n_agents=N, dt=0.05, t_end=0.05 * STEPS,
                         window=0.05 * STEPS / 2, neighbours="hash", **kw)


def shared_buckets(positions, params):
    """Whether the grid of the final recorded state hashes cells into shared buckets (gx * gy
    cells above the table's 2N rounded up to a power of two)."""
    from tiring.kernels.spatial_hash import MARGIN

    ext = positions.max(axis=0) - positions.min(axis=0)
    inv = 1.0 / (max(params.sensing, 2 * params.radius) * MARGIN)
    cells = np.prod(np.floor(ext * inv) + 1)
    return cells > 1 << max(4, (2 * N - 1).bit_length())


def test_potential_swarms_one_at_a_time_with_respawns_shared_buckets_and_regrown_lists(monkeypatch):
    """Three swarms (a batch of fewer swarms than threads on a bigger machine): collisions from
    a crowded start, a small l_r and r whose cells share hash buckets, and a large l_r whose
    lists overflow the batch's first capacity, so the whole batch regrows its lists and is run again."""
    params = [base("potential", radius=0.05, sensing=0.5),
              base("potential", radius=0.01, sensing=0.05),
              base("potential", radius=0.05, sensing=1.0, cautiousness=0.01)]
    starts = [crowded(1, 8.0), crowded(2, 8.0), crowded(3, 6.0)]
    off, on = both_paths(monkeypatch, params, starts)
    assert_identical(off, on)
    assert off["collisions"][0] > 20 and off["collisions"][1] > 0
    assert off["neighbour_capacity"] > max(engine.neighbour_list_start(p) for p in params)
    assert shared_buckets(off["positions"][1, -1], params[1])
    assert off["positions"].shape == (3, STEPS // 5 + 1, N, 2)


def test_gyro_one_swarm_with_respawns(monkeypatch):
    params = [base("gyro", radius=0.05, sensing=0.5)]
    off, on = both_paths(monkeypatch, params, [crowded(4, 7.0)], record_every=5)
    assert_identical(off, on)
    assert off["collisions"][0] > 20
    assert off["neighbour_capacity"] == engine.neighbour_list_start(params[0])


@pytest.fixture
def social_flock():
    """The worked example's method (a counter) and rule (reads the lists, a window metric),
    registered from its source folder as a file plug-in would be."""
    sys.path.insert(0, str(EXAMPLE))
    import tiring_socialforce as example

    decls = [dataclasses.replace(d, origin="file test_split_step") for d in example.PLUGINS]
    for d in decls:
        (registry.register_method if isinstance(d, registry.Method) else registry.register_rule)(d)
    yield decls
    for d in decls:
        registry.unregister(d.name)
    sys.path.remove(str(EXAMPLE))


def test_plugin_method_and_rule_that_reads_the_lists(monkeypatch, social_flock):
    """A plug-in method (its avoid after every list is built) and a rule whose desired input
    reads the lists (after the search, before avoid), with its window metric and counter."""
    params = [tiring.Params(algorithm="social", rule="flock", n_agents=N, radius=0.05,
                            sensing=0.5, cautiousness=0.01, dt=0.05, t_end=0.05 * STEPS,
                            window=0.05 * STEPS / 2, neighbours="hash")]
    off, on = both_paths(monkeypatch, params, [crowded(5, 7.0)], record_every=5)
    assert_identical(off, on)
    assert off["collisions"][0] > 0 and off["near_misses"][0] > 0
    assert np.isfinite(off["polarisation"][0])


def test_the_path_rule(monkeypatch):
    """``split_path``: the split step for fewer swarms than threads of at least SPLIT_MIN_AGENTS
    agents in the spatial hash, on the CPU, for methods without scratch; never for ORCA or CBC."""
    from tiring import runtime

    runtime.ensure("cpu", "f64")
    monkeypatch.setattr(runtime, "cpu_thread_count", lambda: 2)
    get, ring = registry.get, registry.get_rule("ring")
    big = stage.SPLIT_MIN_AGENTS
    monkeypatch.setenv("TIRING_SPLIT_STEP", "auto")
    for name in ("potential", "gyro", "none"):
        assert stage.split_path(get(name), ring, "hash", big, 1) == 2
    assert stage.split_path(get("potential"), ring, "hash", big, 2) == 0  # as many swarms as threads
    assert stage.split_path(get("potential"), ring, "hash", big - 1, 1) == 0
    assert stage.split_path(get("potential"), ring, "all_pairs", big, 1) == 0
    for name in ("orca", "cbc"):  # per-swarm scratch
        assert stage.split_path(get(name), ring, "hash", big, 1) == 0
    monkeypatch.setenv("TIRING_SPLIT_STEP", "on")
    assert stage.split_path(get("potential"), ring, "hash", 50, 16) == 2
    assert stage.split_path(get("orca"), ring, "hash", big, 1) == 0
    monkeypatch.setenv("TIRING_SPLIT_STEP", "off")
    assert stage.split_path(get("potential"), ring, "hash", big, 1) == 0
    monkeypatch.setattr(runtime, "cpu_thread_count", lambda: 1)
    monkeypatch.setenv("TIRING_SPLIT_STEP", "auto")
    assert stage.split_path(get("potential"), ring, "hash", big, 1) == 0
    monkeypatch.setattr(runtime, "cpu_thread_count", lambda: None)  # a GPU backend
    monkeypatch.setenv("TIRING_SPLIT_STEP", "on")
    assert stage.split_path(get("potential"), ring, "hash", big, 1) == 0


def test_auto_switches_between_the_paths_mid_run(monkeypatch):
    """TIRING_SPLIT_STEP=auto times both paths on parts of launches and takes the faster: with
    a probe in every second launch, on half its steps, a run switches between them often and
    still gives the one-thread kernel's results bit for bit."""
    from tiring import runtime

    runtime.ensure("cpu", "f64")
    if runtime.cpu_thread_count() < 2:
        pytest.skip("one CPU thread: auto never takes the split step")
    params = [base("gyro", radius=0.05, sensing=0.5)]
    off, _ = both_paths(monkeypatch, params, [crowded(4, 7.0)])
    monkeypatch.setattr(stage, "SPLIT_MIN_AGENTS", N)
    monkeypatch.setattr(stage, "PROBE_EVERY", 2)
    monkeypatch.setattr(stage, "PROBE_PART", 2)
    monkeypatch.setattr(engine, "CHUNK_FIRST", 16 * N)  # launches of 16 steps
    monkeypatch.setattr(engine, "CHUNK_SECONDS", 1e-4)
    paths = []
    real = stage.SplitRunner._launch
    monkeypatch.setattr(stage.SplitRunner, "_launch",
                        lambda self, path, *a: paths.append(path) or real(self, path, *a))
    monkeypatch.setenv("TIRING_SPLIT_STEP", "auto")
    auto = engine.run_batch(params, [0], precision="f64", record_every=5,
                            initial_positions=crowded(4, 7.0))
    assert_identical(off, auto)
    assert {"split", "swarm"} <= set(paths) and len(paths) > 6


def test_auto_decides_at_probes_and_probes_again_when_its_path_slows(monkeypatch):
    """SplitRunner's choice on scripted wall times (no kernels run): a probe's launch takes the
    faster path of that launch; launches between probes keep it, even where the other path's
    last probe (an early, cheaper step) is faster than the chosen path now; a launch
    PROBE_DRIFT times slower than at the last probe makes the next launch a probe, which
    switches only if the other path is faster now."""
    monkeypatch.setattr(stage, "split_kernel", lambda *a: None)
    # wall seconds per step of each path in launch L (0-based); the split step's steps grow
    # dearer, the one-thread kernel's too, but it was probed only in launches 0 and 1
    split = [1.0, 1.0, 1.1, 1.2, 1.3, 1.35, 1.4, 1.45, 1.5, 1.6, 3.0, 3.0]
    swarm = [1.2, 1.2, 1.6, 1.7, 1.8, 1.9, 2.0, 2.0, 2.1, 2.1, 2.2, 2.2]
    runner = stage.SplitRunner(SimpleNamespace(method=None, rule=None), [0], 2, adaptive=True)
    ran = []

    def fake(self, path, n, record_every, record_base):
        launch = self.launches - 1
        ran.append((launch, path, n))
        self.seconds[path] = (split if path == "split" else swarm)[launch]

    monkeypatch.setattr(stage.SplitRunner, "_launch", fake)
    for _ in range(len(split)):
        runner.advance(64, 0, 0)
    probes = sorted({launch for launch, path, n in ran if n == 64 // stage.PROBE_PART})
    full = {launch: path for launch, path, n in ran if n != 64 // stage.PROBE_PART}
    # launches 0 and 1 probe; 1.3 > 1.25 x 1.0 in launch 4 makes launch 5 a probe (chosen
    # 1.35); 1.6 < 1.25 x 1.35 until launch 10 (3.0) makes launch 11 a probe, which switches
    # (the switch takes effect from the next launch); comparing each launch with the other
    # path's last probe instead, launch 4 (1.3 against 1.2) would have switched
    assert probes == [0, 1, 5, 11]
    assert [full[L] for L in range(12)] == ["swarm"] + ["split"] * 11
    assert runner.current == "swarm"
