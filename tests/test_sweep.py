"""Sweeps: grids, the zarr store, resume after kill -9, Dask == in-process, bad input, the CLI.

Tiny grids with t_end = 30 s keep this file short; the simulations themselves are tested elsewhere.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from tiring import ConfigError, grid as G, store as S, sweep
from tiring import status as status_mod
from tiring.result import METRICS

TINY = textwrap.dedent("""\
    name = "tiny"
    description = "test grid"
    algorithms = ["none", "potential"]
    n_agents = [5]
    radius = [0.0, 0.05]
    sensing = {linspace = [0.5, 1.0, 2]}
    seeds = {range = [0, 3]}
    task_swarms = 6          # 2 none cells (3 seeds) or 1 potential cell (2 c_r x 3 seeds) a task

    [cautiousness]
    count = 2

    [params]
    t_end = 30
    window = 10
    """)

ENV = {**os.environ, "ENABLE_TAICHI_HEADER_PRINT": "0"}
TESTS = os.path.dirname(os.path.abspath(__file__))  # tests/crashing.py: kill -9 at a chosen point


def _tree(path):
    """Every file under path with its size and mtime: to prove a store was not touched."""
    out = {}
    for root, _, files in os.walk(path):
        for f in files:
            p = os.path.join(root, f)
            st = os.stat(p)
            out[os.path.relpath(p, path)] = (st.st_size, st.st_mtime_ns)
    return out


def _values(path):
    ds = S.open_results(path).load()
    return {m: ds[m].values for m in METRICS}, ds["done"].values


def _assert_same(a, b):
    va, da = a
    vb, db = b
    assert np.array_equal(da, db)
    for m in METRICS:
        assert np.array_equal(va[m], vb[m], equal_nan=True), m


@pytest.fixture(scope="module")
def grid_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("grid") / "tiny.toml"
    p.write_text(TINY)
    return str(p)


@pytest.fixture(scope="module")
def reference(grid_file, tiny_reference):
    """An uninterrupted in-process run of the tiny grid (tests/conftest.py: tests/data/tiny.toml,
    which is TINY, swept once for the session)."""
    with open(os.path.join(TESTS, "data", "tiny.toml"), encoding="utf-8") as f:
        assert f.read() == TINY
    return tiny_reference


def _sweep_script(grid_file, out, **kw):
    args = ", ".join(f"{k}={v!r}" for k, v in kw.items())
    return ("from tiring.sweep import run_grid; "
            f"run_grid({grid_file!r}, {out!r}, progress=False{', ' + args if args else ''})")


def _run_sub(code, env=None, timeout=120):
    """Run python -c code in its own process group; kill the group on timeout."""
    proc = subprocess.Popen([sys.executable, "-c", code], env=env or ENV, start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        pytest.fail(f"subprocess timed out after {timeout} s")
    return proc.returncode, out, err


# ---------------------------------------------------------------- grids

def test_grid_parse_axes_and_tasks(grid_file):
    g = G.load(grid_file)
    assert g.name == "tiny"
    assert g.shape == (2, 1, 2, 2, 2, 3)
    assert np.isnan(g.cautiousness[0]).all()  # none ignores c_r
    assert g.cautiousness[1].tolist() == [0.0, 1.0]  # potential's registry range, linear
    assert g.total_simulations == 4 * 3 + 4 * 6
    tasks = g.tasks()
    assert [t.algorithm for t in tasks] == ["none"] * 2 + ["potential"] * 4
    assert tasks[0].cells == [(0, 0), (0, 1)] and tasks[2].cells == [(0, 0)]
    # every cell in exactly one task
    cells = [(t.a, t.m, r, l) for t in tasks for r, l in t.cells]
    assert sorted(cells) == sorted(g.cells()) and len(set(cells)) == len(cells)
    # the fingerprint is about values, not wording
    same = G.loads(TINY.replace('name = "tiny"', 'name = "other"').replace("[0, 3]", "[0, 3, 1]"))
    assert same.fingerprint() == g.fingerprint()
    assert G.loads(TINY.replace("t_end = 30", "t_end = 31")).fingerprint() != g.fingerprint()
    # the spec stored in a store is itself a valid grid with the same fingerprint
    assert G.parse(g.spec()).fingerprint() == g.fingerprint()


def test_grid_logspace_select_and_overrides():
    g = G.loads(textwrap.dedent("""\
        algorithms = ["potential", "cbc", "orca"]
        n_agents = [5, 10, 20]
        radius = {linspace = [0.0, 0.25, 6]}
        sensing = [0.5, 1.0]
        seeds = [0, 2, 7]
        [cautiousness]
        count = 3
        cbc = {logspace = [1e-2, 1e2, 3]}
        [params]
        t_end = 100
        window = 20
        [params.potential]
        t_end = 200
        [[select]]
        n_agents = [20]
        [[select]]
        algorithms = ["cbc", "orca"]
        radius = [0.15]
        sensing = [1.0]
        """))
    assert np.allclose(g.cautiousness[1], [1e-2, 1.0, 1e2])
    assert np.allclose(g.cautiousness[2], [0.1, 1.0, 10.0])  # orca's range, log-spaced
    assert g.params["potential"]["t_end"] == 200 and g.params["cbc"]["t_end"] == 100
    # N = 20: all 6 x 2 cells of 3 algorithms; N = 5, 10: only (cbc, orca) at r = 0.15, l_r = 1
    assert g.selected.sum() == 3 * 12 + 2 * 2
    assert g.selected[1, 0, 3, 1] and not g.selected[0, 0, 3, 1]


def test_presets_parse():
    names = G.presets()
    assert {"demo", "quick", "fig3", "fig7"} <= set(names)
    for name in names:
        g = G.load(name)
        assert g.total_simulations > 0
    fig3 = G.load("fig3")
    assert fig3.shape == (4, 1, 25, 25, 100, 50)
    assert fig3.params["potential"] == {}  # paper defaults: 32000 s for potential, 12000 s for cbc
    assert G.load("fig7").n_agents.tolist() == [5, 10, 15, 20, 25, 30, 40, 50, 60, 80, 100]


BAD = {
    "malformed TOML": ("algorithms = [", "malformed TOML"),
    "unknown key": (TINY + "colour = 1\n", "unknown key 'colour'"),
    "unknown params key": (TINY.replace("t_end = 30", "t_end = 30\nspeed = 3"), "unknown key 'speed'"),
    "axis as param": (TINY.replace("t_end = 30", "t_end = 30\nradius = 0.1"), "is an axis"),
    "unknown caut key": (TINY.replace("count = 2", "count = 2\nsteps = 3"), "unknown key 'steps'"),
    "empty axis": (TINY.replace("radius = [0.0, 0.05]", "radius = []"), "radius: the axis is empty"),
    "non-increasing": (TINY.replace("radius = [0.0, 0.05]", "radius = [0.05, 0.0]"), "strictly increasing"),
    "duplicate values": (TINY.replace("radius = [0.0, 0.05]", "radius = [0.05, 0.05]"), "strictly increasing"),
    "negative radius": (TINY.replace("radius = [0.0, 0.05]", "radius = [-0.1, 0.05]"), "radius: must be >= 0"),
    "negative sensing": (TINY.replace("[0.5, 1.0, 2]", "[-0.5, 1.0, 2]"), "sensing: must be >= 0"),
    "N < 2": (TINY.replace("n_agents = [5]", "n_agents = [1, 5]"), "n_agents: must be >= 2"),
    "float N": (TINY.replace("n_agents = [5]", "n_agents = [5.5]"), "n_agents: expected integers"),
    "negative seed": (TINY.replace("[0, 3]", "[-1, 3]"), "seeds: must be >= 0"),
    "caut out of range": (TINY.replace("count = 2", "count = 2\npotential = [0.5, 1.5]"), "outside potential's range"),
    "caut count mismatch": (TINY.replace("count = 2", "count = 2\npotential = [0.5]"), "1 values, but count is 2"),
    "bad linspace": (TINY.replace("[0.5, 1.0, 2]", "[0.5, 1.0]"), "linspace takes [start, stop, num]"),
    "logspace from 0": (TINY.replace("{linspace = [0.5, 1.0, 2]}", "{logspace = [0.0, 1.0, 2]}"), "positive"),
    "unknown algorithm": (TINY.replace('"none", "potential"', '"none", "magic"'), "unknown value 'magic'"),
    "window > t_end": (TINY.replace("window = 10", "window = 100"), "window"),
    "bad param type": (TINY.replace("t_end = 30", 't_end = "long"'), "t_end: expected a number"),
    "missing axis": (TINY.replace("seeds = {range = [0, 3]}", ""), "missing required key 'seeds'"),
    "select off axis": (TINY + "[[select]]\nradius = [0.07]\n", "not on the axis"),
    "select unknown key": (TINY + "[[select]]\nseeds = [0]\n", "unknown key 'seeds'"),
    "t_end overflows the steps": (TINY.replace("t_end = 30", "t_end = 1e12"), "t_end: .* over the limit of 2147483647 steps"),
    "N overflows indices": (TINY.replace("n_agents = [5]", "n_agents = [100000000]"), "n_agents: .* over the limit"),
    "huge seed range": (TINY.replace("[0, 3]", "[0, 100000000000]"), "seeds: range .* over the limit of 100,000"),
    "huge integer": (TINY.replace("[0, 3]", "[0, 99999999999999999999]"), "seeds: 99999999999999999999 is outside"),
    "huge float": (TINY.replace("radius = [0.0, 0.05]", "radius = [0.0, " + "9" * 400 + "]"), "radius: .* too large"),
    "huge linspace": (TINY.replace("[0.5, 1.0, 2]", "[0.5, 1.0, 1000000000]"), "linspace needs an integer num in"),
    "huge caut count": (TINY.replace("count = 2", "count = 10000000"), "cautiousness.count"),
    "too many cells": (TINY.replace("radius = [0.0, 0.05]", "radius = {linspace = [0, 1, 100000]}").replace(
        "[0.5, 1.0, 2]", "[0.5, 1.0, 100000]"), "cells, over the limit"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_grid_is_config_error_and_creates_nothing(case, tmp_path):
    text, message = BAD[case]
    p = tmp_path / "bad.toml"
    p.write_text(text)
    out = tmp_path / "out.zarr"
    with pytest.raises(ConfigError, match=message.replace("[", r"\[").replace("(", r"\(")):
        sweep.run_grid(str(p), str(out), progress=False)
    assert not out.exists()


def test_bad_options_and_paths(grid_file, tmp_path):
    afile = tmp_path / "a_file"
    afile.write_text("x")
    with pytest.raises(ConfigError, match="is not a folder"):
        sweep.run_grid(grid_file, str(afile / "sub" / "s.zarr"), progress=False)
    with pytest.raises(ConfigError, match="not a tiring sweep store"):
        sweep.run_grid(grid_file, str(afile), progress=False)
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    with pytest.raises(ConfigError, match="not a tiring sweep store"):
        sweep.run_grid(grid_file, str(foreign), overwrite=True, progress=False)
    assert os.listdir(foreign) == ["notes.txt"]
    import zarr

    zarr.open_group(str(tmp_path / "other.zarr"), mode="w", zarr_format=3)
    before = _tree(tmp_path / "other.zarr")
    with pytest.raises(ConfigError, match="zarr store that tiring did not make"):
        sweep.run_grid(grid_file, str(tmp_path / "other.zarr"), overwrite=True, progress=False)
    assert _tree(tmp_path / "other.zarr") == before
    with pytest.raises(ConfigError, match="not a tiring store"):
        S.open_results(str(tmp_path / "other.zarr"))
    with pytest.raises(ConfigError, match="not a tiring store"):
        status_mod.status(str(foreign))
    with pytest.raises(ConfigError, match="neither a preset"):
        sweep.run_grid("no-such-grid", str(tmp_path / "x.zarr"), progress=False)
    with pytest.raises(ConfigError, match="workers"):
        sweep.run_grid(grid_file, str(tmp_path / "x.zarr"), workers=0, progress=False)
    with pytest.raises(ConfigError, match="not both"):
        sweep.run_grid(grid_file, str(tmp_path / "x.zarr"), workers=2, scheduler="tcp://x:1", progress=False)
    with pytest.raises(ConfigError, match="precision"):
        sweep.run_grid(grid_file, str(tmp_path / "x.zarr"), precision="f16", progress=False)
    assert not (tmp_path / "x.zarr").exists()


# ---------------------------------------------------------------- the store

def test_open_results_dimensions_coordinates_attrs(reference, grid_file):
    import xarray as xr

    g = G.load(grid_file)
    ds = S.open_results(reference)
    assert tuple(ds["lam"].dims) == S.DIMS
    assert dict(ds.sizes) == dict(zip(S.DIMS, g.shape))
    assert ds["algorithm"].values.tolist() == ["none", "potential"]
    assert ds["radius"].values.tolist() == [0.0, 0.05]
    assert ds["sensing"].values.tolist() == [0.5, 1.0]
    assert ds["seed"].values.tolist() == [0, 1, 2]
    assert ds["caut_index"].values.tolist() == [0, 1]
    assert ds["cautiousness"].dims == ("algorithm", "caut_index")
    assert "cautiousness" in ds.coords and "dt" in ds.coords
    assert ds["cautiousness"].sel(algorithm="potential").values.tolist() == [0.0, 1.0]
    assert np.isnan(ds["cautiousness"].sel(algorithm="none").values).all()
    for m in METRICS:
        assert "units" in ds[m].attrs and "long_name" in ds[m].attrs
    assert ds["radius"].attrs["units"] == "length"
    assert ds["done"].dtype == bool and bool(ds["done"].all())
    a = ds.attrs
    assert a["fingerprint"] == g.fingerprint() and a["grid"]["name"] == "tiny"
    assert a["precision"] == "f64" and a["arch"] == "cpu" and a["tiring_version"]
    assert a["dt"]["potential"] == [0.015, 0.015]
    assert a["effective_delay"]["potential"] == pytest.approx([2.505, 2.505])
    lam = ds["lam"].load()
    assert np.isfinite(lam).all()
    # 'none' ignores c_r: the same values at every cautiousness index
    none = lam.sel(algorithm="none").values
    assert np.array_equal(none[..., 0, :], none[..., 1, :])
    # r = 0: no collisions possible, min_distance NaN by definition (and still done)
    assert np.isnan(ds["min_distance"].sel(radius=0.0).values).all()
    # plain xarray opens it too
    plain = xr.open_zarr(reference)
    assert tuple(plain["lam"].dims) == S.DIMS and "cautiousness" in plain.coords


def test_rerun_complete_store_computes_nothing(reference, grid_file):
    before = _values(reference)
    summary = sweep.run_grid(grid_file, reference, progress=False)
    assert summary["tasks_run"] == 0 and summary["complete"]
    _assert_same(before, _values(reference))


def test_status(reference):
    s = status_mod.status(reference)
    assert s["complete"] and s["simulations"] == s["simulations_done"] == 36
    assert s["algorithms"]["potential"] == {**s["algorithms"]["potential"], "cells": 4, "cells_done": 4,
                                            "simulations": 24}
    assert s["rate_wall"] > 0 and s["compute_seconds"] > 0
    text = status_mod.status_text(reference)
    assert "potential" in text and "100.0%" in text and "simulations/s" in text


def test_fingerprint_mismatch_refused_then_overwrite(grid_file, tmp_path):
    out = str(tmp_path / "s.zarr")
    g = G.loads(TINY.replace('["none", "potential"]', '["none"]'))
    sweep.run_grid(g, out, progress=False)
    before = _tree(out)
    with pytest.raises(ConfigError, match="holds another grid"):
        sweep.run_grid(grid_file, out, progress=False)
    with pytest.raises(ConfigError, match="precision"):
        sweep.run_grid(g, out, precision="f32", progress=False)
    assert _tree(out) == before
    s = sweep.run_grid(grid_file, out, overwrite=True, progress=False)
    assert s["complete"] and S.read_attrs(out)["fingerprint"] == G.load(grid_file).fingerprint()


# ---------------------------------------------------------------- kill -9 and resume

@pytest.mark.parametrize("where", ["written:2", "done:3"])
def test_kill9_then_resume_equals_uninterrupted(where, grid_file, reference, tmp_path):
    out = str(tmp_path / "k.zarr")
    crash = f"import crashing; crashing.install({where!r}); "
    rc, _, err = _run_sub(f"import sys; sys.path.insert(0, {TESTS!r}); " + crash + _sweep_script(grid_file, out))
    assert rc == -signal.SIGKILL, err
    ds = S.open_results(out)
    n_done = int(ds["done"].sum())
    # 'written:2' dies after writing task 2's results, before marking them: 1 task (2 cells) done;
    # 'done:3' right after marking task 3: 2 + 2 + 1 cells
    assert n_done == {"written:2": 2, "done:3": 5}[where]
    not_done = ~ds["done"].values
    if where == "done:3":  # cells not yet written are NaN
        assert np.isnan(ds["lam"].values[not_done]).all()
    fin_before = ds["finished_at"].values.copy()
    summary = sweep.run_grid(grid_file, out, progress=False)
    assert summary["complete"]
    assert summary["tasks_run"] == 6 - {"written:2": 1, "done:3": 3}[where]
    _assert_same(_values(reference), _values(out))
    fin_after = S.open_results(out)["finished_at"].values
    done_before = ~not_done
    assert np.array_equal(fin_before[done_before], fin_after[done_before])  # never recomputed


def test_external_kill_at_any_moment_then_resume(grid_file, reference, tmp_path):
    out = str(tmp_path / "x.zarr")
    proc = subprocess.Popen([sys.executable, "-c", _sweep_script(grid_file, out)], env=ENV,
                            start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 90
    try:
        while time.time() < deadline and proc.poll() is None:
            attrs = S.read_attrs(out) if os.path.isdir(out) else None
            if attrs is not None:
                import zarr

                try:
                    if np.asarray(zarr.open_group(out, mode="r")["done"][...]).any():
                        break
                except Exception:
                    pass
            time.sleep(0.01)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    assert os.path.isdir(out)
    sweep.run_grid(grid_file, out, progress=False)
    _assert_same(_values(reference), _values(out))


@pytest.mark.parametrize("target, threads, launches", [
    (1, 1, [2, 2, 1, 1, 1, 1]), (12, 1, [4, 2, 2]), (10**6, 1, [4, 4]),
    # 2 threads: a task of 6 swarms is blocks of 4 (4 + 2) and leaves a thread idle a quarter of
    # the launch (runtime.idle_share), 12 swarms too, 18 a tenth: potential's four go together
    (1, 2, [4, 4]), (12, 2, [4, 4])])
def test_launches_gather_tasks_and_change_nothing(target, threads, launches, grid_file, reference,
                                                  tmp_path, monkeypatch):
    """In-process launches gather consecutive tasks of one algorithm and N up to the swarms the
    threads need (here forced), and on until their swarm blocks share out evenly over the
    threads; the store equals the task-at-a-time reference exactly."""
    cells = []
    real = sweep.task_steps
    monkeypatch.setattr(sweep, "launch_swarms", lambda: target)
    monkeypatch.setattr(sweep, "launch_threads", lambda: threads)
    monkeypatch.setattr(sweep, "task_steps",
                        lambda payload, progress=None: cells.append(len(payload["cells"]))
                        or real(payload, progress))
    out = str(tmp_path / "g.zarr")
    summary = sweep.run_grid(grid_file, out, progress=False)
    assert cells == launches  # cells per launch: 'none' tasks hold 2 cells, potential's 1
    assert summary["complete"] and summary["tasks_run"] == 6
    _assert_same(_values(reference), _values(out))


HELD = textwrap.dedent("""\
    name = "held"
    description = "cbc tasks whose swarms hold at every step"
    algorithms = ["cbc"]
    n_agents = [4, 6]
    radius = [0.05]
    sensing = [1.0]
    seeds = {range = [0, 2]}
    task_swarms = 4

    [cautiousness]
    count = 2

    [params]
    t_end = 8
    window = 4
    """)


def test_waiting_launches_let_the_next_run_beside_them(tmp_path, monkeypatch, capsys):
    """In-process, a launch that waits for its OSQP answers (every QP sent to the child
    processes, so every swarm holds at every step) lets the next group start and run beside it,
    and the store equals the one launch at a time run bit for bit; every task's seconds are its
    own (they add up to no more than the sweep's), and the progress lines never go back."""
    import re

    from tiring import cbc_stage

    monkeypatch.setattr(cbc_stage, "CHECK_TOLERANCE", {"f64": -1.0, "f32": -1.0})
    monkeypatch.setattr(cbc_stage, "OSQP_IN_CHILD", True)
    grid_file = tmp_path / "held.toml"
    grid_file.write_text(HELD)
    together = []
    step = sweep._Live.step

    def counted(self):
        together.append(len(self.w.live))
        step(self)

    monkeypatch.setattr(sweep._Live, "step", counted)
    stores = {}
    for live in (1, sweep.LIVE_LAUNCHES):
        monkeypatch.setattr(sweep, "LIVE_LAUNCHES", live)
        together.clear()
        stores[live] = str(tmp_path / f"live{live}.zarr")
        capsys.readouterr()
        summary = sweep.run_grid(str(grid_file), stores[live], progress=True)
        assert summary["complete"] and summary["tasks_run"] == 2
        shown = [int(n.replace(",", "")) for n in
                 re.findall(r": ([0-9,]+)/8 sims", capsys.readouterr().err)]
        assert len(shown) >= 2 and shown == sorted(shown) and shown[-1] == 8, shown
        assert max(together) == min(live, 2)  # two tasks
        seconds = S.open_results(stores[live]).load()["task_seconds"].values
        assert np.nansum(seconds) <= summary["seconds"]
    _assert_same(_values(stores[1]), _values(stores[sweep.LIVE_LAUNCHES]))


# ---------------------------------------------------------------- Dask

def test_dask_two_workers_equals_in_process(grid_file, reference, tmp_path):
    """A 2-worker LocalCluster on loopback gives the same store (run in a subprocess with a
    deadline, so a stuck cluster fails the test instead of hanging the suite)."""
    pytest.importorskip("distributed")
    out = str(tmp_path / "d.zarr")
    rc, _, err = _run_sub(_sweep_script(grid_file, out, workers=2), timeout=180)
    assert rc == 0, err[-2000:]
    _assert_same(_values(reference), _values(out))
    sessions = S.read_attrs(out)["sessions"]
    assert sessions[-1]["executor"] == "dask LocalCluster x2"


# ---------------------------------------------------------------- CLI

def _cli(argv, capsys):
    from tiring.cli import main

    with pytest.raises(SystemExit) as e:
        main(argv)
        raise SystemExit(0)
    cap = capsys.readouterr()
    return e.value.code, cap.out, cap.err


def test_cli_exit_codes(grid_file, reference, tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(TINY + "colour = 1\n")
    code, _, err = _cli(["run", "--grid", str(bad), "--out", str(tmp_path / "o.zarr")], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "colour" in err
    assert not (tmp_path / "o.zarr").exists()
    other = tmp_path / "other.toml"
    other.write_text(TINY.replace("t_end = 30", "t_end = 40"))
    code, _, err = _cli(["run", "--grid", str(other), "--out", reference], capsys)
    assert code == 2 and "another grid" in err and len(err.strip().splitlines()) == 1
    code, out, _ = _cli(["status", reference], capsys)
    assert code == 0 and "complete" in out
    code, _, err = _cli(["status", str(tmp_path)], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1
    code, _, err = _cli(["run", "--grid", grid_file, "--out", reference], capsys)
    assert code == 0  # complete already: nothing to do


def test_progress_lines_in_a_log(grid_file, tmp_path):
    """stderr not a terminal (a log, SLURM, nohup): a plain line at each task's end, with
    done/total, rate and ETA, and more every TIRING_PROGRESS_SECONDS."""
    import re

    out = str(tmp_path / "p.zarr")
    code = f"from tiring.cli import main; main(['run', '--grid', {grid_file!r}, '--out', {out!r}])"
    rc, _, err = _run_sub(code, env={**ENV, "TIRING_PROGRESS_SECONDS": "0.5"})
    assert rc == 0, err[-2000:]
    pat = re.compile(r"^tiring: tiny: \w+ N=5: (\d+)/36 sims \(\d+\.\d%\), (--|[\d.,]+) sims/s, ETA (\S+)$")
    found = [pat.match(l) for l in err.splitlines()]
    done = [int(m.group(1)) for m in found if m]
    assert len(done) >= 6, err  # 6 tasks
    assert done == sorted(done) and done[-1] == 36
    for v in (6, 12, 18, 24, 30):  # each task's end has its line (tasks of 6 simulations)
        assert v in done, (v, done)


def test_task_batch_memory_checked(tmp_path, monkeypatch):
    from tiring.params import Params, swarm_bytes

    one = swarm_bytes(Params(n_agents=5, t_end=30, window=10))
    monkeypatch.setenv("TIRING_MAX_MEMORY_MB", str(3.5 * one / 2**20))  # 3 swarms fit, 6 do not
    with pytest.raises(ConfigError, match="task_swarms: 6 swarms of 5 agents .* lower task_swarms"):
        sweep.run_grid(G.loads(TINY), str(tmp_path / "m.zarr"), progress=False)
    assert not (tmp_path / "m.zarr").exists()
    # one c_r value and 3 swarms a task: every task is 3 swarms, which fit
    g = G.loads(TINY.replace("task_swarms = 6", "task_swarms = 3").replace("count = 2", "count = 1"))
    assert max(t.simulations for t in g.tasks()) == 3


def test_quick_paper_cells_go_two_to_a_launch_on_two_threads():
    """quick-paper's tasks are cells of 240 swarms, 15 blocks of 16: on 2 threads the N = 20
    cells go two to a launch (30 blocks, none idle), while a lone cell of its algorithm and N
    (Figure 7's N = 5, 10, 40) runs alone; on 1 thread every task is a launch of its own."""

    class Claimer:
        def __init__(self, g):
            self.g = g

        def claim(self, t):
            return t

    g = G.load("quick-paper")
    order = sweep._heaviest_first(g, g.tasks())
    for threads in (1, 2):
        groups = list(sweep._launch_groups(Claimer(g), order, 8 * threads, threads))
        assert [t for grp in groups for t in grp] == order
        for grp in groups:
            n_agents = int(g.n_agents[grp[0].m])
            want = 2 if threads == 2 and n_agents == 20 else 1
            assert len(grp) == want, (grp[0].algorithm, n_agents)
            assert sum(t.simulations for t in grp) == 240 * want
