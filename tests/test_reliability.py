"""Nothing lost: damaged chunks, several writers on one store, stores made by earlier versions.

The grid is tests/data/tiny.toml (36 simulations of t_end = 30 s in 6 tasks, a few seconds).
tests/data/tiny-20f709a.zarr is that grid's store as tiring 20f709a left it when killed after
marking its third task done (5 of 8 cells done): the format of the long sweeps now running.
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from tiring import ConfigError, claims as K, store as S, sweep
from tiring import status as status_mod
from tiring.errors import DamagedStoreError
from tiring.result import METRICS

HERE = os.path.dirname(__file__)
GRID = os.path.join(HERE, "data", "tiny.toml")
OLD_STORE = os.path.join(HERE, "data", "tiny-20f709a.zarr")
QUICK = os.path.join(HERE, "..", "results", "quick.zarr")  # made before stores had checksums
ENV = {**os.environ, "ENABLE_TAICHI_HEADER_PRINT": "0"}
CRASHING = os.path.join(os.path.dirname(os.path.abspath(__file__)), "crashing.py")


def _values(path):
    ds = S.open_results(path).load()
    return {m: ds[m].values for m in METRICS}, ds["done"].values


def _assert_same(a, b):
    assert np.array_equal(a[1], b[1])
    for m in METRICS:
        assert np.array_equal(a[0][m], b[0][m], equal_nan=True), m


def _assert_resumed(reference, out, old=OLD_STORE):
    """``out``, a copy of the store ``old`` resumed to completion: the cells ``old`` had done keep
    its values bit for bit (nothing lost, nothing computed again), the cells the resume computed
    are the reference's bit for bit (this machine), and ``old``'s cells, computed by 20f709a on
    another machine, agree with this machine's to the last bits: the kernels' code differs by
    instruction set (README "Reproducibility"; on an AVX-512 AMD EPYC one fatness value of 30
    differs by 1.1e-16 from the AVX2 machine's)."""
    ref, got, before = _values(reference), _values(out), _values(old)
    assert got[1].all() and np.array_equal(ref[1], got[1])
    kept = before[1]
    assert kept.any() and not kept.all()
    for m in METRICS:
        r, g, b = ref[0][m], got[0][m], before[0][m]
        assert np.array_equal(g[kept], b[kept], equal_nan=True), m
        assert np.array_equal(g[~kept], r[~kept], equal_nan=True), m
        np.testing.assert_allclose(b[kept], r[kept], rtol=1e-12, atol=1e-15, err_msg=m)


@pytest.fixture(scope="module")
def reference(tiny_reference):
    """GRID swept once, uninterrupted (tests/conftest.py: shared by the session)."""
    return tiny_reference


def _copy(src, tmp_path, name="s.zarr"):
    dst = str(tmp_path / name)
    shutil.copytree(src, dst)
    return dst


def _damage(path, array, chunk):
    """Overwrite one chunk file with 7 bytes, as in the report."""
    f = os.path.join(path, array, "c", *map(str, chunk))
    assert os.path.isfile(f), f
    with open(f, "wb") as fh:
        fh.write(b"garbage")


# ---------------------------------------------------------------- damaged chunks

def test_damaged_chunk_named_by_status_open_results_and_repaired(reference, tmp_path):
    out = _copy(reference, tmp_path)
    _damage(out, "lam", (1, 0, 1, 0, 0, 0))  # potential, r = 0.05, l_r = 0.5
    _damage(out, "speed", (0, 0, 0, 1, 0, 0))  # none, r = 0, l_r = 1
    s = status_mod.status(out)
    assert not s["complete"] and s["cells_done"] == 6 and s["damaged_cells"] == 2
    text = status_mod.status_text(out)
    assert "DAMAGED" in text
    assert "cell (algorithm='potential', n_agents=5, radius=0.05, sensing=0.5): damaged 'lam'" in text
    assert "cell (algorithm='none', n_agents=5, radius=0, sensing=1): damaged 'speed'" in text
    assert status_mod.status(out, verify=False)["complete"]  # without reading the chunks it cannot tell
    ds = S.open_results(out)
    ds["fatness"].load()  # undamaged arrays read fine
    with pytest.raises(DamagedStoreError, match=r"array 'lam' is damaged at cell \(algorithm='potential', "
                                                r"n_agents=5, radius=0.05, sensing=0.5\) \(checksum mismatch\)"):
        ds["lam"].values
    with pytest.raises(ConfigError, match="is damaged at cell"):  # the whole load: one line
        S.open_results(out).load()
    fin = S.open_results(out)["finished_at"].values
    summary = sweep.run_grid(GRID, out, progress=False)
    # exactly the damaged cells: one 'none' cell and one potential cell, one task each
    assert summary["simulations_run"] == 3 + 6 and summary["tasks_run"] == 2
    _assert_same(_values(reference), _values(out))
    after = S.open_results(out)["finished_at"].values
    assert (after != fin).sum() == 2  # the other cells were not touched
    assert status_mod.status(out)["damaged"] == [] and status_mod.status(out)["complete"]


def test_damaged_done_and_timing_chunks(reference, tmp_path):
    out = _copy(reference, tmp_path)
    _damage(out, "done", (1, 0, 0, 0))  # potential's completion flags
    _damage(out, "task_seconds", (0, 0, 0, 0))  # none's timings
    s = status_mod.status(out)
    assert any("'done' is damaged for algorithm 'potential'" in line for line in s["damaged"])
    assert s["algorithms"]["potential"]["cells_done"] == 0
    summary = sweep.run_grid(GRID, out, progress=False)
    assert summary["tasks_run"] == 0  # done rebuilt from finished_at: nothing was lost
    _assert_same(_values(reference), _values(out))
    s = status_mod.status(out)
    assert s["complete"] and not s["damaged"]
    assert np.isnan(S.open_results(out)["task_seconds"].sel(algorithm="none").values).all()


def test_damaged_coordinate_is_named_and_rewritten(reference, tmp_path):
    out = _copy(reference, tmp_path)
    _damage(out, "radius", (0,))
    with pytest.raises(DamagedStoreError, match="array 'radius' is damaged"):
        S.open_results(out)
    assert any("'radius' is damaged" in line for line in status_mod.status(out)["damaged"])
    assert sweep.run_grid(GRID, out, progress=False)["tasks_run"] == 0
    _assert_same(_values(reference), _values(out))


def test_cli_status_and_plot_on_damaged_store_one_line(reference, tmp_path):
    out = _copy(reference, tmp_path)
    _damage(out, "lam", (1, 0, 0, 0, 0, 0))
    proc = subprocess.run([sys.executable, "-m", "tiring.cli", "status", out], capture_output=True,
                          text=True, env=ENV, timeout=120)
    assert proc.returncode == 0 and "damaged 'lam'" in proc.stdout, proc.stderr
    proc = subprocess.run([sys.executable, "-m", "tiring.cli", "plot", out, "--figure", "cloud",
                           "--out", str(tmp_path / "c.png")], capture_output=True, text=True, env=ENV,
                          timeout=120)
    lines = [l for l in proc.stderr.splitlines() if l.strip()]
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert "array 'lam' is damaged at cell (algorithm='potential'" in lines[0]


# ---------------------------------------------------------------- several writers

def _writer(out, env=None, crash=None):
    """A ``tiring run --grid`` process; ``crash``: a tests/crashing.py spec it dies at."""
    head = [sys.executable, CRASHING, crash] if crash else [sys.executable, "-m", "tiring.cli"]
    return subprocess.Popen(head + ["run", "--grid", GRID, "--out", out],
                            env=env or ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def _wait(procs, timeout=180):
    outs = []
    for p in procs:
        try:
            outs.append(p.communicate(timeout=timeout))
        except subprocess.TimeoutExpired:
            for q in procs:
                if q.poll() is None:
                    os.killpg(q.pid, signal.SIGKILL)
            pytest.fail("a writer hung")
    return outs


@pytest.mark.parametrize("existing", [False, True])
def test_two_writers_one_store(existing, reference, tmp_path):
    """Two `tiring run` on one store 0.3 s apart: both exit 0, one complete store equal to a
    single writer's, every task computed once, both sessions recorded."""
    out = str(tmp_path / "two.zarr")
    if existing:  # a store with 5 of 8 cells done (made by 20f709a)
        out = _copy(OLD_STORE, tmp_path, "two.zarr")
    first = _writer(out)
    time.sleep(0.3)
    second = _writer(out)
    (o1, e1), (o2, e2) = _wait([first, second])
    assert first.returncode == 0, e1
    assert second.returncode == 0, e2
    assert "Traceback" not in e1 + e2
    if existing:
        _assert_resumed(reference, out)
    else:
        _assert_same(_values(reference), _values(out))
    sessions = S.read_attrs(out)["sessions"]
    mine = sessions[-2:]
    assert len({s["pid"] for s in mine}) == 2 and all("finished" in s for s in mine)
    expected = 3 if existing else 6  # tasks left
    assert sum(s["tasks_run"] for s in mine) == expected
    assert not os.listdir(os.path.join(out, K.CLAIMS_DIR)) if os.path.isdir(
        os.path.join(out, K.CLAIMS_DIR)) else True
    assert not os.path.exists(os.path.join(out, K.LOCK_FILE))


def test_killed_writer_claim_is_taken_over(reference, tmp_path):
    out = str(tmp_path / "k.zarr")
    proc = _writer(out, crash="written:2")
    _wait([proc])
    assert proc.returncode == -signal.SIGKILL
    claim = os.path.join(out, K.CLAIMS_DIR, "task-1.json")
    assert os.path.isfile(claim)  # the dead writer's claim on its second task
    t0 = time.time()
    summary = sweep.run_grid(GRID, out, progress=False)
    assert time.time() - t0 < 60 and summary["complete"] and summary["tasks_run"] == 5
    _assert_same(_values(reference), _values(out))


def test_claim_of_another_host_waits_for_its_ttl(reference, tmp_path, monkeypatch):
    out = _copy(OLD_STORE, tmp_path)
    folder = os.path.join(out, K.CLAIMS_DIR)
    os.makedirs(folder)
    claimed = time.time()
    with open(os.path.join(folder, "task-3.json"), "w") as f:  # a live-looking writer elsewhere
        json.dump({"pid": 1, "host": "elsewhere", "time": claimed, "token": "x"}, f)
    monkeypatch.setenv("TIRING_CLAIM_TTL", "1.5")
    assert "writing now: elsewhere pid 1 (1 tasks claimed)" in status_mod.status_text(out)
    summary = sweep.run_grid(GRID, out, progress=False)
    assert time.time() - claimed >= 1.4  # waited until the claim went stale, then took it over
    assert summary["complete"] and summary["tasks_run"] == 3
    _assert_resumed(reference, out)


def test_claims_and_lock_unit(tmp_path):
    c1 = K.Claims(str(tmp_path), "s1", ttl=60)
    c2 = K.Claims(str(tmp_path), "s2", ttl=60)
    try:
        assert c1.try_claim(7) and not c2.try_claim(7) and not c1.try_claim(7)
        assert c2.holder(7)["session"] == "s1"
        c1.release(7)
        assert c2.try_claim(7) and c2.holder(7)["session"] == "s2"
        # a claim whose process is gone (same host) is taken over at once
        path = os.path.join(str(tmp_path), K.CLAIMS_DIR, "task-8.json")
        dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                              capture_output=True, text=True).stdout.strip()
        with open(path, "w") as f:
            json.dump({"pid": int(dead), "host": K.HOST, "token": "old"}, f)
        assert c1.try_claim(8)
        assert sorted((w["session"], w["tasks"]) for w in K.active_writers(str(tmp_path))) == [
            ("s1", 1), ("s2", 1)]
    finally:
        c1.close()
        c2.close()
    assert not os.path.exists(os.path.join(str(tmp_path), K.CLAIMS_DIR))
    assert K.active_writers(str(tmp_path)) == []
    lock = K.StoreLock(str(tmp_path))
    with open(lock.path, "w") as f:  # left by a writer killed inside the lock
        json.dump({"pid": int(dead), "host": K.HOST, "token": "old"}, f)
    with lock:
        with lock:  # re-entrant
            assert os.path.isfile(lock.path)
    assert not os.path.exists(lock.path)


# ---------------------------------------------------------------- earlier stores

def test_store_of_20f709a_status_open_plot_resume(reference, tmp_path):
    out = _copy(OLD_STORE, tmp_path)
    s = status_mod.status(out)
    assert s["cells_done"] == 5 and not s["damaged"] and not s["complete"]
    ds = S.open_results(out).load()
    assert int(ds["done"].sum()) == 5 and np.isfinite(ds["lam"].values[ds["done"].values]).all()
    from tiring import plots

    written = plots.plot(out, "cloud", str(tmp_path / "cloud.png"))
    assert written and os.path.getsize(written[0]) > 1000
    summary = sweep.run_grid(GRID, out, progress=False)
    assert summary["tasks_run"] == 3 and summary["complete"]
    _assert_resumed(reference, out)
    assert len(S.read_attrs(out)["sessions"]) == 2  # the old session kept, this one added


@pytest.mark.skipif(not os.path.isdir(QUICK), reason="results/quick.zarr not in this checkout")
def test_store_without_checksums_readable_and_damage_found(tmp_path):
    s = status_mod.status(QUICK)
    assert s["complete"] and not s["damaged"] and not s["checksums"]
    assert "no checksums" in status_mod.status_text(QUICK)
    ds = S.open_results(QUICK)
    assert np.isfinite(ds["lam"].load().values).any()
    out = _copy(QUICK, tmp_path)
    first = sorted(os.path.relpath(os.path.join(d, f), os.path.join(out, "lam", "c"))
                   for d, _, fs in os.walk(os.path.join(out, "lam", "c")) for f in fs)[0]
    _damage(out, "lam", first.split(os.sep))  # zstd cannot decode 7 bytes
    s = status_mod.status(out)
    assert s["damaged_cells"] == 1 and "damaged 'lam'" in s["damaged"][0]
    with pytest.raises(DamagedStoreError, match="'lam' is damaged at cell"):
        S.open_results(out)["lam"].values


def test_store_creation_race(tmp_path):
    """The writer that renames its new store into place second finds the first one's there:
    the same grid's store is resumed ("exists"), another grid's is refused."""
    from tiring import grid as G

    g = G.load(GRID)
    out = str(tmp_path / "race.zarr")
    assert S.choose_action(out, g)["action"] == "create"  # both writers decided this ...
    assert S.create(out, g, arch="cpu", precision="f64") == "created"  # ... one won
    before = S.read_attrs(out)["created"]
    assert S.create(out, g, arch="cpu", precision="f64") == "exists"  # the other resumes it
    assert S.read_attrs(out)["created"] == before
    other = G.loads(open(GRID).read().replace("t_end = 30", "t_end = 31"))
    with pytest.raises(ConfigError, match="appeared while this store was being made"):
        S.create(out, other, arch="cpu", precision="f64")
    assert [n for n in os.listdir(tmp_path) if n.startswith(".")] == []  # no temporary left


def test_replay_names_a_damaged_chunk(tmp_path):
    """The tuner's replay reads its sweep store through store.open_results (the one opener, which
    verifies): a damaged lam chunk is named with its cell."""
    from test_tune import _synthetic_store
    from tiring.tuning import heldout

    gpath, path, _ = _synthetic_store(tmp_path)
    _damage(str(path), "lam", (1, 0, 2, 1, 0, 0))  # orca, r = 0.2, l_r = 1
    with pytest.raises(DamagedStoreError, match=r"array 'lam' is damaged at cell \(algorithm='orca'"):
        heldout.replay(str(gpath), str(path), splits=1)
