"""Figures from small synthetic stores (docs/STORE_LAYOUT.md), animations of a short run."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

xr = pytest.importorskip("xarray")
pytest.importorskip("zarr")

from tiring import plots  # noqa: E402
from tiring.errors import ConfigError  # noqa: E402,F401

CAUT_RANGE = {"potential": (0.0, 1.0, "linear"), "gyro": (0.0, 1.0, "linear"),
              "cbc": (1e-5, 1e5, "log"), "orca": (0.1, 10.0, "log")}
METRICS = ("lam", "fatness", "tangentness", "collisions", "collisions_window", "brakes",
           "min_distance", "ring_radius", "speed", "lp3", "fallbacks")


def _caut_values(alg, C):
    lo, hi, scale = CAUT_RANGE[alg]
    return np.geomspace(lo, hi, C) if scale == "log" else np.linspace(lo, hi, C)


def _synthetic_lam(alg, n, r, l, c, seed_noise):
    """A smooth made-up lambda in [0, 1] (not physics): falls with r, needs some l_r and c_r."""
    lo, hi, scale = CAUT_RANGE[alg]
    u = (np.log10(c) - np.log10(lo)) / (np.log10(hi) - np.log10(lo)) if scale == "log" else (c - lo) / (hi - lo)
    peak = 0.3 + 0.4 * l
    base = 0.95 - 2.2 * r - 1.5 * (u - peak) ** 2 - 0.004 * abs(n - 25)
    return np.clip(base + seed_noise, 0.0, 1.0)


def make_store(path, *, algorithms=("cbc", "orca", "potential", "gyro"), n_agents=(20,),
               radius=(0.0, 0.0625, 0.125, 0.1875, 0.25), sensing=(0.0, 1 / 3, 2 / 3, 1.0), C=6,
               seeds=3, missing=0.0, rng=0, select=None, lam=None):
    """A sweep store made by ``tiring.store.create`` and filled with made-up metrics through the
    driver's own writes; ``missing`` is the fraction of cells left unfinished (NaN, not done);
    ``select`` the grid's ``[[select]]`` blocks (cells outside them are never written); ``lam``
    replaces ``_synthetic_lam`` (same arguments)."""
    from tiring import grid as G, store as S

    g = G.parse({"name": "plots-test", "algorithms": list(algorithms), "n_agents": list(n_agents),
                 "radius": [float(x) for x in radius], "sensing": [float(x) for x in sensing],
                 "seeds": {"range": [0, seeds]}, "cautiousness": {"count": C},
                 "params": {"t_end": 100.0, "window": 50.0}, **({"select": select} if select else {})})
    S.create(path, g, arch="cpu", precision="f64")
    st = S.Store(path)
    rng = np.random.default_rng(rng)
    R, L = len(radius), len(sensing)
    for a, alg in enumerate(algorithms):
        caut = g.cautiousness[a]
        for m, n in enumerate(n_agents):
            cells = [(r, l) for r in range(R) for l in range(L)
                     if g.selected[a, m, r, l] and rng.random() >= missing]
            if not cells:
                continue
            vals = {name: rng.random((len(cells), C, seeds)) for name in METRICS}
            rr = np.array([radius[r] for r, _ in cells])[:, None, None]
            ll = np.array([sensing[l] for _, l in cells])[:, None, None]
            vals["lam"] = (lam or _synthetic_lam)(alg, n, rr, ll, caut[None, :, None],
                                         rng.normal(0, 0.03, (len(cells), C, seeds)))
            st.write_results(a, m, cells, vals)
            st.mark_done(a, m, cells, [1.0] * len(cells), 0.0)
    return path


def make_tune_store(path, *, algorithms=("cbc", "orca", "potential", "gyro"), n_agents=(20,),
                    radius=np.linspace(0, 0.25, 5), sensing=np.linspace(0, 1, 4), missing=0.0, rng=1):
    """A tune store: best_cautiousness, best_lam, best_lam_std, simulations over 4 dims, plus done."""
    rng = np.random.default_rng(rng)
    A, M, R, L = len(algorithms), len(n_agents), len(radius), len(sensing)
    best_lam = np.clip(0.9 - 2.5 * np.asarray(radius)[None, None, :, None] + 0.1 * rng.random((A, M, R, L)), 0, 1)
    best_c = np.empty((A, M, R, L))
    for a, alg in enumerate(algorithms):
        vals = _caut_values(alg, 9)
        best_c[a] = rng.choice(vals, size=(M, R, L))
    done = rng.random((A, M, R, L)) >= missing
    dims = ("algorithm", "n_agents", "radius", "sensing")

    def masked(v):
        return np.where(done, v, np.nan)

    ds = xr.Dataset({
        "best_lam": (dims, masked(best_lam), {"units": "1"}),
        "best_lam_std": (dims, masked(0.05 * rng.random((A, M, R, L))), {"units": "1"}),
        "best_cautiousness": (dims, masked(best_c)),
        "simulations": (dims, masked(np.full((A, M, R, L), 400.0))),
        "done": (dims, done.astype(np.uint8)),
    }, coords={"algorithm": np.array(algorithms, dtype=object), "n_agents": list(n_agents),
               "radius": ("radius", np.asarray(radius, float), {"units": "length"}),
               "sensing": ("sensing", np.asarray(sensing, float), {"units": "length"})},
        attrs={"tiring_store": 1})
    ds.to_zarr(path, mode="w", zarr_format=3, consolidated=False)
    return path


# ------------------------------------------------------------------------------------------------
# figures

@pytest.fixture(scope="module")
def stores(tmp_path_factory):
    d = tmp_path_factory.mktemp("stores")
    return {
        "full": make_store(d / "full.zarr"),
        "partial": make_store(d / "partial.zarr", algorithms=("orca", "gyro"), missing=0.4, rng=3),
        "scaling": make_store(d / "scaling.zarr", algorithms=("cbc", "orca"),
                              n_agents=(5, 10, 20, 40), radius=(0.15,), sensing=(1.0,), C=5),
        "tune": make_tune_store(d / "tune.zarr", algorithms=("cbc", "potential"), missing=0.25),
        # the shape of the reproduction presets: every method at N = 20, an N sweep for two of them
        "selected": make_store(d / "selected.zarr", algorithms=("potential", "cbc", "orca"),
                               n_agents=(5, 10, 20, 40), radius=(0.0, 0.15, 0.25), sensing=(0.5, 1.0),
                               C=4, select=[{"n_agents": [20]}, {"algorithms": ["cbc", "orca"],
                                            "radius": [0.15], "sensing": [1.0]}]),
    }


def _png_ok(path):
    from PIL import Image

    path = Path(path)
    assert path.exists() and path.stat().st_size > 1000
    with Image.open(path) as im:
        assert im.format == "PNG"
        w, h = im.size
        assert w > 200 and h > 200
        assert len(np.unique(np.asarray(im.convert("L")))) > 5  # not blank


def _labels(fig):
    out = []
    for ax in fig.axes:
        out += [ax.get_xlabel(), ax.get_ylabel(), ax.get_title()]
        if hasattr(ax, "get_zlabel"):
            out.append(ax.get_zlabel())
    return " | ".join(out)


@pytest.mark.parametrize("name", ["cloud", "best", "lines", "tuning", "curves"])
def test_each_figure_from_sweep_store(stores, tmp_path, name):
    written = plots.plot(stores["full"], name, tmp_path / f"{name}.png", dpi=60)
    assert written == [str(tmp_path / f"{name}.png")]
    _png_ok(written[0])


def test_figure_axes_and_colour_scales(stores):
    ds = plots.open_store(stores["full"])
    fig = plots.fig_best(ds)
    axes = [a for a in fig.axes if a.get_label() != "<colorbar>"]
    heat = [a for a in axes if a.get_title().endswith(r"best $\lambda$ over $c_r$")]
    assert [a.get_title().split(":")[0] for a in heat] == ["CBC", "ORCA", "Potential", "Gyro"]
    for a in heat:  # one shared lambda scale
        (mesh,) = a.collections
        assert mesh.norm.vmin == 0.0 and mesh.norm.vmax == 1.0
        assert mesh.get_array().shape == (4, 5)  # l_r rows x r columns
    text = _labels(fig)
    assert r"agent radius $r$" in text and r"sensing radius $\ell_r$" in text and "$c_r$" in text
    fig = plots.fig_tuning(ds)
    assert "r = 0.0625" in fig.get_suptitle()  # grid radius nearest 0.08
    assert "r = 0.1875" in plots.fig_tuning(ds, radius=0.2).get_suptitle()
    assert any(a.get_xscale() == "log" for a in fig.axes)  # cbc / orca c_r axes
    assert r"cautiousness $c_r$ [time horizon, s]" in _labels(fig)
    fig = plots.fig_cloud(ds)
    text = _labels(fig)
    assert r"$\log_{10} c_r$" in text and r"$\ell_r$" in text and "$r$" in text
    for ax in fig.axes[:4]:  # lambda < 0.25 left out
        (pts,) = ax.collections
        assert np.all(pts.get_array() >= 0.25)
    fig = plots.fig_lines(ds)
    (ax,) = fig.axes
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["CBC", "ORCA", "Potential", "Gyro"]
    assert ax.get_ylim() == (0, 1.02)


def test_curves_are_the_seed_means_with_their_standard_errors(stores):
    """The curves figure's lines are each l_r's seed mean of lambda against c_r at the radius
    nearest 0.08, its band +- the seed std / sqrt(seeds); a cell not done has no line."""
    for which in ("full", "partial"):
        ds = plots.open_store(stores[which])
        fig = plots.fig_curves(ds)
        ri = int(np.argmin(np.abs(ds["radius"].values - 0.08)))
        for ax, alg in zip(fig.axes, plots.algorithms(ds)):
            lam = ds["lam"].sel(algorithm=alg, n_agents=20).isel(radius=ri).values  # [L, C, Z]
            done = ds["done"].sel(algorithm=alg, n_agents=20).isel(radius=ri).values.astype(bool)
            assert len(ax.lines) == int(done.sum())
            for line, band, li in zip(ax.lines, ax.collections, np.nonzero(done)[0]):
                mean = lam[li].mean(axis=-1)
                np.testing.assert_allclose(line.get_ydata(), mean)
                np.testing.assert_allclose(line.get_xdata(), plots.caut_values(ds, alg))
                top = band.get_paths()[0].vertices[:, 1].max()
                err = lam[li].std(axis=-1) / np.sqrt(lam.shape[-1])
                assert top == pytest.approx(float(np.max(mean + err)))
        if which == "partial":
            assert "not computed" in fig.get_suptitle()


def test_best_over_cautiousness_matches_numpy(stores):
    ds = plots.open_store(stores["full"])
    b = plots.best_over_cautiousness(ds)
    lam = ds["lam"].sel(algorithm="orca", n_agents=20).values  # [R, L, C, Z]
    mean = lam.mean(axis=-1)
    np.testing.assert_allclose(b["best_lam"].sel(algorithm="orca").values, mean.max(axis=-1))
    caut = ds["cautiousness"].sel(algorithm="orca").values
    np.testing.assert_allclose(b["best_cautiousness"].sel(algorithm="orca").values,
                               caut[mean.argmax(axis=-1)])


def test_scaling_figure(stores, tmp_path):
    written = plots.plot(stores["scaling"], "all", tmp_path / "figs", dpi=60)
    # the only ones this store supports (one r, one l_r): lambda against c_r, and against N and c_r
    assert [Path(p).name for p in written] == ["curves.png", "scaling.png"]
    _png_ok(written[1])
    fig = plots.fig_scaling(plots.open_store(stores["scaling"]))
    assert "number of agents $N$" in _labels(fig)
    mesh = fig.axes[0].collections[0]
    assert mesh.get_array().shape == (4, 5)  # N rows x c_r columns


def test_scaling_draws_only_methods_with_an_n_sweep(stores, tmp_path):
    ds = plots.open_store(stores["selected"])
    assert plots.n_sweep_algorithms(ds, 1, 1) == ["cbc", "orca"]  # potential has N = 20 only
    assert plots.n_sweep_algorithms(ds, 0, 1) == []
    fig = plots.fig_scaling(ds)
    heat = [a for a in fig.axes if a.get_label() != "<colorbar>"]
    assert [a.get_title() for a in heat] == ["CBC", "ORCA"]
    ns = [5, 10, 20, 40]
    for a in heat:
        assert a.collections[0].get_array().shape == (4, 4)  # N rows x c_r columns, all computed
        assert not np.ma.getmaskarray(a.collections[0].get_array()).any()
        assert len(a.collections) == 1  # no cell outside the grid
        assert [int(t) for t in a.get_yticks()] == ns  # a tick at each N, at its value
        edges = a.collections[0].get_coordinates()[:, 0, 1]
        assert np.all((edges[:-1] < ns) & (ns < edges[1:]))  # each row holds its N, at its value
        np.testing.assert_allclose(edges[1:-1], [7.5, 15, 30])  # rows meet halfway between N values
    assert "not computed" not in fig.get_suptitle() and "not in this grid" not in fig.get_suptitle()
    # elsewhere no method has an N sweep: a one-line ConfigError, and "all" leaves the figure out
    ok, why = plots.supports(ds, "scaling", radius=0.0)
    assert not ok and "N sweep" in why
    with pytest.raises(plots.ConfigError, match="N sweep"):
        plots.plot(stores["selected"], "scaling", tmp_path / "s.png", radius=0.0)
    written = plots.plot(stores["selected"], "all", tmp_path / "all", dpi=60)
    assert sorted(Path(p).name for p in written) == ["best.png", "cloud.png", "curves.png", "lines.png",
                                                     "scaling.png", "tuning.png"]


def test_cells_outside_the_selection_say_not_in_this_grid(stores):
    """N = 5 cells of potential are outside the grid: white and "not in this grid", never "not
    computed yet"; a selected cell that is not done is grey and "not computed yet"."""
    ds = plots.open_store(stores["selected"])
    missing, outside = plots.cell_state(ds, "cbc", ("radius", "sensing"), n_agents=0)  # N = 5
    assert not missing.any()
    np.testing.assert_array_equal(outside, [[True, True], [True, False], [True, True]])
    fig = plots.fig_best(ds, n_agents=5)
    title = fig.get_suptitle()
    assert "not in this grid (16 of 18 cells)" in title and "not computed" not in title
    heat = [a for a in fig.axes if a.get_title().endswith(r"best $\lambda$ over $c_r$")]
    assert [a.get_title().split(":")[0] for a in heat] == ["CBC", "ORCA", "Potential"]
    lam_mesh, white = heat[0].collections  # lambda, then the outside overlay
    assert np.array_equal(np.ma.getmaskarray(lam_mesh.get_array()), outside.T)
    assert np.array_equal(~np.ma.getmaskarray(white.get_array()), outside.T)
    assert len(heat[2].collections) == 2 and np.ma.getmaskarray(heat[2].collections[0].get_array()).all()
    # a selected cell without results: grey, "not computed yet"
    partial = ds.copy()
    done = partial["done"].values.copy()
    a, m = list(ds["algorithm"].values).index("orca"), list(ds["n_agents"].values).index(5)
    done[a, m, 1, 1] = False
    partial["done"] = (partial["done"].dims, done)
    title = plots.fig_scaling(partial).get_suptitle()
    assert "grey: not computed yet (1 of 8 cells)" in title and "not in this grid" not in title


def test_tune_store_best_and_lines(stores, tmp_path):
    assert plots.store_kind(plots.open_store(stores["tune"])) == "tune"
    written = plots.plot(stores["tune"], "all", tmp_path, dpi=60)
    assert sorted(Path(p).name for p in written) == ["best.png", "lines.png"]
    for p in written:
        _png_ok(p)
    with pytest.raises(plots.ConfigError, match="sweep store"):
        plots.plot(stores["tune"], "cloud", tmp_path / "c.png")
    b = plots.best_over_cautiousness(stores["tune"])
    ds = plots.open_store(stores["tune"])
    done = ds["done"].values[:, 0].astype(bool)
    assert np.isnan(b["best_lam"].values[~done]).all()
    np.testing.assert_allclose(b["best_lam"].values[done], ds["best_lam"].values[:, 0][done])


def test_partial_store_cells_missing(stores, tmp_path):
    ds = plots.open_store(stores["partial"])
    done = ds["done"].values[:, 0].astype(bool)  # [A, R, L]
    assert 0 < done.sum() < done.size
    fig = plots.fig_best(ds)
    heat = [a for a in fig.axes if a.get_title().endswith(r"best $\lambda$ over $c_r$")]
    for a, d in zip(heat, done):
        z = a.collections[0].get_array()
        assert np.array_equal(np.ma.getmaskarray(z), ~d.T)  # not-done cells masked (drawn grey)
    assert "not computed" in fig.get_suptitle()
    fig = plots.fig_tuning(ds)
    for a, d in zip([a for a in fig.axes if a.collections], done):
        z = a.collections[0].get_array()  # [L, C] at r index 1 (0.0625)
        assert np.array_equal(np.ma.getmaskarray(z).all(axis=1), ~d[1])
    b = plots.best_over_cautiousness(ds)
    assert np.array_equal(np.isnan(b["best_lam"].values), ~done)


def test_bad_requests(stores, tmp_path):
    with pytest.raises(plots.ConfigError, match="figure"):
        plots.plot(stores["full"], "nope", tmp_path / "x.png")
    with pytest.raises(plots.ConfigError, match="does not exist"):
        plots.plot(tmp_path / "missing.zarr", "best", tmp_path / "x.png")
    with pytest.raises(plots.ConfigError, match="n_agents"):
        plots.plot(stores["full"], "best", tmp_path / "x.png", n_agents=7)
    # no suffix: a directory that receives <name>.png
    assert plots.plot(stores["full"], "lines", tmp_path / "dir") == [str(tmp_path / "dir" / "lines.png")]


def test_partial_store_all_figures_without_taichi(stores, tmp_path):
    """Every figure of a partial store, in a fresh process that must never import Taichi."""
    code = ("import sys; from tiring import plots; "
            f"print(plots.plot({str(stores['partial'])!r}, 'all', {str(tmp_path)!r}, dpi=60)); "
            "bad = [m for m in sys.modules if m == 'taichi' or m.startswith('taichi.') "
            "or m == 'tiring.engine' or m.startswith('tiring.kernels')]; "
            "import matplotlib; assert matplotlib.get_backend().lower() == 'agg' or 'matplotlib.pyplot' not in sys.modules; "
            "print('BAD', bad)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                         cwd=Path(__file__).resolve().parents[1])
    assert out.returncode == 0, out.stderr
    assert "BAD []" in out.stdout
    for name in ("cloud", "best", "lines", "tuning"):
        _png_ok(tmp_path / f"{name}.png")


# ------------------------------------------------------------------------------------------------
# animation: metrics and respawns from recorded states, a short GIF, the snapshot driver

import tiring  # noqa: E402
from tiring import animate as anim  # noqa: E402


def test_frame_metrics_match_engine():
    p = tiring.Params(algorithm="none", n_agents=6, radius=0.0, t_end=15.0, window=3.0)
    res = tiring.simulate(p, [3], record_every=1)
    w = p.window_steps
    for s in range(1):
        phi, tau = anim.ring_metrics(res.positions[s], res.velocities[s])
        np.testing.assert_allclose(phi[-w:].mean(), res.fatness[s], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(tau[-w:].mean(), res.tangentness[s], rtol=1e-9, atol=1e-12)
        lam = anim.running_lambda(res.times, phi, tau, p.window)
        np.testing.assert_allclose(lam[-1], res.lam[s], rtol=0, atol=1e-9 + 1.0 / w)


def test_running_lambda_window():
    t = np.arange(10.0)
    phi = np.r_[np.ones(5), np.zeros(5)]
    tau = np.zeros(10)
    lam = anim.running_lambda(t, phi, tau, 3.0)  # records in (t - 3, t]
    np.testing.assert_allclose(lam, [0, 0, 0, 0, 0, 1 / 3, 2 / 3, 1, 1, 1])


@pytest.fixture(scope="module")
def head_on():
    """Agents 0 and 1 meet head-on at about t = 3.3 s; the others fly apart. Every step recorded."""
    p = tiring.Params(algorithm="none", n_agents=6, radius=0.1, sensing=1.0, t_end=12.0, window=2.0)
    pos = np.array([[[0.0, 0.0], [1.0, 0.0], [0.0, 6.0], [6.0, 6.0], [-6.0, 6.0], [0.0, -6.0]]])
    vel = np.array([[[0.12, 0.0], [-0.12, 0.0], [-0.12, 0.0], [0.12, 0.0], [-0.12, 0.0], [0.0, -0.12]]])
    return tiring.simulate(p, [0], record_every=1, initial_positions=pos, initial_velocities=vel)


@pytest.mark.parametrize("every", [1, 9])
def test_detect_respawns(head_on, every):
    res = head_on
    assert res.collisions[0] >= 1
    if every > 1:  # what record_every=9 would have recorded
        import copy

        res = copy.copy(res)
        res.times, res.positions, res.velocities = (res.times[::every], res.positions[:, ::every],
                                                    res.velocities[:, ::every])
    rec = anim.Recording.from_result(res)
    ks, ii = np.nonzero(rec.respawn)
    assert 2 * res.collisions[0] == len(ii)
    assert set(ii[:2]) == {0, 1} and ks[0] == ks[1]
    assert abs(rec.times[ks[0]] - 3.33) < 0.1 + every * res.dt
    if every == 1:
        assert np.all(rec.velocities[ks, ii] == 0.0)
    assert rec.collision_count[-1] == res.collisions[0]


def test_animation_gif(tmp_path):
    from PIL import Image

    p = tiring.Params(algorithm="none", n_agents=6, radius=0.1, t_end=12.0, window=2.0)
    # every=1: a frame per step, only the 7 steps the movie needs are simulated
    paths = anim.animate(p, 0, tmp_path / "ring.gif", frames=8, every=1, fps=10, dpi=50, mp4=False)
    assert paths == [str(tmp_path / "ring.gif")]
    with Image.open(paths[0]) as im:
        assert im.n_frames == 8
        assert im.size == (300, 360)  # 6 x 7.2 inches at 50 dpi
        assert im.info.get("duration") == 100
        im.seek(7)
        assert len(np.unique(np.asarray(im.convert("L")))) > 5
    with pytest.raises(anim.ConfigError, match="out"):
        anim.animate(p, 0, tmp_path / "ring.avi", frames=3)


def test_mp4_when_ffmpeg_available(tmp_path):
    from matplotlib import animation

    if not animation.writers.is_available("ffmpeg"):
        pytest.skip("no ffmpeg writer: GIF only")
    p = tiring.Params(algorithm="none", n_agents=6, radius=0.1, t_end=12.0, window=2.0)
    paths = anim.animate(p, 0, tmp_path / "ring.gif", frames=4, every=1, dpi=50)
    assert paths == [str(tmp_path / "ring.gif"), str(tmp_path / "ring.mp4")]
    assert Path(paths[1]).stat().st_size > 0


def test_recording_plan():
    p = tiring.Params(algorithm="none", t_end=12000.0)  # 800000 steps of 0.015 s
    rec, sub, n_frames, steps = anim._plan(p, 200, None, 10.0)
    assert n_frames == 200 and steps == p.n_steps  # the frames span the whole run
    assert rec == round(10 / 12 / 0.015) and p.n_steps - 199 * rec < rec * sub * 199 <= p.n_steps
    rec, sub, n_frames, steps = anim._plan(p.replace(t_end=2000.0), 100, None, 10.0)
    assert rec == 56 and sub * 99 * 56 <= p.replace(t_end=2000.0).n_steps  # 1346 steps = 2 x 673
    rec, sub, n_frames, steps = anim._plan(p.replace(t_end=1000.0, window=500.0), 40, 1346, 10.0)
    assert (rec, sub, steps) == (2, 673, 39 * 1346)  # a divisor of a given every, fine enough for trails
    rec, sub, n_frames, steps = anim._plan(p.replace(t_end=2000.0), 100, 1346, 10.0)
    assert (rec, sub) == (673, 2)  # 2 would exceed the memory bound on records
    assert steps // rec <= max(2000, 1_000_000 // p.n_agents)  # memory bound on records
    rec, sub, n_frames, steps = anim._plan(p, 50, 10, 10.0)  # a short movie
    assert (n_frames, steps, rec * sub) == (50, 490, 10)
    rec, sub, n_frames, steps = anim._plan(p.replace(t_end=0.15, window=0.1), 200, None, 10.0)
    assert n_frames == 11 and steps == 10  # fewer frames than asked when the run is short


def test_snapshots_render_situations_and_strip(tmp_path, monkeypatch):
    """Each situation's PNG, figure1.png beside them and the lambda strip (every method has its
    kernel: there is no partial install to skip situations for)."""
    monkeypatch.setattr(anim, "SITUATIONS", (
        anim.Situation("a_test", "(a) test ring", dict(algorithm="none", n_agents=6, radius=0.1,
                                                       collisions=False, t_end=3.0, window=1.0),
                       trail=0.1),
    ))
    monkeypatch.setattr(anim, "STRIP", dict(algorithm="none", n_agents=6, t_end=3.0, window=1.0))
    monkeypatch.setattr(anim, "STRIP_CASES", ((0.1, 1.0, 0.0, 0),))
    monkeypatch.setattr(anim, "STRIP_TRAIL", 0.1)
    written = anim.snapshots(tmp_path)
    assert [Path(p).name for p in written] == ["a_test.png", "figure1.png", "figure2.png"]
    for p in written:
        _png_ok(p)
