"""The worked example (examples/socialforce) installed with pip, through every surface.

The package is installed once into a temporary folder (``pip install --no-deps --target``); its
entry points are found through the dist-info on sys.path (this process) or PYTHONPATH (the
``tiring`` processes started here). The method and the rule are checked against the example's
own numpy models (``tiring_socialforce.reference``), written from the formulas, not the kernels.
Runs are tiny (N = 5, tens of simulated seconds): the simulations themselves are tested elsewhere.
"""
from __future__ import annotations

import importlib
import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import tiring
from tiring import registry

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "socialforce"

MIXED = textwrap.dedent("""\
    name = "plugins-mixed"
    description = "built-ins, the example's method and its rule in one grid"
    algorithms = ["none", "potential", "social"]
    n_agents = [5]
    radius = [0.0, 0.05]
    sensing = [0.6]
    seeds = {range = [0, 2]}
    task_swarms = 4

    [cautiousness]
    count = 2

    [params]
    t_end = 24
    window = 8

    [params.potential]
    rule = "flock"
    """)


def _install(target: Path, scratch: Path) -> None:
    """pip install the example into ``target`` from a clean copy in ``scratch`` (pip builds in
    the source tree: a stale build/ folder there could be installed instead of the sources):
    without build isolation where setuptools can build wheels here (fast, offline), else with it
    (pip fetches the build backend)."""
    source = scratch / "socialforce"
    shutil.copytree(EXAMPLE, source, ignore=shutil.ignore_patterns("build", "*.egg-info", "figures"))
    base = [sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--disable-pip-version-check",
            "--target", str(target), str(source)]
    first = subprocess.run(base + ["--no-build-isolation"], capture_output=True, text=True)
    if first.returncode != 0:
        shutil.rmtree(target, ignore_errors=True)
        second = subprocess.run(base, capture_output=True, text=True)
        assert second.returncode == 0, second.stderr[-2000:]


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """The folder the example is installed in, on sys.path for this module's tests."""
    target = tmp_path_factory.mktemp("site")
    _install(target, tmp_path_factory.mktemp("source"))
    sys.path.insert(0, str(target))
    importlib.invalidate_caches()
    yield target
    sys.path.remove(str(target))
    for name in ("social", "flock"):
        if name in registry.METHODS or name in registry.RULES:
            registry.unregister(name)
    for mod in [m for m in sys.modules if m.startswith("tiring_socialforce")]:
        del sys.modules[mod]


@pytest.fixture(scope="module")
def env(site):
    return {**os.environ, "ENABLE_TAICHI_HEADER_PRINT": "0",
            "PYTHONPATH": os.pathsep.join([str(site), str(ROOT)])}


def cli(args, env, timeout=300, extra_env=None):
    proc = subprocess.run([sys.executable, "-m", "tiring.cli", *map(str, args)], capture_output=True,
                          text=True, env={**env, **(extra_env or {})}, timeout=timeout)
    return proc.returncode, proc.stdout, proc.stderr


def main_here(args) -> int:
    """``tiring ARGS`` in this process (``tiring.cli.main``): its exit code. Shares this process's
    compiled kernels, so it is quicker than a new process (each pays Taichi's start and the
    kernels' compilation or cache load)."""
    from tiring.cli import main

    try:
        main([str(a) for a in args])
        return 0
    except SystemExit as e:
        return e.code


def cli_here(args, capsys):
    """``main_here``: (exit code, stdout, stderr)."""
    rc = main_here(args)
    out = capsys.readouterr()
    return rc, out.out, out.err


@pytest.fixture(scope="module")
def ref(site):
    return importlib.import_module("tiring_socialforce.reference")


@pytest.fixture(scope="module")
def mixed(tmp_path_factory, env):
    """The mixed grid swept by ``tiring run --grid`` (in-process), uninterrupted."""
    folder = tmp_path_factory.mktemp("mixed")
    grid = folder / "mixed.toml"
    grid.write_text(MIXED)
    out = folder / "mixed.zarr"
    assert main_here(["run", "--grid", grid, "--out", out]) == 0
    return grid, out


# ---------------------------------------------------------------- found as an installed package

def test_the_example_is_found_through_its_entry_points(site):
    assert {"social", "flock"} <= set(registry.entry_points())
    method, rule = registry.get("social"), registry.get_rule("flock")
    assert method.origin == rule.origin == "package tiring-socialforce 0.1.0"
    assert method.label == "Social force" and [c.name for c in method.counters] == ["near_misses"]
    assert [w.name for w in rule.metrics] == ["polarisation"]
    assert tiring.Params(algorithm="social", rule="flock").t_end == 32000.0  # the method's default


# ---------------------------------------------------------------- the method and the rule

CASES = [  # (r, l_r, c_r)
    (0.05, 0.8, 0.3), (0.0, 0.5, 1.0), (0.1, 1.0, 0.05), (0.02, 0.3, 0.7), (0.05, 2.0, 0.5),
    (0.05, 0.0, 0.5),
]


@pytest.mark.parametrize("radius,sensing,caut", CASES)
def test_social_force_control_matches_the_numpy_model(site, ref, radius, sensing, caut):
    rng = np.random.default_rng(int(1000 * (radius + sensing + caut)))
    B, N = 4, 9
    pos = rng.uniform(-1.0, 1.0, (B, N, 2))
    vel = rng.normal(0.0, 0.1, (B, N, 2))
    ustar = rng.normal(0.0, 0.05, (B, N, 2))
    vel[0, 0] = 0.0  # an agent at rest: every neighbour weighs 1
    pos[1, 2] = pos[1, 1]  # coincident agents: pushed apart along +-x
    p = tiring.Params(algorithm="social", n_agents=N, radius=radius, sensing=sensing,
                      cautiousness=caut)
    u = tiring.control(p, pos, vel, ustar)
    model = ref.clip(ref.social_force(pos, vel, ustar, radius=radius, sensing=sensing,
                                      cautiousness=caut, a_max=p.a_max), p.a_max)
    assert np.allclose(u, model, rtol=0, atol=1e-13)
    if sensing > 0:
        assert np.abs(u - ustar).max() > 1e-3  # the force acted


def test_field_of_view_halves_a_neighbour_behind(site):
    """Two agents 0.5 apart on the x axis, both heading +x: agent 1 has agent 0 ahead (weight 1),
    agent 0 has agent 1 behind it, outside its 200 degree field of view (weight 0.5)."""
    p = tiring.Params(algorithm="social", n_agents=2, radius=0.0, sensing=1.0, cautiousness=0.5)
    pos = np.array([[[0.5, 0.0], [0.0, 0.0]]])
    vel = np.array([[[0.1, 0.0], [0.1, 0.0]]])
    u = tiring.control(p, pos, vel, np.zeros_like(pos))
    full = 0.5 * p.a_max * np.exp(-0.5 / 0.25)
    assert np.allclose(u[0, 0], [0.5 * full, 0.0], atol=1e-15)  # 1 is behind 0: weight 0.5
    assert np.allclose(u[0, 1], [-full, 0.0], atol=1e-15)  # 0 is ahead of 1: weight 1


def test_flock_rule_steps_match_the_numpy_model(site, ref):
    """Every step of a short run with the flocking rule, no avoidance and no collisions, against
    the numpy rule and SPEC 2's Euler step from the recorded states (delay of 3 steps)."""
    N, steps = 6, 40
    p = tiring.Params(algorithm="none", rule="flock", n_agents=N, radius=0.0, sensing=0.7,
                      delay=0.045, t_end=0.015 * steps, window=0.0, collisions=False)
    assert p.delay_steps == 3
    rng = np.random.default_rng(5)
    pos0 = rng.uniform(-0.5, 0.5, (2, N, 2))
    vel0 = rng.normal(0.0, 0.12, (2, N, 2))
    res = tiring.simulate(p, [0, 1], record_every=1, initial_positions=pos0, initial_velocities=vel0)
    P, V = res.positions, res.velocities  # [2, steps + 1, N, 2]
    D, dt = p.delay_steps, p.time_step
    worst = 0.0
    for k in range(steps):
        delayed = P[:, max(k - D, 0)]
        u = ref.clip(ref.flock_desired(P[:, k], V[:, k], delayed, sensing=p.sensing,
                                       alpha=p.alpha, beta=p.beta, v0=p.v0), p.a_max)
        v = V[:, k] + dt * u
        worst = max(worst, np.abs(v - V[:, k + 1]).max(), np.abs(P[:, k] + dt * v - P[:, k + 1]).max())
    assert worst < 1e-13
    # the final state's polarisation (window 0: one sample)
    assert np.allclose(res.polarisation, ref.polarisation(V[:, -1]), rtol=0, atol=1e-13)


def test_near_misses_and_polarisation_over_a_run(site, ref):
    """The method's counter and the rule's window metric against the recorded states: the counter
    adds, at every step, the agents with a neighbour inside D_s in the state the step starts
    from; the metric is the mean polarisation of the window's states."""
    N, steps = 8, 300
    p = tiring.Params(algorithm="social", rule="flock", n_agents=N, radius=0.05, sensing=0.5,
                      cautiousness=0.05, t_end=0.015 * steps, window=0.015 * 50)
    rng = np.random.default_rng(3)
    lattice = 0.11 * np.array([[x, y] for y in range(3) for x in range(3)][:N], float)  # D_s = 0.105
    pos0 = np.repeat(lattice[None], 3, axis=0)
    vel0 = 0.12 * np.exp(1j * rng.uniform(0, 2 * np.pi, (3, N)))
    vel0 = np.stack([vel0.real, vel0.imag], axis=-1)
    res = tiring.simulate(p, [0, 1, 2], record_every=1, initial_positions=pos0, initial_velocities=vel0)
    P, V = res.positions, res.velocities
    expect = sum(ref.near_misses(P[:, k], radius=p.radius, sensing=p.sensing) for k in range(steps))
    assert expect.sum() > 0  # a start this crowded has near misses
    assert np.array_equal(res.near_misses, expect)
    w = p.window_steps
    window_mean = np.mean([ref.polarisation(V[:, k]) for k in range(steps - w + 1, steps + 1)], axis=0)
    assert np.allclose(res.polarisation, window_mean, rtol=0, atol=1e-12)
    assert res.to_dict()["near_misses"] == res.near_misses.tolist()


# ---------------------------------------------------------------- single runs from the command line

def test_run_json_names_the_plugins_metrics(site, capsys):
    rc, out, err = cli_here(["run", "--algorithm", "social", "--rule", "flock", "--n-agents", "5",
                        "--radius", "0.05", "--sensing", "0.6", "--cautiousness", "0.3",
                        "--t-end", "15", "--window", "5", "--seeds", "0:2", "--json"], capsys)
    assert rc == 0, err
    d = json.loads(out)
    assert len(d["near_misses"]) == 2 and len(d["polarisation"]) == 2
    assert all(0.0 <= x <= 1.0 for x in d["polarisation"])


def test_a_plugin_file_on_the_command_line_runs_like_the_builtin(env, capsys):
    """benchmarks/plugin/potential_copy.py is potential's code in a file outside the package:
    ``--methods FILE`` registers it (in a ``tiring`` process), and its results equal the
    built-in's (run in this process) bit for bit."""
    common = ["--n-agents", "5", "--radius", "0.05", "--sensing", "0.6", "--cautiousness", "0.3",
              "--t-end", "15", "--window", "5", "--seeds", "0:3", "--json", "--precision", "f64"]
    copy = ROOT / "benchmarks" / "plugin" / "potential_copy.py"
    rc, out_copy, err = cli(["run", "--methods", copy, "--algorithm", "potential_copy", *common], env)
    assert rc == 0, err
    rc, out_builtin, err = cli_here(["run", "--algorithm", "potential", *common], capsys)
    assert rc == 0, err
    a, b = json.loads(out_copy), json.loads(out_builtin)
    for key in ("lam", "fatness", "tangentness", "collisions", "min_distance", "ring_radius", "speed"):
        assert a[key] == b[key], key


# ---------------------------------------------------------------- sweeps, resume, status, plot, tune

def test_a_mixed_grid_gives_a_complete_store_with_the_plugins_arrays(site, mixed):
    grid, out = mixed
    ds = tiring.open_results(out).load()
    assert bool(ds["done"].all())
    algs = [str(a) for a in ds["algorithm"].values]
    assert algs == ["none", "potential", "social"]
    near, pol = ds["near_misses"], ds["polarisation"]
    assert near.attrs.get("long_name") or near.attrs.get("description")
    assert (near.sel(algorithm="social").values >= 0).all()
    others = near.sel(algorithm=["none", "potential"]).values
    assert (others == 0).all()  # not their counter: 0, as for the built-ins' counters
    assert np.isfinite(pol.sel(algorithm="potential").values).all()  # the flock rule ran there
    assert np.isnan(pol.sel(algorithm=["none", "social"]).values).all()  # the ring rule there
    rec = ds.attrs["plugins"]
    assert rec["social"]["origin"] == rec["flock"]["origin"] == "package tiring-socialforce 0.1.0"
    # one cell of the store against a direct simulation of it
    cell = ds.sel(algorithm="social", n_agents=5, radius=0.05, sensing=0.6).isel(caut_index=1)
    p = tiring.Params(algorithm="social", n_agents=5, radius=0.05, sensing=0.6,
                      cautiousness=float(cell["cautiousness"]), t_end=24, window=8)
    res = tiring.simulate(p, [0, 1])
    assert np.array_equal(cell["lam"].values, res.lam)
    assert np.array_equal(cell["near_misses"].values, res.near_misses)


def test_resume_after_a_kill_equals_the_uninterrupted_sweep(tmp_path, env, mixed):
    grid, reference = mixed
    out = tmp_path / "resumed.zarr"
    # tests/crashing.py: the command line with a kill -9 right after the 2nd task is marked done
    crash = subprocess.run([sys.executable, str(ROOT / "tests" / "crashing.py"), "done:2", "run",
                            "--grid", str(grid), "--out", str(out)], capture_output=True,
                           text=True, env=env, timeout=300)
    assert crash.returncode == -signal.SIGKILL, crash.stderr
    partial = tiring.open_results(out)
    assert 0 < int(partial["done"].sum()) < partial["done"].size
    assert main_here(["run", "--grid", grid, "--out", out]) == 0  # the resume, in this process
    a, b = tiring.open_results(out).load(), tiring.open_results(reference).load()
    for name in ("lam", "collisions", "near_misses", "polarisation", "done"):
        assert np.array_equal(a[name].values, b[name].values, equal_nan=True), name


def test_status_and_plot_need_no_plugin_code(tmp_path, env, mixed):
    """status and plot read the store's record of its plug-ins: they run without the example
    installed (PYTHONPATH has tiring only), and label the method as it asks."""
    _, out = mixed
    bare = {**env, "PYTHONPATH": str(ROOT)}
    rc, text, err = cli(["status", out], bare)
    assert rc == 0, err
    assert "social" in text and "potential" in text
    png = tmp_path / "lines.png"
    rc, _, err = cli(["plot", out, "--figure", "lines", "--out", png], bare)
    assert rc == 0, err
    assert png.stat().st_size > 10_000
    from tiring import plots

    ds = tiring.open_results(out)
    fig = plots.fig_lines(ds)
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert "Social force" in legend and "Potential" in legend


def test_dask_workers_load_the_plugin(tmp_path, env, mixed):
    """The mixed grid's plug-in cells (social, and potential under the flock rule) on one Dask
    process worker: the worker loads the plug-in itself, and the values equal the in-process
    sweep's."""
    _, reference = mixed
    grid = tmp_path / "dask.toml"
    grid.write_text(MIXED.replace('["none", "potential", "social"]', '["potential", "social"]')
                    .replace("radius = [0.0, 0.05]", "radius = [0.05]"))
    out = tmp_path / "dask.zarr"
    rc, _, err = cli(["run", "--grid", grid, "--out", out, "--workers", "1"], env)
    assert rc == 0, err
    a = tiring.open_results(out).load()
    b = tiring.open_results(reference).load().sel(algorithm=["potential", "social"], radius=[0.05])
    for name in ("lam", "near_misses", "polarisation"):
        assert np.array_equal(a[name].values, b[name].values, equal_nan=True), name


def test_tune_finds_a_cautiousness_for_the_plugin(tmp_path, site, capsys):
    grid = tmp_path / "tune.toml"
    grid.write_text(textwrap.dedent("""\
        algorithms = ["social"]
        n_agents = [5]
        radius = [0.05]
        sensing = [0.6]
        seeds = {range = [0, 2]}
        [cautiousness]
        count = 6
        [params]
        t_end = 20
        window = 5
        rule = "flock"
        """))
    out = tmp_path / "tune.zarr"
    rc, text, err = cli_here(["tune", "--grid", grid, "--out", out, "--budget", "0.5"], capsys)
    assert rc == 0, err
    import xarray as xr

    ds = xr.open_zarr(out, consolidated=False)
    best = float(ds["best_cautiousness"].sel(algorithm="social").values.ravel()[0])
    assert 1e-4 <= best <= 1.0  # the method's range


# ---------------------------------------------------------------- animate, snapshots, bench

def test_animate_and_snapshots_of_the_plugin(tmp_path, site, capsys):
    gif = tmp_path / "social.gif"
    rc, _, err = cli_here(["animate", "--algorithm", "social", "--rule", "flock", "--n-agents", "5",
                           "--radius", "0.05", "--sensing", "0.6", "--cautiousness", "0.3",
                           "--t-end", "6", "--window", "3", "--frames", "4", "--out", gif], capsys)
    assert rc == 0, err
    assert gif.stat().st_size > 1000
    situations = tmp_path / "situations.toml"
    situations.write_text(textwrap.dedent("""\
        [[situation]]
        key = "social_flock"
        caption = "Social force under the flocking rule"
        [situation.params]
        algorithm = "social"
        rule = "flock"
        n_agents = 6
        radius = 0.05
        sensing = 0.6
        cautiousness = 0.3
        t_end = 12
        window = 3
        """))
    rc, text, err = cli_here(["snapshots", "--situations", situations, "--out", tmp_path / "snaps"],
                             capsys)
    assert rc == 0, err
    assert (tmp_path / "snaps" / "social_flock.png").stat().st_size > 1000
    assert not (tmp_path / "snaps" / "figure2.png").exists()  # the paper's ORCA strip is not asked


def test_bench_measures_the_plugin_beside_potential(site, monkeypatch):
    from tiring import bench

    kw, *_ = bench.WORKLOADS["potential"]  # the same workload, shortened: this checks the plumbing
    monkeypatch.setitem(bench.WORKLOADS, "potential", (dict(kw, n_agents=6), 16, 6, 100, 60))
    report = bench.run(algorithm="social", quick=True, precision="f64")
    rows = {r["workload"]: r for r in report["rows"]}
    assert set(rows) == {"potential", "social"}
    social = rows["social"]
    assert social["anchor"] == "potential"
    assert social["ratio"] == pytest.approx(social["agent_steps_per_s"]
                                            / rows["potential"]["agent_steps_per_s"])
