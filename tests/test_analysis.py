"""The claim verdicts of tiring.analysis: the seed bootstrap against explicit resampling, the
verdict rules, and whole analyses of synthetic stores whose answers are known by construction."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("xarray")
pytest.importorskip("zarr")

from tiring import analysis  # noqa: E402

from test_plots import make_store  # noqa: E402


def test_bootstrap_repicks_the_best_c_r_in_every_resample():
    rng = np.random.default_rng(5)
    lam = rng.normal(0.5, 0.1, (3, 7, 6))  # [cells, C, Z]: every c_r equally good, noisy seeds
    w = analysis.seed_weights(6, 300, seed=1)
    point, boot, idx = analysis.best_lambda(lam, w)
    np.testing.assert_allclose(point, lam.mean(-1).max(-1))
    np.testing.assert_array_equal(idx, lam.mean(-1).argmax(-1))
    # the same resamples by explicit seed indices: the max over c_r of each resample's seed mean
    draws = [np.repeat(np.arange(6), w[b].astype(int)) for b in range(len(w))]
    brute = np.array([lam[..., d].mean(-1).max(-1) for d in draws])
    np.testing.assert_allclose(boot, brute)
    picked = np.array([lam[..., d].mean(-1).argmax(-1) for d in draws])
    assert len(np.unique(picked[:, 0])) > 3  # the choice of c_r varies between resamples
    # picking and reading on the same seeds is biased upwards; the held-out estimate is not
    held = analysis.held_out_best(lam).mean(-1)
    assert np.all(point > held) and np.all(np.abs(held - 0.5) < 0.1)


def test_intervals_and_verdicts():
    iv = analysis.interval(0.3, np.linspace(0.1, 0.5, 401))
    assert iv == pytest.approx({"value": 0.3, "lo": 0.11, "hi": 0.49})
    assert analysis.sign(iv) == 1 and analysis.sign({"lo": -0.2, "hi": 0.1}) == 0
    assert analysis.sign({"lo": -0.2, "hi": -0.1}) == -1
    assert analysis.verdict([1, 1]) == "supported"
    assert analysis.verdict([1, 0, -1]) == "partly supported"
    assert analysis.verdict([0, -1]) == "not supported"
    assert analysis.verdict([0, 0]) == "not resolved"


def test_rise_then_fall():
    curves = [[0.2, 0.5, 0.3], [0.5, 0.4, 0.3], [0.1, 0.2, 0.6], [0.3, 0.4, 0.35, 0.1]]
    got = [analysis.rise_then_fall(np.array(x)) for x in curves]
    assert got == pytest.approx([0.2, -0.1, -0.4, 0.1])  # the last: N index 1 beats both ends by 0.1
    np.testing.assert_allclose(analysis.rise_then_fall(np.array(curves[:3])), [0.2, -0.1, -0.4])


def _known_lam(alg, n, r, l, c, noise):
    """lambda built to make the paper's claims 1, 2 and 5 true: the safe methods 0.3 higher, a fall
    with r, a peak at N = 20 for every c_r."""
    good = 0.3 if alg in ("cbc", "orca") else 0.0
    return np.clip(0.6 + good - 1.6 * r - 0.01 * abs(n - 20) + 0 * c + 0.3 * noise, 0, 1)


def test_analyse_store_with_known_answers(tmp_path):
    path = make_store(tmp_path / "known.zarr", n_agents=(5, 20, 40), radius=(0.0, 0.1, 0.2),
                      sensing=(0.5, 1.0), C=4, seeds=6, lam=_known_lam,
                      select=[{"n_agents": [20]}, {"algorithms": ["cbc", "orca"], "radius": [0.1],
                                                   "sensing": [1.0]}])
    out = analysis.analyse(path, boot=300)
    c = out["claims"]
    assert out["n_agents"] == 20 and out["progress"]["complete"]
    assert c["beat"]["verdict"] == "supported"
    for pair in c["beat"]["pairs"].values():
        assert pair["lo"] < 0.3 < pair["hi"] or abs(pair["value"] - 0.3) < 0.05
    assert c["falls_with_r"]["verdict"] == "supported"
    assert c["rise_fall_with_n"]["radius"] == 0.1 and sorted(c["rise_fall_with_n"]["methods"]) == ["cbc", "orca"]
    assert c["rise_fall_with_n"]["verdict"] == "supported"
    best = out["best_lambda"]["vs_r"]["orca"]
    assert [round(b["value"], 1) for b in best] == [0.9, 0.7, 0.6]
    assert all(b["lo"] <= b["value"] + 1e-12 and b["hi"] >= b["value"] - 0.2 for b in best)


def test_analyse_partial_store(tmp_path):
    """Cells not done are left out: the numbers come from the cells that are."""
    path = make_store(tmp_path / "partial.zarr", radius=(0.0, 0.1, 0.2), sensing=(0.0, 1.0), C=3,
                      seeds=4, missing=0.3, rng=2)
    out = analysis.analyse(path, boot=100)
    assert not out["progress"]["complete"] and out["progress"]["cells_done"] < out["progress"]["cells_selected"]
    assert out["sensing"] == [1.0]  # l_r = 0 cells are left out
    done = {a: len(rows) for a, rows in out["best_lambda"]["cells"].items()}
    assert 0 < sum(done.values()) < 4 * 3


def _analyze_module():
    """results/analyze.py, imported from its file (it is a script, not part of the package)."""
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location("analyze", Path(__file__).resolve().parents[1] / "results" / "analyze.py")
    analyze = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(analyze)
    return analyze


def test_report_tables_fill_and_check(tmp_path, monkeypatch):
    """results/analyze.py writes the numbers, fills a report's tables from them, and its check
    notices a table edited by hand."""
    import json
    from pathlib import Path

    analyze = _analyze_module()
    store = make_store(tmp_path / "s.zarr", n_agents=(5, 20, 40), radius=(0.0, 0.1, 0.2), sensing=(0.5, 1.0),
                       C=3, seeds=4, lam=_known_lam)
    monkeypatch.chdir(tmp_path)
    assert analyze.main(["numbers", "s.zarr", "n.json"]) == 0
    numbers = json.loads(Path("n.json").read_text())
    assert numbers["claims"]["beat"]["verdict"] == "supported"
    report = Path("R.md")
    report.write_text("# r\n\n`python results/analyze.py table verdicts n.json`\n\ntext\n\n"
                      "`python results/analyze.py table compare n.json n.json`\n\n| old | table |\n|---|---|\n\nend\n")
    analyze.fill(report)
    text = report.read_text()
    assert "| ORCA and CBC beat Potential and Gyro | **supported** |" in text and "| old |" not in text
    assert text.endswith("end\n") and "\n\ntext\n" in text
    assert analyze.check(report) == 0
    report.write_text(text.replace("**supported**", "**not resolved**", 1))
    assert analyze.check(report) == 1


TUNED = """
name = "synth-tuned"
algorithms = ["potential", "cbc", "orca"]
n_agents = [10, 20, 30]
radius = [0.05, 0.1, 0.25]
sensing = [0.5, 1.0]
seeds = {range = [0, 5]}
[cautiousness]
count = 6
"""


def test_analyse_tuned_reads_every_quantity_at_the_tuned_c_r(tmp_path):
    """A made-up tune store (no simulation; each value run on a prefix of the 3 tuning seeds, the
    answer on all of them but in one cell, one cell not done): Figure 5, the pairs, CBC's stalled
    and ORCA's flock shares and Figure 7 equal loops over the raw arrays at the tuned c_r, each
    cell on the seeds run there."""
    import zarr

    from tiring import grid as grid_mod, store
    from tiring.tuning import driver

    gpath = tmp_path / "tuned.toml"
    gpath.write_text(TUNED)
    g = grid_mod.load(str(gpath))
    path = tmp_path / "tuned.zarr"
    Zt = 3
    store.create(path, g, arch="cpu", precision="f64", kind="tune", metrics=driver.per_sim(g),
                 cell_arrays=driver.CELL_ARRAYS, attributes={"budget": 0.5, "settings": {}, "tuning_seeds": Zt})
    grp = zarr.open_group(str(path), mode="r+")
    v0 = float(g.base_params("cbc", 20, 0.1, 1.0).v0)
    rng = np.random.default_rng(3)
    A, M, R, L, C, Z = g.shape
    raw = {m: np.full(g.shape, np.nan) for m in ("lam", "speed", "tangentness")}
    best = np.zeros((A, M, R, L), int)
    short, undone = (1, 1, 2, 0), (2, 1, 0, 1)  # the answer on 2 of the 3 seeds; not done
    for cell in g.cells():
        depth = rng.integers(0, Zt + 1, C)
        best[cell] = int(rng.integers(0, C))
        depth[best[cell]] = Zt - 1 if cell == short else Zt
        for m, scale in (("lam", 1.0), ("speed", 1.2 * v0), ("tangentness", 1.0)):
            vals = rng.uniform(0, scale, (C, Z))
            vals[np.arange(Z)[None, :] >= depth[:, None]] = np.nan
            raw[m][cell] = vals
            grp[m + "_eval"][cell] = vals
        if cell != undone:
            grp["best_caut_index"][cell] = best[cell]
            grp["simulations"][cell] = float(depth.sum())
            grp["done"][cell] = True
    confirmed = (0, 0, 0, 0)  # as if 2 of its simulations had been a confirmation's (tune --confirm)
    grp["simulations"][confirmed] = grp["simulations"][confirmed] - 2
    out = analysis.analyse_tuned(path, boot=200)
    m20 = 1  # N = 20
    at = lambda name, a, r, l: raw[name][(a, m20, r, l)][best[a, m20, r, l], :Zt]  # noqa: E731
    ran = lambda a, r, l: np.isfinite(at("lam", a, r, l))  # noqa: E731 - the seeds run at the answer
    kept = lambda a, r, l: (a, m20, r, l) != undone  # noqa: E731
    assert out["progress"]["answers_run_on_fewer_seeds"] == 1 and out["progress"]["answers_never_run"] == 0
    assert out["progress"]["cells_done"] == A * M * R * L - 1
    assert out["progress"]["confirmation_simulations"] == 2
    for a, alg in enumerate(g.algorithms):
        for r in range(R):
            vals = [at("lam", a, r, l)[ran(a, r, l)].mean() for l in range(L) if kept(a, r, l)]
            assert out["best_lambda"]["vs_r"][alg][r]["value"] == pytest.approx(np.mean(vals))
    pair = out["claims"]["beat"]["pairs"]["cbc>potential"]
    diffs = [at("lam", 1, r, l)[ran(1, r, l)].mean() - at("lam", 0, r, l)[ran(0, r, l)].mean()
             for r in range(R) for l in range(L) if kept(0, r, l) and kept(1, r, l)]
    assert pair["value"] == pytest.approx(np.mean(diffs)) and "pairs_held_out" not in out["claims"]["beat"]
    stalled = out["claims"]["cbc_deadlock"]["stalled_at_best_c_r_vs_r"]
    flock = out["claims"]["orca_flock"]["flock_at_best_c_r_vs_r"]
    for r in range(R):
        s = [np.mean((at("speed", 1, r, l) < analysis.STALL * v0)[ran(1, r, l)]) for l in range(L) if kept(1, r, l)]
        assert stalled[r]["value"] == pytest.approx(np.mean(s))
        f = [np.mean(((at("speed", 2, r, l) > analysis.FLOCK["speed"] * v0)
                      & (at("tangentness", 2, r, l) > analysis.FLOCK["tangentness"])
                      & (at("lam", 2, r, l) < analysis.FLOCK["lam"]))[ran(2, r, l)])
             for l in range(L) if kept(2, r, l)]
        assert flock[r]["value"] == pytest.approx(np.mean(f))
    fig7 = out["claims"]["rise_fall_with_n"]
    assert fig7["radius"] == 0.1 and fig7["sensing"] == 1.0 and sorted(fig7["methods"]) == sorted(g.algorithms)
    curve = [raw["lam"][(1, m, 1, 1)][best[1, m, 1, 1], :Zt].mean() for m in range(M)]
    got = [x["value"] for x in fig7["methods"]["cbc"]["lam_at_tuned_c_r_vs_N"]]
    np.testing.assert_allclose(got, curve)
    assert fig7["methods"]["cbc"]["rise_then_fall"]["value"] == pytest.approx(
        min(curve[1] - curve[0], curve[1] - curve[2]))
    # beside a sweep of the same cells, claim by claim (results/analyze.py table tuned)
    lite = analysis.analyse(make_store(tmp_path / "lite.zarr", algorithms=("potential", "cbc", "orca"),
                                       n_agents=(10, 20, 30), radius=(0.05, 0.1, 0.25), sensing=(0.5, 1.0),
                                       C=3, seeds=4), boot=100)
    table = _analyze_module().t_tuned(out, lite) + _analyze_module().t_tuned_fig5(out, lite)
    for row in ("| 1. ORCA and CBC beat", "| 2. lambda falls with r: CBC", "| 3. CBC deadlocks",
                "| 4. ORCA flocks", "| 5. Figure 7, best lambda vs N = 10, 20, 30: ORCA"):
        assert row in table, row
    d = out["best_lambda"]["vs_r"]["cbc"][2]["value"] - lite["best_lambda"]["vs_r"]["cbc"][2]["value"]
    assert f"| 0.25 | " in table and f"{d:+.3f} |" in table
