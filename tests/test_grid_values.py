"""The same grid on every machine: every preset's values bit for bit against the golden file
tests/data/preset_values.json (made by tests/data/preset_values.py, which computes them without
tiring's axis code), the committed stores' fingerprints against their presets', and a store
made by the earlier scheme (values a few ulps off) accepted, upgraded and resumed, while a
larger difference is refused naming the field, the index and both values.
"""
from __future__ import annotations

import copy
import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from tiring import ConfigError, grid as G, store as S, sweep

HERE = os.path.dirname(__file__)
ROOT = os.path.dirname(HERE)
GOLDEN = os.path.join(HERE, "data", "preset_values.json")
TINY = os.path.join(HERE, "data", "tiny.toml")
OLD_STORE = os.path.join(HERE, "data", "tiny-20f709a.zarr")
# the committed stores and the grid each was swept with
COMMITTED = {"results/quick.zarr": "quick", "results/quick-tune.zarr": "quick",
             "results/paper-lite.zarr": "paper-lite", "results/tuner-ref.zarr": "tuner-ref",
             "tests/data/tiny-20f709a.zarr": TINY}
# what results/quick.zarr held before its fingerprint was upgraded: the orca values an AVX-512
# machine's numpy pow gave (the table), one ulp from the correctly rounded ones
EARLIER_ORCA = {4: 0.22275429519995574, 16: 2.4620924014946253}


def _golden():
    with open(GOLDEN, encoding="utf-8") as f:
        return json.load(f)


def _bits(values) -> list[str]:
    return [float(v).hex() for v in values]


def test_golden_file_names_every_preset():
    assert sorted(_golden()) == G.presets()


@pytest.mark.parametrize("name", G.presets())
def test_preset_values_bit_for_bit(name):
    want = _golden()[name]
    g = G.load(name)
    assert list(g.algorithms) == want["algorithms"]
    assert g.n_agents.tolist() == want["n_agents"] and g.seeds.tolist() == want["seeds"]
    assert _bits(g.radius) == _bits(map(float, want["radius"]))
    assert _bits(g.sensing) == _bits(map(float, want["sensing"]))
    for a, alg in enumerate(g.algorithms):
        if alg != "none":
            assert _bits(g.cautiousness[a]) == _bits(map(float, want["cautiousness"][alg])), alg
    # and exactly the decimal strings: repr round-trips
    assert [repr(float(v)) for v in g.radius] == want["radius"]


def test_logspace_is_the_correctly_rounded_power():
    # independent of both the golden file and tiring: each interior value is the double
    # nearest to 10 ** e (e = the linspace exponent), checked with 60-digit decimal arithmetic
    from decimal import Decimal, localcontext

    v = G.geomspace(0.1, 10.0, 24)
    exps = np.linspace(-1.0, 1.0, 24)
    with localcontext() as ctx:
        ctx.prec = 60
        for x, e in zip(v[1:-1], exps[1:-1]):
            exact = Decimal(10) ** Decimal(float(e))
            below, above = np.nextafter(x, 0.0), np.nextafter(x, np.inf)
            err = abs(Decimal(float(x)) - exact)
            assert err <= abs(Decimal(float(below)) - exact) and err <= abs(Decimal(float(above)) - exact)
    assert v[0] == 0.1 and v[-1] == 10.0
    assert v[4] == 0.22275429519995577 and v[16] == 2.4620924014946257  # the two values


@pytest.mark.parametrize("path,grid", sorted(COMMITTED.items()))
def test_committed_store_fingerprints_are_the_presets(path, grid):
    attrs = S.read_attrs(os.path.join(ROOT, path))
    assert attrs["fingerprint"] == G.load(grid).fingerprint(), path


def test_earlier_scheme_attributes_are_accepted_within_ulps():
    """The attributes results/quick.zarr had before its upgrade: accepted, one ulp apart."""
    attrs = S.read_attrs(os.path.join(ROOT, "results", "quick.zarr"))
    g = G.load("quick")
    spec = copy.deepcopy(attrs["grid"])
    for i, v in EARLIER_ORCA.items():
        spec["cautiousness"]["orca"][i] = v
    earlier = G.parse(spec)
    assert earlier.fingerprint() != g.fingerprint()
    up = S.same_grid("q", {**attrs, "grid": spec, "fingerprint": earlier.fingerprint()}, g,
                     field="replay", advice="")
    assert up == {"from_fingerprint": earlier.fingerprint(), "to_fingerprint": g.fingerprint(),
                  "max_ulps": 1}


def _earlier_copy(tmp_path, ulps: int):
    """A copy of the tiny store as if an earlier scheme had made radius[1] ``ulps`` ulps larger."""
    out = str(tmp_path / f"old{ulps}.zarr")
    shutil.copytree(OLD_STORE, out)
    meta = os.path.join(out, "zarr.json")
    with open(meta, encoding="utf-8") as f:
        doc = json.load(f)
    spec = doc["attributes"]["grid"]
    r = spec["radius"][1]
    for _ in range(ulps):
        r = float(np.nextafter(r, np.inf))
    spec["radius"][1] = r
    doc["attributes"]["fingerprint"] = G.parse(spec).fingerprint()
    with open(meta, "w", encoding="utf-8") as f:
        json.dump(doc, f)
    return out, r


def test_earlier_scheme_store_is_upgraded_and_resumed(tmp_path):
    out, _ = _earlier_copy(tmp_path, 2)
    g = G.load(TINY)
    summary = sweep.run_grid(TINY, out, progress=False)
    assert summary["complete"] and summary["tasks_run"] > 0
    attrs = S.read_attrs(out)
    assert attrs["fingerprint"] == g.fingerprint()
    (up,) = attrs["fingerprint_upgrades"]
    assert up["max_ulps"] == 2 and up["to_fingerprint"] == g.fingerprint()
    assert sweep.run_grid(TINY, out, progress=False)["tasks_run"] == 0  # now simply this grid's


def test_larger_difference_refused_naming_field_index_values(tmp_path):
    out, r = _earlier_copy(tmp_path, 1000)
    before = open(os.path.join(out, "zarr.json"), encoding="utf-8").read()
    with pytest.raises(ConfigError) as e:
        sweep.run_grid(TINY, out, progress=False)
    text = str(e.value)
    assert "radius[1]" in text and repr(r) in text and "0.05" in text
    assert open(os.path.join(out, "zarr.json"), encoding="utf-8").read() == before  # untouched


def test_replay_of_committed_quick_store_runs():
    """REPORT.md's replay command, from the repository root (the issue's failing command)."""
    proc = subprocess.run([sys.executable, "-m", "tiring.cli", "tune", "--grid", "quick", "--replay",
                           "results/quick.zarr", "--json"], cwd=ROOT, capture_output=True, text=True,
                          env={**os.environ, "PYTHONPATH": ROOT}, timeout=600)
    assert proc.returncode == 0, proc.stderr[-500:]
    summary = json.loads(proc.stdout)
    assert summary["grid_cells"] == 70 and summary["grid"] == "quick"
