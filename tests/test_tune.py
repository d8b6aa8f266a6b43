"""The tuner: its method on synthetic landscapes, its budget, its store, resume after kill -9, and
replay against an exhaustive sweep store agreeing with a real tuning run."""
import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from tiring import tuning
from tiring.errors import ConfigError, SimulationError
from tiring.tuning import driver, method


def landscapes(rng, K, C, Z, flat=()):
    """K neighbouring cells on a line whose lambda(c) is one or two bumps drifting with the cell,
    plus per-seed noise; the cells in ``flat`` do not depend on c at all (every c gives the same
    lambda on a seed, as at l_r = 0). Returns [K, C, Z]."""
    x = np.linspace(0, 1, C)
    out = np.empty((K, C, Z))
    centre, second = rng.uniform(0.2, 0.8), rng.uniform(0, 1)
    for k in range(K):
        c = centre + 0.03 * k
        f = 0.8 * np.exp(-((x - c) / 0.15) ** 2) + 0.4 * np.exp(-((x - second) / 0.05) ** 2)
        out[k] = np.clip(f[:, None] + rng.normal(0, 0.08, (C, Z)), 0, 1)
        if k in flat:
            out[k] = rng.uniform(0, 1, Z)[None, :]
    return out


def drive(table, s, limit, coords):
    """Run the method against a full table; every request is checked to be new, and the rounds
    followed incrementally ask for exactly what a replay from an empty table asks for."""
    ev = np.full(table.shape, np.nan)
    rounds = method.Rounds(table.shape)
    while True:
        want, open_ = rounds.next(ev, coords, s, limit)
        again, open_again = method.next_requests(ev, coords, s, limit)
        assert want == again and np.array_equal(open_, open_again)
        if not want:
            return method.answers(ev, coords, s)[0], ev
        for q in want:
            assert np.isnan(ev[q]), "the method asked for a simulation twice"
            ev[q] = table[q]


def test_method_within_budget_and_near_best():
    rng = np.random.default_rng(1)
    K, C, Z, budget = 8, 24, 5, 0.1
    coords = np.arange(K)[:, None]
    s = method.setting_for(C, Z, budget)
    limit = int(budget * K * C * Z)
    gaps = []
    for _ in range(40):
        table = landscapes(rng, K, C, Z, flat=(0,))
        best, ev = drive(table, s, limit, coords)
        used = int(np.sum(~np.isnan(ev)))
        assert used <= limit
        assert np.sum(~np.isnan(ev[0])) == s.screen  # a flat cell closes after its screen
        # a candidate is always run on a prefix of the seeds (paired comparisons)
        run = ~np.isnan(ev)
        assert not np.any(run[:, :, 1:] & ~run[:, :, :-1])
        mean = table.mean(axis=2)
        gaps.extend(mean.max(axis=1)[1:] - mean[np.arange(K), best][1:])
    gaps = np.array(gaps)
    print(f"within 0.05 of the best c_r (all seeds) in {np.mean(gaps <= 0.05):.0%}")
    assert np.mean(gaps <= 0.05) >= 0.8  # a c_r picked at random: 7%; 20% of the budget: 100%


def test_method_at_the_paper_resolution():
    """100 c_r values, 4 cells (as tuner-ref: 2 r x 2 l_r), 5 seeds, 5% of the budget (25
    simulations per cell): a broad bump drifting over the cells and a narrow lower peak, noise 0.15
    per seed. The surrogate's c bandwidths there include widths in steps of a 24-value grid
    (``caut_bandwidths``); the chosen c_r lies within 0.05 of the true best mean in most cells
    (a c_r picked at random: 6%)."""
    rng = np.random.default_rng(7)
    K, C, Z, budget = 4, 100, 5, 0.05
    coords = np.array([(0, 0), (0, 1), (1, 0), (1, 1)])
    s = method.setting_for(C, Z, budget)
    assert max(method.caut_bandwidths(C, s)) > 4 * max(s.caut_bandwidths)
    assert method.caut_bandwidths(24, s) == list(s.caut_bandwidths)
    x = np.linspace(0, 1, C)
    gaps, random_gaps = [], []
    for _ in range(8):
        centre, second = rng.uniform(0.2, 0.8), rng.uniform(0, 1)
        truth = np.array([0.1 + 0.7 * np.exp(-((x - centre - 0.05 * k) / 0.12) ** 2)
                          + 0.45 * np.exp(-((x - second) / 0.04) ** 2) for k in range(K)])
        table = np.clip(truth[:, :, None] + rng.normal(0, 0.15, (K, C, Z)), 0, 1)
        ev, rounds = np.full(table.shape, np.nan), method.Rounds(table.shape)
        while (want := rounds.next(ev, coords, s, int(budget * K * C * Z))[0]):
            for q in want:
                ev[q] = table[q]
        best = method.answers(ev, coords, s)[0]
        assert np.sum(~np.isnan(ev)) <= budget * K * C * Z
        gaps.extend(truth.max(axis=1) - truth[np.arange(K), best])
        random_gaps.extend(truth.max(axis=1)[:, None] - truth)
    gaps = np.array(gaps)
    print(f"mean gap {gaps.mean():.3f}, within 0.05 in {np.mean(gaps <= 0.05):.0%}, random "
          f"{np.mean(np.array(random_gaps) <= 0.05):.0%}")
    assert np.mean(gaps <= 0.05) >= 0.5 and gaps.mean() <= 0.07
    assert np.mean(np.array(random_gaps) <= 0.05) <= 0.2


def test_method_is_a_pure_function_of_evaluations():
    """Replaying any partial table gives the same requests: what resume relies on."""
    rng = np.random.default_rng(5)
    table = landscapes(rng, 4, 16, 4)
    coords = np.arange(4)[:, None]
    s = method.setting_for(16, 4, 0.25)
    ev = np.full(table.shape, np.nan)
    for rnd in range(6):
        want, _ = method.next_requests(ev, coords, s, 64)
        if not want:  # the search has ended (after its screen of 8 values and a few rounds)
            assert rnd >= 3
            break
        assert method.next_requests(ev.copy(), coords, s, 64)[0] == want
        for q in want[:-1]:  # all of a round but one: as if killed mid-round
            ev[q] = table[q]
        again, _ = method.next_requests(ev, coords, s, 64)
        assert set(again) == {q for q in want if np.isnan(ev[q])}
        for q in again:
            ev[q] = table[q]


def test_surrogate_recovers_a_known_argmax_from_sparse_evaluations():
    """A smooth landscape over a 6 x 6 grid of cells and 24 values, its best value drifting across
    the grid, seen without noise at 6 staggered values per cell on one seed (4.6 index steps apart, the
    neighbours half-way between): the surrogate's
    argmax lies closer to the true one than the best value the cell ran itself (0.7 index steps
    off on average, against 1.2; at most 3); the method's answers (the cell's own seed means
    blended with the surrogate) are no further off than the cell's own best value."""
    coords = np.array([(i, j) for i in range(6) for j in range(6)])
    C, Z = 24, 3
    peak = 4 + 2.5 * coords[:, 0] + 0.8 * coords[:, 1]  # index of the best value, 4 .. 20.5
    lam = 0.2 + 0.6 * np.exp(-0.5 * ((np.arange(C)[None, :] - peak[:, None]) / 3.0) ** 2)  # [K, C]
    s = method.Setting(screen=6)
    ev = np.full((len(coords), C, Z), np.nan)
    for k, c, z in method.round_requests(ev, coords, s, 0, np.ones(len(coords), bool)):
        ev[k, c, z] = lam[k, c]
    run = ~np.isnan(ev[:, :, 0])
    assert run.sum(axis=1).max() == 6 and len({tuple(np.nonzero(r)[0]) for r in run}) == 2  # staggered
    n = method.depth(ev).astype(float)
    mu = method.surrogate(np.nan_to_num(ev).sum(axis=2), n, coords.astype(float), s)
    own = np.nanargmax(np.where(run, ev[:, :, 0], np.nan), axis=1)
    err, own_err = np.abs(np.argmax(mu, axis=1) - peak), np.abs(own - peak)
    assert err.mean() <= 0.8 and err.mean() < 0.75 * own_err.mean() and err.max() <= 3
    best, est = method.answers(ev, coords, s)
    assert np.abs(best - peak).mean() <= own_err.mean() and np.abs(best - peak).max() <= 3
    assert np.all(est > 0.2)
    # a flat landscape is flat for the surrogate too
    flat = np.full_like(ev, np.nan)
    flat[~np.isnan(ev)] = 0.5
    np.testing.assert_allclose(method.surrogate(np.nan_to_num(flat).sum(axis=2), n, coords.astype(float), s), 0.5)


def test_budget_is_never_exceeded():
    """Over shapes, budgets and noise, the method never asks for more than its cap, never for an
    evaluation twice, and runs every value on a prefix of the seeds."""
    rng = np.random.default_rng(3)
    for K, C, Z, budget in [(5, 12, 2, 0.1), (9, 24, 5, 0.05), (4, 8, 3, 0.5), (7, 16, 4, 1.0), (3, 6, 1, 0.2)]:
        coords = np.array([(k % 3, k // 3) for k in range(K)])
        table = np.clip(rng.normal(0.4, 0.25, (K, C, Z)), 0, 1)
        s = method.setting_for(C, Z, budget)
        limit = int(budget * K * C * Z)
        best, ev = drive(table, s, limit, coords)
        run = ~np.isnan(ev)
        assert run.sum() <= limit and best.shape == (K,) and np.all((0 <= best) & (best < C))
        assert not np.any(run[:, :, 1:] & ~run[:, :, :-1])


GRID = textwrap.dedent("""
    name = "tiny-tune"
    algorithms = ["potential"]
    radius = [0.05, 0.12]
    sensing = [0.5]
    seeds = {{range = [0, {seeds}]}}
    [cautiousness]
    count = 12
    [params]
    t_end = 60.0
    window = 20.0
""")


def _cli(tmp_path, *args, seeds=2, env_extra=None, crash=None):
    """``tiring ARGS[0] --grid G ARGS[1:]`` in a child; ``crash``: a tests/crashing.py spec it dies at."""
    grid = tmp_path / f"g{seeds}.toml"
    grid.write_text(GRID.format(seeds=seeds))
    env = dict(os.environ, **(env_extra or {}))
    head = ([sys.executable, os.path.join(os.path.dirname(os.path.abspath(__file__)), "crashing.py"), crash]
            if crash else [sys.executable, "-m", "tiring.cli"])
    return subprocess.run([*head, *args[:1], "--grid", str(grid), *args[1:]],
                          capture_output=True, text=True, env=env, timeout=600)


def test_tune_store_resumes_after_kill(tmp_path):
    import xarray as xr

    ref = tmp_path / "ref.zarr"
    proc = _cli(tmp_path, "tune", "--out", str(ref), "--budget", "0.5")
    assert proc.returncode == 0, proc.stderr
    broken = tmp_path / "broken.zarr"
    proc = _cli(tmp_path, "tune", "--out", str(broken), "--budget", "0.5",
                crash="round:2")
    assert proc.returncode == -9
    from tiring import status

    cut = status.status(broken)  # a tune store killed mid-search: not complete, nothing damaged
    assert cut["kind"] == "tune" and not cut["complete"] and not cut["damaged"]
    assert cut["cells_answered"] < cut["cells"] == 2 and "remaining: " in status.status_text(broken)
    proc = _cli(tmp_path, "tune", "--out", str(broken), "--budget", "0.5")
    assert proc.returncode == 0, proc.stderr
    s = status.status(broken)
    assert s["complete"] and status.status_text(broken).endswith("\ncomplete")
    for alg, v in s["algorithms"].items():  # the search within the cap; its count is the store's
        assert v["cells_answered"] == v["cells"] and v["simulations"] <= v["cap"] == int(0.5 * v["cells"] * 12 * 2)
        assert v["simulations"] == np.isfinite(xr.open_zarr(broken).lam_eval.sel(algorithm=alg).values).sum()
        assert v["seconds"] > 0
    a, b = xr.open_zarr(ref), xr.open_zarr(broken)
    for name in ("best_cautiousness", "best_caut_index", "best_lam", "best_lam_std", "simulations",
                 "lam_eval", "speed_eval", "brakes_eval", "collisions_eval"):
        np.testing.assert_array_equal(a[name].values, b[name].values)
    assert bool(a.done.all())
    # every cell records the engine time of its simulations, the killed run's lost batch aside
    assert (a.task_seconds.values > 0).all() and (b.task_seconds.values > 0).all()
    assert a.attrs["tiring_kind"] == "tune" and a.attrs["created"].endswith("+00:00")
    assert float(a.simulations.sum()) <= 0.5 * 2 * 12 * 2
    # a finished store is not recomputed; another budget would change its answers
    proc = _cli(tmp_path, "tune", "--out", str(ref), "--budget", "0.5")
    assert proc.returncode == 0 and "0 simulations run" in proc.stdout
    proc = _cli(tmp_path, "tune", "--out", str(ref), "--budget", "0.3")
    assert proc.returncode == 2 and "budget" in proc.stderr
    proc = _cli(tmp_path, "tune", "--out", str(ref), "--budget", "0.5", "--tuning-seeds", "1")
    assert proc.returncode == 2 and "tuning_seeds" in proc.stderr and "first 2 seeds" in proc.stderr
    # Figures 4 and 5 draw from the tune store
    from tiring import plots

    written = plots.plot(str(ref), "best", tmp_path / "best.png")
    assert written and all(os.path.getsize(p) > 0 for p in written)


def test_replay_agrees_with_a_real_tuning_run(tmp_path):
    """The sweep of a 4-seed grid, replayed with 2 tuning seeds, asks for the same simulations,
    sees the same values and gives the same answers as a real tune of that grid on its first 2
    seeds, which leaves the other 2 unrun; the held-out comparison of the tune store
    (analysis.compare_tune) gives the replay's regrets."""
    import xarray as xr

    from tiring import analysis

    sweep = tmp_path / "sweep.zarr"
    proc = _cli(tmp_path, "run", "--out", str(sweep), seeds=4)
    assert proc.returncode == 0, proc.stderr
    real = tmp_path / "tune.zarr"
    proc = _cli(tmp_path, "tune", "--out", str(real), "--budget", "0.5", "--tuning-seeds", "2", seeds=4)
    assert proc.returncode == 0, proc.stderr
    r = tuning.heldout.replay_cells(str(tmp_path / "g4.toml"), sweep, budget=0.5, tuning_seeds=2)
    t = xr.open_zarr(real)
    assert t.attrs["tuning_seeds"] == 2 and np.all(np.isnan(t.lam_eval.values[..., 2:]))
    for cell, ev in r["evaluations"].items():
        np.testing.assert_array_equal(ev, t.lam_eval.values[cell][:, :2])
        assert r["tuner"][cell] == int(t.best_caut_index.values[cell])
    # every metric of every simulation the tune ran is the sweep's, in the same units; NaN elsewhere
    sw = xr.open_zarr(sweep)
    ran = np.isfinite(t.lam_eval.values)
    names = [m for m in sw.attrs["metrics"]]
    assert "speed" in names and "brakes" in names and len(names) >= 9
    for m in names:
        tv, sv = t[m + "_eval"].values, sw[m].values[..., :2]
        assert t[m + "_eval"].attrs["units"] == sw[m].attrs["units"]
        np.testing.assert_array_equal(tv[..., :2][ran[..., :2]], sv[ran[..., :2]])
        assert np.all(np.isnan(tv[~ran]))
    cmp = analysis.compare_tune(str(sweep), str(real))
    assert cmp["cells"] == 2 and cmp["tuning_seeds"] == [0, 1] and cmp["held_out_seeds"] == [2, 3]
    np.testing.assert_allclose(sorted(cmp["regret"]), sorted(r["regret"].values()))
    proc = _cli(tmp_path, "tune", "--replay", str(sweep), "--budget", "0.5", "--tuning-seeds", "2",
                "--json", seeds=4)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["cells"] == 2 and summary["tuning_seeds"] == [0, 1]
    assert summary["held_out_seeds"] == [2, 3]
    assert summary["split0"]["budget"] == float(t.simulations.sum()) / (2 * 12 * 2) <= 0.5
    assert summary["splits"] == 16
    for key in ("within_0_02", "regret_mean", "regret_p95", "figure5_error"):
        assert np.isfinite(summary[key])
    spread = tuning.replay(str(tmp_path / "g4.toml"), sweep, budget=0.5, tuning_seeds=2, splits=3)
    assert spread["splits"] == 3
    assert spread["within_0_02_min"] <= spread["split0"]["within_0_02"] <= spread["within_0_02_max"]
    # replay refuses another grid's store and an incomplete one
    proc = _cli(tmp_path, "tune", "--replay", str(sweep), seeds=2)
    assert proc.returncode == 2 and "holds another grid" in proc.stderr and "seeds" in proc.stderr
    proc = _cli(tmp_path, "tune", "--replay", str(real), seeds=2)
    assert proc.returncode == 2 and "not a sweep store" in proc.stderr


def test_tune_in_worker_processes_is_the_tune_in_one(tmp_path):
    """Two algorithms searched in two processes (one each) run the same simulations, see the same
    values and write the same answers as one process searching both."""
    import xarray as xr

    small = {"name": "two-methods", "algorithms": ["potential", "gyro"], "radius": [0.05, 0.12],
             "sensing": [0.5], "seeds": {"range": [0, 2]}, "cautiousness": {"count": 8},
             "params": {"t_end": 40.0, "window": 20.0}}
    one, two = tmp_path / "one.zarr", tmp_path / "two.zarr"
    a = tuning.tune(small, one, budget=0.5, workers=1, progress=False)
    b = tuning.tune(small, two, budget=0.5, workers=2, progress=False)
    assert a["simulations_run"] == b["simulations_run"] > 0
    x, y = xr.open_zarr(one), xr.open_zarr(two)
    for name in ("best_cautiousness", "best_caut_index", "best_lam", "simulations", "done",
                 "lam_eval", "speed_eval", "collisions_eval"):
        np.testing.assert_array_equal(x[name].values, y[name].values)
    assert bool(y.done.all())
    with pytest.raises(ConfigError, match="workers: must be an integer >= 1"):
        tuning.tune(small, tmp_path / "bad.zarr", workers=0)
    assert not (tmp_path / "bad.zarr").exists()


def test_confirm_runs_every_answer_on_every_tuning_seed(tmp_path):
    """--confirm runs each answer on the tuning seeds it lacks: the answers and the search's
    simulations stay, every answer's lambda is then its measured mean over all tuning seeds. A
    store tuned without it and resumed with it (in two worker processes) equals one tuned with it
    from the start (in one)."""
    import xarray as xr

    small = {"name": "two-methods", "algorithms": ["potential", "gyro"], "radius": [0.05, 0.12],
             "sensing": [0.5], "seeds": {"range": [0, 3]}, "cautiousness": {"count": 16},
             "params": {"t_end": 40.0, "window": 20.0}}
    late, once = tmp_path / "late.zarr", tmp_path / "once.zarr"
    tuning.tune(small, late, budget=0.2, workers=1, progress=False)
    before = xr.open_zarr(late).load()
    assert (before.best_seeds.values < 3).any()  # the case confirmation is for
    r = tuning.tune(small, late, budget=0.2, workers=2, progress=False, confirm=True)
    tuning.tune(small, once, budget=0.2, workers=1, progress=False, confirm=True)
    after, one = xr.open_zarr(late).load(), xr.open_zarr(once).load()
    lack = int(np.sum(3 - before.best_seeds.values))
    assert r["simulations_run"] == lack
    for name in ("best_caut_index", "best_cautiousness", "simulations", "done"):
        np.testing.assert_array_equal(after[name].values, before[name].values)
    ran = np.isfinite(before.lam_eval.values)
    np.testing.assert_array_equal(after.lam_eval.values[ran], before.lam_eval.values[ran])
    lam = after.lam_eval.values
    for a in range(2):
        for rr in range(2):
            cell = (a, 0, rr, 0)
            at = lam[cell][int(after.best_caut_index.values[cell])]
            assert np.isfinite(at).all() and after.best_seeds.values[cell] == 3
            assert after.best_lam.values[cell] == pytest.approx(np.mean(at), abs=1e-12)
            assert after.best_lam_std.values[cell] == pytest.approx(np.std(at), abs=1e-12)
    assert int(np.sum(np.isfinite(lam))) == int(before.simulations.values.sum()) + lack
    for name in ("best_caut_index", "best_lam", "best_lam_std", "best_seeds", "simulations",
                 "lam_eval", "speed_eval"):
        np.testing.assert_array_equal(after[name].values, one[name].values)
    again = tuning.tune(small, late, budget=0.2, workers=1, progress=False, confirm=True)
    assert again["simulations_run"] == 0


def test_a_failing_tune_worker_is_reported_with_its_message(tmp_path):
    """A worker process that fails reports its own error, not only its exit code."""
    job = {"grid": {"algorithms": ["potential"], "radius": [0.1], "sensing": [0.5], "seeds": [0],
                    "cautiousness": {"count": 2}},
           "algorithm": "no-such-method", "plugins": [], "out": str(tmp_path / "x.zarr"), "Z": 1,
           "budget": 0.5, "arch": "cpu", "precision": "f64", "confirm": False}
    with pytest.raises(SimulationError, match="tune: no-such-method: "):
        driver._in_workers([job], 1, None)


def test_tune_bad_input(tmp_path):
    small = {"algorithms": ["potential"], "radius": [0.1], "sensing": [0.5], "seeds": [0, 1],
             "cautiousness": {"count": 4}}
    with pytest.raises(ConfigError, match="budget"):
        tuning.tune(small, tmp_path / "x.zarr", budget=2.0)
    for bad in (0, 3, 1.5, True):
        with pytest.raises(ConfigError, match=r"tuning_seeds: must be an integer in \[1, 2\]"):
            tuning.tune(small, tmp_path / "x.zarr", tuning_seeds=bad)
    assert not (tmp_path / "x.zarr").exists()
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "data.txt").write_text("mine")
    with pytest.raises(ConfigError, match="not a tiring tune store"):
        tuning.tune(small, foreign)
    assert (foreign / "data.txt").read_text() == "mine"
    with pytest.raises(ConfigError, match="tuning_seeds"):
        tuning.heldout.split_seeds(2, 2)
    with pytest.raises(ConfigError, match="does not exist"):
        tuning.replay(small, tmp_path / "nothing.zarr")
    assert driver.cap(driver.problems(_grid(small))[0], 4, 2, 0.5) == 4  # 1 cell x 4 c_r x 2 seeds x 0.5
    # a simulation without a finite lambda stops the tune instead of being asked for forever
    prob = driver.problems(_grid(small))[0]
    with pytest.raises(SimulationError, match="c_r index"):
        driver.search(prob, np.full((1, 4, 2), np.nan), lambda want: [np.nan] * len(want),
                      method.setting_for(4, 2, 0.5), 4)


def _grid(spec):
    from tiring import grid

    return grid.load(spec)


# ---------------------------------------------------------------- the yardstick

SYNTH = textwrap.dedent("""
    name = "synth-yardstick"
    algorithms = ["potential", "orca"]
    radius = [0.05, 0.1, 0.2]
    sensing = [0.5, 1.0]
    seeds = {range = [0, 6]}
    [cautiousness]
    count = 8
""")


def _synthetic_store(tmp_path, undone=()):
    """A sweep store of SYNTH filled with made-up lambdas (no simulation): per cell a bump over
    c_r plus seed noise, a flat cell (every c_r equal on a seed) among them; the cells in
    ``undone`` are left unfinished. Returns (grid path, store path, lam [A, M, R, L, C, Z])."""
    import zarr

    from tiring import grid as grid_mod, store

    gpath = tmp_path / "synth.toml"
    gpath.write_text(SYNTH)
    g = grid_mod.load(str(gpath))
    path = tmp_path / "synth.zarr"
    store.create(path, g, arch="cpu", precision="f64")
    rng = np.random.default_rng(11)
    A, M, R, L, C, Z = g.shape
    x = np.arange(C)
    lam = np.full(g.shape, np.nan)
    grp = zarr.open_group(str(path), mode="r+")
    for cell in g.cells():
        peak = rng.uniform(0, C - 1)
        table = np.clip(0.7 * np.exp(-0.5 * ((x - peak) / 1.5) ** 2)[:, None]
                        + rng.normal(0, 0.15, (C, Z)), 0, 1)
        if cell == (1, 0, 2, 1):
            table = np.repeat(rng.uniform(0, 1, Z)[None, :], C, axis=0)
        lam[cell] = table
        if cell not in undone:
            grp["lam"][cell] = table
            grp["done"][cell] = True
    return gpath, path, lam


def _held_out_by_hand(lam, cells, tuned, order, k):
    """The yardstick computed directly from the raw table, loop by loop, for one split: per-cell
    regret, and the Figure 5 error over (algorithm, r) at N index 0 (the grid's only N)."""
    regret, curves = {}, {}
    for cell in cells:
        tab = lam[cell]  # [C, Z]
        ex = max(range(tab.shape[0]), key=lambda c: sum(tab[c, z] for z in order[:k]) / k)
        held = [sum(tab[c, z] for z in order[k:]) / (len(order) - k) for c in range(tab.shape[0])]
        regret[cell] = held[ex] - held[tuned[cell]]
        curves.setdefault((cell[0], cell[2]), []).append((held[tuned[cell]], held[ex]))
    diffs = [abs(sum(t for t, _ in v) / len(v) - sum(e for _, e in v) / len(v)) for v in curves.values()]
    return regret, sum(diffs) / len(diffs)


def test_yardstick_against_a_direct_computation(tmp_path):
    """On a synthetic store, the replay's regret mean and 95th percentile over cells and splits,
    its Figure 5 error and its within-0.02 share equal a direct computation from the raw table
    (given the tuner's choices, the one thing the replay alone decides)."""
    gpath, path, lam = _synthetic_store(tmp_path)
    proc = _cli(tmp_path, "tune", "--replay", str(path), "--budget", "0.25", "--splits", "4", "--json")
    assert proc.returncode == 2  # _cli passes its own grid, not SYNTH
    proc = subprocess.run([sys.executable, "-m", "tiring.cli", "tune", "--grid", str(gpath), "--replay",
                           str(path), "--budget", "0.25", "--splits", "4", "--json"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    s = json.loads(proc.stdout)
    k, Z = 3, 6
    cells = [(a, 0, r, l) for a in range(2) for r in range(3) for l in range(2)]
    all_regret, fig5, within, first_regret, first_orca = [], [], [], [], []
    for j in range(4):
        order = list(range(Z)) if j == 0 else [int(i) for i in np.random.default_rng(j).permutation(Z)]
        r = tuning.heldout.replay_cells(str(gpath), path, budget=0.25, split=j)
        assert r["seeds"] == order
        regret, f5 = _held_out_by_hand(lam, cells, r["tuner"], order, k)
        for c in cells:
            assert r["regret"][c] == pytest.approx(regret[c], abs=1e-12)
        all_regret += [regret[c] for c in cells]
        fig5.append(f5)
        first = {c: int(np.argmax(lam[c][:, order[0]])) for c in cells}  # the first_seed reference
        first_by_cell = _held_out_by_hand(lam, cells, first, order, k)[0]
        first_regret += list(first_by_cell.values())
        first_orca += [first_by_cell[c] for c in cells if c[0] == 1]
        within.append(np.mean([regret[c] <= 0.02 for c in cells]))
    assert s["cells"] == 12 and s["splits"] == 4 and s["tuning_seeds"] == [0, 1, 2]
    assert s["regret_mean"] == pytest.approx(np.mean(all_regret), abs=1e-12)
    srt = sorted(all_regret)  # numpy's default percentile: linear between order statistics
    pos = 0.95 * (len(srt) - 1)
    lo = int(pos)
    assert s["regret_p95"] == pytest.approx(srt[lo] + (pos - lo) * (srt[lo + 1] - srt[lo]), abs=1e-12)
    assert s["figure5_error"] == pytest.approx(np.mean(fig5), abs=1e-12)
    assert s["figure5_error_worst_split"] == pytest.approx(max(fig5), abs=1e-12)
    assert s["within_0_02"] == pytest.approx(np.mean(within), abs=1e-12)
    assert s["figure5_points"] == 6 and 0 < s["budget"] <= 0.25
    assert s["references"]["first_seed"]["regret_mean"] == pytest.approx(np.mean(first_regret), abs=1e-12)
    assert s["store_share"] == pytest.approx(s["budget"] * k / Z)
    assert set(s["per_algorithm"]) == {"potential", "orca"}
    assert s["per_algorithm"]["orca"]["cells"] == 6
    assert s["per_algorithm"]["orca"]["references"]["first_seed"]["regret_mean"] == pytest.approx(
        np.mean(first_orca), abs=1e-12)
    from test_analysis import _analyze_module  # results/analyze.py's per-method table of the rules

    row = [x for x in _analyze_module().t_replay_rules(s).splitlines() if x.startswith("| orca |")]
    assert len(row) == 1 and f"{np.mean(first_orca):.3f} / " in row[0].split("|")[-4]
    # the text form carries the same numbers
    proc = subprocess.run([sys.executable, "-m", "tiring.cli", "tune", "--grid", str(gpath), "--replay",
                           str(path), "--budget", "0.25", "--splits", "4"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0 and f"mean {s['regret_mean']:.4f}" in proc.stdout
    assert f"{s['figure5_error']:.4f} on average" in proc.stdout


def test_figure5_error_by_hand():
    """Three cells of one algorithm: two at r index 0 (l_r 0 and 1), one at r index 1; a fourth at
    another N is not in Figure 5. Curves: tuned (0.5 + 0.7) / 2 = 0.6 and 0.2 at the two r,
    exhaustive (0.9 + 0.7) / 2 = 0.8 and 0.3: error (0.2 + 0.1) / 2 = 0.15."""
    cells = [(0, 1, 0, 0), (0, 1, 0, 1), (0, 1, 1, 0), (0, 0, 0, 0)]
    held = np.array([[0.5, 0.9], [0.7, 0.1], [0.2, 0.3], [0.0, 1.0]])
    tuned, exhaustive = np.array([0, 0, 0, 0]), np.array([1, 0, 1, 1])
    f = tuning.heldout.figure5_error(cells, held, tuned, exhaustive, n_index=1)
    assert f["error"] == pytest.approx(0.15)
    assert f["points"] == {(0, 0): pytest.approx((0.6, 0.8)), (0, 1): pytest.approx((0.2, 0.3))}
    np.testing.assert_allclose(tuning.heldout.regrets(held, tuned, exhaustive), [0.4, 0.0, 0.1, 1.0])


def test_replay_of_a_partial_store(tmp_path):
    """An unfinished store is refused unless --partial, which replays its finished cells only."""
    gpath, path, _ = _synthetic_store(tmp_path, undone=((0, 0, 1, 0), (1, 0, 0, 1)))
    with pytest.raises(ConfigError, match="not complete"):
        tuning.replay(str(gpath), path, splits=1)
    s = tuning.replay(str(gpath), path, budget=0.25, splits=2, partial=True)
    assert s["partial"] and s["cells"] == 10 and s["grid_cells"] == 12
    assert s["method_version"] == method.Setting.version
    import importlib.util  # results/analyze.py's table of it says that it is partial
    from pathlib import Path
    spec = importlib.util.spec_from_file_location("analyze", Path(__file__).resolve().parents[1] / "results" / "analyze.py")
    analyze = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(analyze)
    table = analyze.t_replay(s, s)
    assert "partial: 10 of 12 cells" in table and f"| v{method.Setting.version} all methods | 10 |" in table
    r = tuning.heldout.replay_cells(str(gpath), path, budget=0.25, partial=True)
    assert (0, 0, 1, 0) not in r["regret"] and len(r["regret"]) == 10


def test_screen_finds_a_narrow_peak_at_the_paper_resolution():
    """100 c_r values, 4 cells, 5 seeds, 5% of the budget: a broad low hump and a narrow higher
    peak (2.5% of the range wide, 0.45 above the base) at a random place, noise 0.1 per seed. The
    screen takes half of a cell's 25 simulations (12 values, staggered: 24 over the checkerboard),
    so the peak is found in most cells; version 4's 6-value screen mostly ends on the hump."""
    rng = np.random.default_rng(11)
    K, C, Z, budget = 4, 100, 5, 0.05
    coords = np.array([(0, 0), (0, 1), (1, 0), (1, 1)])
    x = np.linspace(0, 1, C)
    s = method.setting_for(C, Z, budget)
    assert s.screen == 12 and method.setting_for(C, Z, 0.1).screen == 12  # at most 12 at 100 values
    assert method.setting_for(24, 5, 0.1).screen == method.setting_for(24, 5, 0.5).screen == 6
    old = method.Setting(screen=6)  # version 4's screen, everything else the same
    gaps = {"new": [], "old": []}
    for _ in range(6):
        peak, hump = rng.uniform(0.1, 0.9), rng.uniform(0.1, 0.9)
        truth = np.array([0.2 + 0.3 * np.exp(-((x - hump) / 0.2) ** 2)
                          + 0.45 * np.exp(-((x - peak - 0.005 * k) / 0.025) ** 2) for k in range(K)])
        table = np.clip(truth[:, :, None] + rng.normal(0, 0.1, (K, C, Z)), 0, 1)
        for name, setting in (("new", s), ("old", old)):
            ev, rounds = np.full(table.shape, np.nan), method.Rounds(table.shape)
            while (want := rounds.next(ev, coords, setting, int(budget * K * C * Z))[0]):
                for q in want:
                    ev[q] = table[q]
            assert np.sum(~np.isnan(ev)) <= budget * K * C * Z
            best = method.answers(ev, coords, setting)[0]
            gaps[name].extend(truth.max(axis=1) - truth[np.arange(K), best])
    new, old_gaps = np.array(gaps["new"]), np.array(gaps["old"])
    print(f"mean gap to the true best: {new.mean():.3f} (version 4's screen: {old_gaps.mean():.3f})")
    assert new.mean() <= 0.045 and np.mean(new <= 0.05) >= 0.7  # measured 0.036, 75%
    assert old_gaps.mean() >= new.mean() + 0.015  # measured 0.064: the screen is what matters
