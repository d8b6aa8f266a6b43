"""No done cell without its values: a done cell whose chunk file is gone (zarr reads it back as
the fill value, NaN) or whose values are all NaN, and a done mark without its finished_at, are
damage: `tiring status` names them and does not say "complete", and a rerun recomputes exactly
those cells, giving the values of an uninterrupted run.
"""
from __future__ import annotations

import contextlib
import io
import os
import shutil

import numpy as np
import pytest
import zarr

from tiring import store as S, sweep
from tiring.result import METRICS

HERE = os.path.dirname(__file__)
GRID = os.path.join(HERE, "data", "tiny.toml")


@pytest.fixture(scope="module")
def reference(tiny_reference):
    """GRID swept once, uninterrupted (tests/conftest.py: shared by the session)."""
    return tiny_reference


def _copy(src, tmp_path):
    dst = str(tmp_path / "s.zarr")
    shutil.copytree(src, dst)
    return dst


def _values(path):
    ds = S.open_results(path).load()
    return {m: ds[m].values for m in METRICS}, ds["done"].values


def _status(*args):
    """`tiring status ARGS` through tiring.cli.main in this process (zarr and the package are
    imported already; a new process paid about 2 CPU-s a call); main returns where the command's
    exit code is 0 and raises SystemExit otherwise. What it printed on stdout."""
    from tiring.cli import main

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        main(["status", *args])
    return out.getvalue()


def _rerun_equals_reference(path, reference, cells):
    summary = sweep.run_grid(GRID, path, progress=False)
    assert summary["complete"]
    assert summary["simulations_run"] == cells * 6  # 2 c_r x 3 seeds per potential cell
    a, b = _values(path), _values(reference)
    assert np.array_equal(a[1], b[1])
    for m in METRICS:
        assert np.array_equal(a[0][m], b[0][m], equal_nan=True), m


def test_deleted_chunk_is_damage(reference, tmp_path):
    out = _copy(reference, tmp_path)
    chunk = os.path.join(out, "lam", "c", "1", "0", "1", "0", "0", "0")  # potential r=0.05 l_r=0.5
    assert os.path.isfile(chunk)
    os.remove(chunk)
    text = _status(out)
    assert "complete" not in text.splitlines()[-1]
    assert "every chunk read back intact" not in text
    assert "algorithm='potential', n_agents=5, radius=0.05, sensing=0.5" in text
    assert "'lam'" in text and "missing or all NaN" in text
    _rerun_equals_reference(out, reference, 1)


def test_all_nan_values_are_damage(reference, tmp_path):
    out = _copy(reference, tmp_path)
    g = zarr.open_group(out, mode="r+")
    g["fatness"][1, 0, 0, 1] = np.full(g["fatness"].shape[4:], np.nan)  # zarr deletes the chunk
    text = _status(out)
    assert "'fatness'" in text and "radius=0, sensing=1" in text
    _rerun_equals_reference(out, reference, 1)


def test_done_without_finished_at_is_damage(reference, tmp_path):
    out = _copy(reference, tmp_path)
    g = zarr.open_group(out, mode="r+")
    fin = np.asarray(g["finished_at"][1])
    fin[0, 1, 1] = np.nan  # marked done by hand: done True, no finished_at
    g["finished_at"][1] = fin
    for verify in ("--verify", "--no-verify"):
        text = _status(out, verify)
        assert "marked done without finished_at" in text, (verify, text)
        assert text.splitlines()[-1] != "complete"
    _rerun_equals_reference(out, reference, 1)


def test_r0_min_distance_all_nan_is_not_damage(reference):
    # min_distance is NaN at r = 0 (nothing collides): its chunks are legitimately absent
    assert not os.path.exists(os.path.join(reference, "min_distance", "c", "1", "0", "0", "0", "0", "0"))
    text = _status(reference)
    assert "every chunk read back intact" in text and text.splitlines()[-1] == "complete"
