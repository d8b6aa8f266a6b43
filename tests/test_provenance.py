"""Provenance: every task of a sweep records what computed it (host, CPU model, tiring version
and commit, Taichi version, backend, precision), and `tiring status` says when a store mixes
machines or versions."""
from __future__ import annotations

import os
import platform
import socket
from importlib import metadata

import zarr

from tiring import grid as G, sweep
from tiring import status as status_mod

HERE = os.path.dirname(__file__)
GRID = os.path.join(HERE, "data", "tiny.toml")


def test_tasks_record_provenance_and_status_names_mixtures(tmp_path):
    out = str(tmp_path / "s.zarr")
    assert sweep.run_grid(GRID, out, progress=False)["complete"]
    g = zarr.open_group(out, mode="r+")
    (record,) = g.attrs["provenance"]
    assert record["host"] == socket.gethostname()
    assert record["cpu"] and (record["cpu"] != platform.machine() or not os.path.exists("/proc/cpuinfo"))
    assert record["taichi_version"] == metadata.version("taichi")
    assert record["arch"] == "x64" and record["precision"] == "f64"
    assert sorted(record["tasks"]) == [t.index for t in G.load(GRID).tasks()]
    text = status_mod.status_text(out)
    assert "computed by: " in text and "MIXED" not in text
    # a task computed elsewhere, with another commit
    other = {**record, "host": "node7", "cpu": "Intel(R) Xeon(R) Platinum 8480+",
             "tiring_commit": "0123456789ab", "tasks": [0]}
    g.attrs["provenance"] = [{**record, "tasks": record["tasks"][1:]}, other]
    text = status_mod.status_text(out)
    assert "MIXED machines" in text and "MIXED versions" in text and "node7" in text
    assert "MIXED backends" not in text
