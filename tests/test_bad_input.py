"""Every bad input gets a ConfigError in Python and exit code 2 with one line on the command line."""
import math
import os
import subprocess
import sys

import numpy as np
import pytest

import tiring
from tiring import ConfigError, Params

BAD_PARAMS = [
    (dict(radius=-0.1), "radius"),
    (dict(sensing=-1.0), "sensing"),
    (dict(window=-5.0), "window"),
    (dict(window=20000.0, t_end=1000.0), "window"),
    (dict(n_agents=1), "n_agents"),
    (dict(n_agents=2.5), "n_agents"),
    (dict(algorithm="teleport"), "algorithm"),
    (dict(algorithm="potential", cautiousness=1.5), "cautiousness"),
    (dict(algorithm="orca", cautiousness=0.01), "cautiousness"),
    (dict(algorithm="cbc", cautiousness=1e6), "cautiousness"),
    (dict(radius=math.nan), "radius"),
    (dict(alpha=math.inf), "alpha"),
    (dict(t_end=-1.0), "t_end"),
    (dict(dt=0.0), "dt"),
    (dict(v0=0.0), "v0"),
    (dict(neighbours="kdtree"), "neighbours"),
    # sizes the engine cannot hold (32-bit step counters and indices, memory)
    (dict(t_end=1e12), "t_end: 1000000000000.0 s is 6.67e.13 steps of dt = 0.015 s, over the limit of 2147483647"),
    (dict(dt=1e-300), "t_end: .* over the limit of 2147483647 steps"),
    (dict(delay=1e300), "delay: .* over the limit"),
    (dict(sample_every=2**40), "sample_every: 1099511627776 is over the limit"),
    (dict(n_agents=100_000_000), "n_agents: 100000000 agents x 192 delay-buffer slots .* over the limit"),
    (dict(n_agents=10**30), "n_agents: .* over the limit"),
    (dict(n_agents=60_000, neighbours="all_pairs"), "n_agents: 60000 agents x 59999 neighbour-list entries"),
    (dict(n_agents=2.0**70), "n_agents: .* over the limit"),
]


@pytest.mark.parametrize("kwargs,field", BAD_PARAMS)
def test_params_reject(kwargs, field):
    with pytest.raises(ConfigError, match=field):
        Params(**kwargs)
    assert issubclass(ConfigError, ValueError)


def test_bad_initial_arrays_and_seeds():
    p = Params(t_end=1.0, window=0.5)
    with pytest.raises(ConfigError, match="initial_positions"):
        tiring.simulate(p, [0, 1], initial_positions=np.zeros((2, 19, 2)))
    bad = np.zeros((1, 20, 2))
    bad[0, 3, 1] = np.nan
    with pytest.raises(ConfigError, match="initial_velocities"):
        tiring.simulate(p, [0], initial_velocities=bad)
    with pytest.raises(ConfigError, match="seeds"):
        tiring.simulate(p, [])
    with pytest.raises(ConfigError, match="seeds"):
        tiring.simulate(p, ["a"])
    with pytest.raises(ConfigError, match="arch"):
        tiring.simulate(p, [0], arch="tpu")
    with pytest.raises(ConfigError, match="precision"):
        tiring.simulate(p, [0], precision="f16")
    with pytest.raises(ConfigError, match="record_every"):
        tiring.simulate(p, [0], record_every=0)


CLI_BAD = [
    (["run", "--radius", "-1"], "radius"),
    (["run", "--sensing", "-0.5"], "sensing"),
    (["run", "--window", "-1"], "window"),
    (["run", "--t-end", "100", "--window", "200"], "window"),
    (["run", "--n-agents", "1"], "n_agents"),
    (["run", "--algorithm", "teleport"], "algorithm"),
    (["run", "--algorithm", "gyro", "--cautiousness", "2"], "cautiousness"),
    (["run", "--radius", "nan"], "radius"),
    (["run", "--radius", "abc"], "radius"),
    (["run", "--seeds", "8:2"], "seeds"),
    (["run", "--seeds", "1,x"], "seeds"),
    (["run", "--arch", "tpu"], "arch"),
    (["run", "--no-such-option"], "no-such-option"),
    (["run", "--t-end", "1e12", "--seeds", "0"], "t_end"),
    (["run", "--n-agents", "100000000", "--seeds", "0"], "n_agents"),
    (["run", "--n-agents", "99999999999999999999999999"], "n_agents"),
    (["run", "--delay", "1e300"], "delay"),
    (["run", "--sample-every", "99999999999"], "sample_every"),
    (["run", "--seeds", "0:100000000000000"], "seeds: 100000000000000 swarms"),
    (["run", "--grid", "demo", "--out", "/proc/x.zarr"], "out: cannot create '/proc/x.zarr'"),
    (["run", "--grid", "demo", "--out", ""], "out"),
    (["run", "--grid", "demo", "--seeds", "0:2"], "seeds: --seeds is a single-run option"),
    (["run", "--grid", "demo", "--out", "never.zarr", "--radius", "0.1"], "radius: --radius is a single-run option"),
    (["run", "--grid", "demo", "--out", "never.zarr", "--no-collisions"], "collisions"),
    (["run", "--grid", "demo", "--out", "never.zarr", "--json"], "--json"),
    (["run", "--out", "never.zarr"], "out: --out is for sweeps; it needs --grid"),
    (["run", "--workers", "2"], "workers"),
    (["tune", "--grid", "demo", "--replay", "never.zarr", "--confirm"], "confirm: --confirm/--no-confirm runs or stores"),
    (["tune", "--grid", "demo", "--out", "never.zarr", "--splits", "4"], "splits: --splits needs --replay"),
    (["status", "/no/such/store.zarr"], "store"),
    (["plot", os.path.join(os.path.dirname(__file__), "data", "tiny-20f709a.zarr"), "--out", "/proc/x.png"], "out: cannot create '/proc/x.png'"),
    (["snapshots", "--out", "/proc/snaps"], "out: cannot create '/proc/snaps'"),
    (["animate", "--out", "/proc/ring.gif"], "out: cannot create '/proc/ring.gif'"),
]


def _cli(args):
    return subprocess.run([sys.executable, "-m", "tiring.cli", *args], capture_output=True, text=True,
                          timeout=120)


@pytest.mark.parametrize("args,field", CLI_BAD)
def test_cli_bad_input_exit_2_one_line(args, field):
    proc = _cli(args)
    assert proc.returncode == 2, proc.stderr
    lines = [l for l in proc.stderr.splitlines() if l.strip()]
    assert len(lines) == 1, proc.stderr
    assert field in lines[0]
    assert "Traceback" not in proc.stderr
    assert proc.stdout == ""


def test_cli_run_json():
    import json

    proc = _cli(["run", "--t-end", "20", "--window", "5", "--seeds", "0,2", "--json"])
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert data["seeds"] == [0, 2]
    assert len(data["lam"]) == 2 and all(0 <= x <= 1 for x in data["lam"])
    assert data["delay_steps"] == 167


def test_memory_checked_against_the_limit(monkeypatch):
    from tiring.params import check_batch, swarm_bytes

    p = Params()
    assert swarm_bytes(p, "f64") > swarm_bytes(p, "f32") > 20 * 192 * 2 * 4
    monkeypatch.setenv("TIRING_MAX_MEMORY_MB", str(10 * swarm_bytes(p, "f64") / 2**20))
    check_batch(p, 10, "f64")
    with pytest.raises(ConfigError, match="seeds: 11 swarms of 20 agents .* over the limit"):
        check_batch(p, 11, "f64", field="seeds")
    monkeypatch.setenv("TIRING_MAX_MEMORY_MB", "0.001")
    with pytest.raises(ConfigError, match="n_agents: one swarm of 20 agents"):
        Params()


def test_window_zero_is_the_final_state():
    """window = 0 is defined (the metrics of the last state alone) and documented."""
    p = Params(window=0.0, t_end=30.0)
    assert p.window_steps == 1
    assert "``window = 0`` therefore means the final state alone" in Params.__doc__
    from tiring.cli import params_options

    window = next(o for o in params_options() if o.name == "window").annotation
    assert "0: the final state alone" in window.__metadata__[0].help  # the --window help text


def test_simulate_refuses_a_batch_beyond_memory_before_listing_its_seeds():
    """range(10**12) seeds: one ConfigError naming seeds and the limit, at once (the seeds are never
    listed, no Taichi start)."""
    import time

    t0 = time.monotonic()
    with pytest.raises(ConfigError, match=r"seeds: 1000000000000 swarms .* over the limit"):
        tiring.simulate(tiring.Params(algorithm="none"), range(10**12))
    assert time.monotonic() - t0 < 5.0


def test_one_validation_pass_per_entry_point(monkeypatch):
    """simulate and run_batch check their inputs once on the way to the run: the arch and
    precision once, the seeds once, the memory once per question (simulate: one swarm, then all
    of them; run_batch: the batch), the batch's shared fields once (calls made by tiring.engine)."""
    import collections

    from tiring import engine, runtime

    calls = collections.Counter()

    def counting(name, func):
        def wrapper(*args, **kwargs):
            if sys._getframe(1).f_globals.get("__name__") == "tiring.engine":
                calls[name] += 1
            return func(*args, **kwargs)
        return wrapper

    for name in ("check_seeds", "check_batch", "validate_batch", "_check_initial"):
        monkeypatch.setattr(engine, name, counting(name, getattr(engine, name)))
    monkeypatch.setattr(runtime, "check", counting("runtime.check", runtime.check))
    p = Params(algorithm="none", n_agents=4, t_end=2.0, window=1.0)
    start = np.zeros((2, 4, 2)) + np.arange(4)[None, :, None]
    tiring.simulate(p, range(2), initial_positions=start)
    assert calls == {"runtime.check": 1, "check_seeds": 1, "check_batch": 2, "_check_initial": 1}
    calls.clear()
    tiring.run_batch([p, p], [0, 1], initial_positions=start)
    assert calls == {"runtime.check": 1, "check_seeds": 1, "check_batch": 1, "validate_batch": 1,
                     "_check_initial": 1}
