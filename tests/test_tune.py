"""The tuner: its planner on synthetic landscapes, its budget, its store, resume after kill -9."""
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from tiring import tuner
from tiring.errors import ConfigError


def run_planner(lam, setting):
    """Drive the pure planner on a full table lam [C, Z]; return (best index, simulations used)."""
    ev = np.full(lam.shape, np.nan)
    while True:
        kind, what = tuner.plan(ev, setting)
        if kind == "done":
            return what, int(np.sum(~np.isnan(ev)))
        for c, z in what:
            assert np.isnan(ev[c, z]), "the planner asked for a simulation twice"
            ev[c, z] = lam[c, z]


def landscape(rng, C, Z):
    """A smooth, multi-modal lambda(c) with per-seed noise, like the paper's Figure 6."""
    x = np.linspace(0, 1, C)
    f = np.zeros(C)
    for _ in range(rng.integers(1, 4)):
        f += rng.uniform(0.2, 0.8) * np.exp(-((x - rng.uniform(0, 1)) / rng.uniform(0.05, 0.3)) ** 2)
    f = np.clip(f, 0, 0.95)
    noise = rng.normal(0, rng.uniform(0.02, 0.1), (C, Z))
    return np.clip(f[:, None] + noise, 0, 1)


@pytest.mark.parametrize("C,Z", [(100, 50), (40, 16), (24, 8)])
def test_planner_finds_near_best_within_budget(C, Z):
    rng = np.random.default_rng(C * 1000 + Z)
    setting = tuner.choose_setting(C, Z, 0.1)
    assert tuner.worst_cost(setting, C, Z) <= 0.1 * C * Z
    gaps, used = [], []
    for _ in range(200):
        lam = landscape(rng, C, Z)
        best, n = run_planner(lam, setting)
        full = lam.mean(axis=1)
        gaps.append(full.max() - full[best])
        used.append(n)
        assert n <= tuner.worst_cost(setting, C, Z)
        assert not np.isnan(lam[best]).any()
    gaps = np.array(gaps)
    # the answer is exact on all seeds; how often is it near the exhaustive best?
    share = np.mean(gaps <= 0.02)
    print(f"C={C} Z={Z} {setting}: within 0.02 in {share:.0%}, mean cost {np.mean(used) / (C * Z):.1%}")
    assert share >= {100: 0.93, 40: 0.9}.get(C, 0.6)  # small C x Z leave the search little budget


def test_planner_is_a_pure_function_of_evaluations():
    rng = np.random.default_rng(5)
    lam = landscape(rng, 40, 16)
    s = tuner.choose_setting(40, 16, 0.1)
    ev = np.full(lam.shape, np.nan)
    kind, first = tuner.plan(ev, s)
    assert tuner.plan(ev.copy(), s) == (kind, first)


GRID = textwrap.dedent("""
    name = "tiny-tune"
    algorithms = ["potential"]
    radius = [0.05, 0.12]
    sensing = [0.5]
    seeds = {range = [0, 4]}
    [cautiousness]
    count = 12
    [params]
    t_end = 60.0
    window = 20.0
""")


def _tune_cli(tmp_path, out, env_extra=None):
    grid = tmp_path / "g.toml"
    grid.write_text(GRID)
    env = dict(os.environ, **(env_extra or {}))
    return subprocess.run([sys.executable, "-m", "tiring.cli", "tune", "--grid", str(grid), "--out", str(out)],
                          capture_output=True, text=True, env=env, timeout=600)


def test_tune_store_resumes_after_kill(tmp_path):
    import xarray as xr

    ref = tmp_path / "ref.zarr"
    proc = _tune_cli(tmp_path, ref)
    assert proc.returncode == 0, proc.stderr
    broken = tmp_path / "broken.zarr"
    proc = _tune_cli(tmp_path, broken, {"TIRING_TUNE_CRASH": "2"})
    assert proc.returncode == -9
    proc = _tune_cli(tmp_path, broken)
    assert proc.returncode == 0, proc.stderr
    a, b = xr.open_zarr(ref), xr.open_zarr(broken)
    for name in ("best_cautiousness", "best_lam", "best_lam_std", "simulations", "lam_eval"):
        np.testing.assert_array_equal(a[name].values, b[name].values)
    assert bool(a.done.all())
    assert set(a.best_lam.dims) == {"algorithm", "n_agents", "radius", "sensing"}
    # a grid this small cannot be tuned in 10%: the leanest setting is used, and never exceeded
    lean = tuner.choose_setting(12, 4, 0.1)
    assert float(a.simulations.max()) <= tuner.worst_cost(lean, 12, 4) < 12 * 4
    # a finished store is not recomputed
    proc = _tune_cli(tmp_path, ref)
    assert proc.returncode == 0 and "0 simulations run" in proc.stdout


def test_tune_bad_input(tmp_path):
    with pytest.raises(ConfigError, match="budget"):
        tuner.tune({"algorithms": ["potential"], "radius": [0.1], "sensing": [0.5],
                    "seeds": [0, 1], "cautiousness": {"count": 4}}, tmp_path / "x.zarr", budget=2.0)
    assert not (tmp_path / "x.zarr").exists()
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "data.txt").write_text("mine")
    with pytest.raises(ConfigError, match="not a tiring tune store"):
        tuner.tune({"algorithms": ["potential"], "radius": [0.1], "sensing": [0.5],
                    "seeds": [0, 1], "cautiousness": {"count": 4}}, foreign)
    assert (foreign / "data.txt").read_text() == "mine"
