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


def test_report_tables_fill_and_check(tmp_path, monkeypatch):
    """results/analyze.py writes the numbers, fills a report's tables from them, and its check
    notices a table edited by hand."""
    import importlib.util
    import json
    from pathlib import Path

    spec = importlib.util.spec_from_file_location("analyze", Path(__file__).resolve().parents[1] / "results" / "analyze.py")
    analyze = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(analyze)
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
