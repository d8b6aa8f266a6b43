"""The paper's result figures (3 to 7) drawn from a sweep store or a tune store.

Plotting reads the store only: it never imports Taichi or ``tiring.engine``, and it draws on
matplotlib ``Figure`` objects with the Agg canvas (no pyplot, no interactive backend).

Figures (``FIGURES``):

- ``cloud``   Figure 3: mean lambda over (r, c_r, l_r) as a 3-D point cloud per algorithm; points with
              lambda < 0.25 are left out (``threshold=``).
- ``best``    Figure 4: for every (r, l_r) cell the best mean lambda over c_r (top row) and the c_r
              that gives it (bottom row, ``argmax=False`` drops it).
- ``lines``   Figure 5: the Figure 4 values averaged over l_r, against r, one line per algorithm; the
              band is +- the seed standard deviation at the best c_r, averaged over l_r.
- ``tuning``  Figure 6: mean lambda against c_r and l_r at one radius (the grid radius nearest 0.08
              unless ``radius=`` says otherwise).
- ``curves``  lambda against c_r at one radius as lines, one per l_r: the seed mean and a band of
              +- one standard error of it (seed std / sqrt(seeds run)), so that a jagged curve can
              be told from seed noise (at the paper's 100 c_r: preset ``tuner-ref``).
- ``scaling`` Figure 7: mean lambda against N and c_r at one (r, l_r) (nearest 0.15 and 1.0 unless
              ``radius=`` / ``sensing=`` say otherwise).

``best`` and ``lines`` also accept a tune store (variables ``best_lam``, ``best_lam_std``,
``best_cautiousness``); the store kind is detected from its variables. Lambda uses one colour scale
(viridis over [0, 1]) in every figure. Cells whose ``done`` flag is not set, or whose values are NaN,
are drawn grey ("not computed yet") and cells outside the grid's selection (``[[select]]``,
the store's ``selected`` flags) white ("not in this grid"); both are left out of averages. Method
names, c_r ranges, scales and meanings come from the store's record of its plug-ins
(``plugins`` attribute) or ``tiring.registry`` (``method_info``): a plug-in's figures need not load
its code.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .errors import ConfigError
from .storeview import (ORDER, algorithms, caut_values, cell_state, is_log, label, method_info, method_range,  # noqa: F401
                        n_index, n_sweep_algorithms, nearest, open_store, pick_n, quiet, scaling_point,
                        seed_mean, store_kind, best_over_cautiousness, lam_sweep)

LAM_CMAP = "viridis"
LAM_NORM = (0.0, 1.0)
MISSING = "0.82"  # colour of selected cells not computed yet
OUTSIDE = "white"  # colour of cells outside the grid's selection
LAM_LABEL = r"ring quality $\lambda$"


# ----------------------------------------------------------------------------------------------
# reading the store

def _caut_axis(ds, alg: str):
    """(values, log scale?, axis label) of an algorithm's c_r axis; the index when c_r is unused (NaN)."""
    c = caut_values(ds, alg)
    if not np.isfinite(c).all():
        return np.arange(len(c), dtype=float), False, r"cautiousness index ($c_r$ unused)"
    return c, is_log(alg, ds) and c.min() > 0, _c_label(alg, ds)


# ----------------------------------------------------------------------------------------------
# drawing helpers

def _figure(width, height):
    from matplotlib.figure import Figure

    return Figure(figsize=(width, height), layout="constrained")


def _length_units(ds, name) -> str:
    u = str(ds[name].attrs.get("units", "length")) if name in ds.variables else "length"
    return "length units" if u == "length" else u


def _r_label(ds):
    return rf"agent radius $r$ [{_length_units(ds, 'radius')}]"


def _l_label(ds):
    return rf"sensing radius $\ell_r$ [{_length_units(ds, 'sensing')}]"


def _c_label(alg, ds=None):
    return rf"cautiousness $c_r$ [{method_info(alg, ds)['caut_short']}]"


def _edges(values, log=False) -> np.ndarray:
    """Cell edges around sorted centres (geometric midpoints when ``log``)."""
    v = np.asarray(values, dtype=float)
    if log:
        v = np.log10(v)
    if len(v) == 1:
        half = 0.5 * (abs(v[0]) if v[0] != 0 else 1.0) * (0.2 if log else 0.1) or 0.05
        e = np.array([v[0] - half, v[0] + half])
    else:
        mid = 0.5 * (v[1:] + v[:-1])
        e = np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]])
    return 10.0 ** e if log else e


def _lam_norm():
    from matplotlib.colors import Normalize

    return Normalize(*LAM_NORM)


def _heat(ax, x, y, z, *, outside=None, xlog=False, ylog=False, cmap=LAM_CMAP, norm=None):
    """pcolormesh of z [len(y), len(x)] with NaN cells drawn grey and the cells where ``outside``
    (bool, z's shape) is set drawn white, over the lambda mesh (the axes' first collection)."""
    from matplotlib.colors import ListedColormap

    z = np.ma.masked_invalid(np.asarray(z, dtype=float))
    ax.set_facecolor(MISSING)
    xe, ye = _edges(x, xlog), _edges(y, ylog)
    m = ax.pcolormesh(xe, ye, z, cmap=cmap, norm=norm or _lam_norm(), shading="flat")
    if outside is not None and np.any(outside):
        ones = np.ma.masked_where(~np.asarray(outside, bool), np.ones(z.shape))
        ax.pcolormesh(xe, ye, ones, cmap=ListedColormap([OUTSIDE]), shading="flat")
    if xlog:
        ax.set_xscale("log")
    if ylog:
        ax.set_yscale("log")
    return m


def _value_ticks(ax, x=None, y=None, most=8):
    """Ticks at the grid's own values (at most ``most`` of them) on a linear axis."""
    for values, setter, scale in ((x, ax.set_xticks, ax.get_xscale()), (y, ax.set_yticks, ax.get_yscale())):
        if values is not None and len(values) <= most and scale == "linear":
            setter(np.asarray(values, float), [f"{v:.3g}" for v in values])
            if setter == ax.set_xticks and len(values) > 4:
                ax.tick_params(axis="x", labelsize=7)


def _missing_note(n_missing, n_outside, n_total) -> str:
    """A suptitle suffix for partial stores and for grids that select part of their axes."""
    parts = []
    if n_missing:
        parts.append(f"grey: not computed yet ({n_missing} of {n_total} cells)")
    if n_outside:
        parts.append(f"white: not in this grid ({n_outside} of {n_total} cells)")
    return "\n" + "; ".join(parts) if parts else ""


def _save(fig, out: Path, dpi=None) -> str:
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi or fig.dpi)
    return str(out)


# ----------------------------------------------------------------------------------------------
# the figures

def _cloud_panel(ax, ds, alg, n, threshold):
    """One algorithm's 3-D point cloud of seed-mean lambda; returns the scatter."""
    radius = np.asarray(ds["radius"].values, float)
    sensing = np.asarray(ds["sensing"].values, float)
    mean = seed_mean(ds, alg, n)  # [R, L, C]
    caut, log, _ = _caut_axis(ds, alg)
    cvals = np.log10(caut) if log else caut
    rr, ll, cc = np.meshgrid(radius, sensing, cvals, indexing="ij")
    keep = np.isfinite(mean) & (mean >= threshold)
    big = keep.sum()
    sc = ax.scatter(rr[keep], cc[keep], ll[keep], c=mean[keep], cmap=LAM_CMAP, norm=_lam_norm(),
                    s=2 if big > 20000 else (4 if big > 5000 else 12), alpha=0.7 if big > 20000 else 1.0,
                    depthshade=False, linewidths=0)
    for setter, v in ((ax.set_xlim, radius), (ax.set_ylim, cvals), (ax.set_zlim, sensing)):
        setter(v.min(), v.max() if v.max() > v.min() else v.min() + 1e-3)
    ax.set_xlabel(r"$r$", labelpad=2)
    ax.set_ylabel(r"$\log_{10} c_r$" if log else r"$c_r$", labelpad=2)
    ax.set_zlabel(r"$\ell_r$", labelpad=2)
    ax.tick_params(labelsize=7, pad=0)
    missing, outside = cell_state(ds, alg, ("radius", "sensing"), n_agents=n_index(ds, n))
    in_grid = int((~outside).sum())
    title = label(alg, ds)
    if missing.any():
        title += f"  ({in_grid - int(missing.sum())}/{in_grid} cells done)"
    if outside.any():
        title += f"  ({int(outside.sum())} cells not in this grid)"
    ax.set_title(title, fontsize=10)
    return sc


def fig_cloud(ds, *, n_agents=None, threshold=0.25, **_):
    """Figure 3: lambda over r x c_r x l_r, one 3-D point cloud per algorithm."""
    import mpl_toolkits.mplot3d  # noqa: F401  (registers the 3-D projection)
    from matplotlib.figure import Figure

    _need(ds, "cloud")
    n = pick_n(ds, n_agents)
    algs = algorithms(ds)
    cols = 2 if len(algs) in (3, 4) else len(algs)
    rows = -(-len(algs) // cols)
    fig = Figure(figsize=(5.0 * cols + 1.2, 4.6 * rows + 0.5))
    fig.dpi = 110
    fig.subplots_adjust(left=0.0, right=0.88, bottom=0.02, top=0.9, wspace=0.05, hspace=0.12)
    mappable = None
    for k, alg in enumerate(algs):
        ax = fig.add_subplot(rows, cols, k + 1, projection="3d")
        ax.set_box_aspect(None, zoom=0.85)
        mappable = _cloud_panel(ax, ds, alg, n, threshold)
    meanings = ", ".join(f"{label(a, ds)} {method_info(a, ds)['caut_short']}" for a in algs)
    fig.suptitle(rf"Ring quality $\lambda$ over $r$, $c_r$, $\ell_r$ (N = {n}; points with "
                 rf"$\lambda < {threshold:g}$ omitted)" "\n"
                 rf"$r$, $\ell_r$ in length units; $c_r$: {meanings}", fontsize=10)
    cax = fig.add_axes((0.9, 0.25, 0.018, 0.5))
    fig.colorbar(mappable, cax=cax, label=LAM_LABEL)
    return fig


def _caut_range(ds, alg, found) -> tuple[float, float]:
    """(min, max) of an algorithm's c_r axis: the store's values, else those found, else the
    registry's range; NaN when c_r is unused."""
    caut = caut_values(ds, alg) if store_kind(ds) == "sweep" and "cautiousness" in ds.variables else found
    caut = np.asarray(caut, float)
    caut = caut[np.isfinite(caut)]
    if caut.size:
        return float(caut.min()), float(caut.max())
    return method_range(alg, ds) or (np.nan, np.nan)


def _argmax_panel(fig, ax, ds, b, alg, outside):
    """The bottom row of Figure 4: the best c_r of every (r, l_r) cell."""
    from matplotlib.colors import LogNorm, Normalize

    radius, sensing = b["radius"].values, b["sensing"].values
    c = b["best_cautiousness"].sel(algorithm=alg).values
    lo, hi = _caut_range(ds, alg, c[np.isfinite(c)])
    if np.isfinite(lo) and np.isfinite(hi):
        log = is_log(alg, ds) and lo > 0
        norm = LogNorm(lo, hi if hi > lo else lo * 10) if log else Normalize(lo, hi if hi > lo else lo + 1)
        mc = _heat(ax, radius, sensing, c.T, outside=outside.T, cmap="plasma", norm=norm)
        fig.colorbar(mc, ax=ax, label=_c_label(alg, ds), shrink=0.9)
        ax.set_title(f"{label(alg, ds)}: best " + r"$c_r$", fontsize=9)
    else:
        _heat(ax, radius, sensing, np.full((len(sensing), len(radius)), np.nan), outside=outside.T)
        ax.set_title(f"{label(alg, ds)}: " + r"$c_r$ unused", fontsize=9)


def fig_best(ds, *, n_agents=None, argmax=True, **_):
    """Figure 4: best lambda over c_r as r x l_r heat maps (+ the argmax c_r row)."""
    _need(ds, "best")
    b = best_over_cautiousness(ds, n_agents=n_agents)
    n = int(b.attrs["n_agents"])
    algs = [str(a) for a in b["algorithm"].values]
    radius, sensing = b["radius"].values, b["sensing"].values
    rows = 2 if argmax else 1
    fig = _figure(3.3 * len(algs) + 0.8, 3.0 * rows + 0.4)
    fig.dpi = 110
    axes = fig.subplots(rows, len(algs), squeeze=False, sharex=True, sharey=True)
    m = None
    missing = outside = total = 0
    for k, alg in enumerate(algs):
        miss, out = cell_state(ds, alg, ("radius", "sensing"), n_agents=n_index(ds, n))
        missing, outside, total = missing + int(miss.sum()), outside + int(out.sum()), total + miss.size
        z = b["best_lam"].sel(algorithm=alg).values  # [R, L]
        m = _heat(axes[0, k], radius, sensing, z.T, outside=out.T)
        axes[0, k].set_title(f"{label(alg, ds)}: best " + r"$\lambda$ over $c_r$", fontsize=9)
        if argmax:
            _argmax_panel(fig, axes[1, k], ds, b, alg, out)
        axes[-1, k].set_xlabel(_r_label(ds))
    _value_ticks(axes[0, 0], radius, sensing)  # the axes are shared
    for row in axes:
        row[0].set_ylabel(_l_label(ds))
    fig.colorbar(m, ax=axes[0, :].tolist(), label=LAM_LABEL, shrink=0.9)
    src = "tune store" if store_kind(ds) == "tune" else "sweep store, mean over seeds"
    fig.suptitle(rf"Best ring quality over cautiousness $c_r$ (N = {n}, {src})"
                 + _missing_note(missing, outside, total), fontsize=10)
    return fig


def fig_lines(ds, *, n_agents=None, **_):
    """Figure 5: best-over-c_r lambda averaged over l_r, against r, one line per algorithm."""
    _need(ds, "lines")
    b = best_over_cautiousness(ds, n_agents=n_agents)
    radius = b["radius"].values
    fig = _figure(6.0, 4.2)
    fig.dpi = 110
    ax = fig.add_subplot()
    colours = {"cbc": "C0", "orca": "C1", "potential": "C2", "gyro": "C3", "none": "C7"}
    extra = iter(("C4", "C5", "C6", "C8", "C9"))  # plug-ins, in the store's order
    for alg in [str(a) for a in b["algorithm"].values]:
        if alg not in colours:
            colours[alg] = next(extra, None)
    ctx = quiet()
    try:
        for alg in [str(a) for a in b["algorithm"].values]:
            z = b["best_lam"].sel(algorithm=alg).values  # [R, L]
            s = b["best_lam_std"].sel(algorithm=alg).values
            mean = np.nanmean(z, axis=1)
            spread = np.nanmean(s, axis=1)
            if not np.isfinite(mean).any():
                continue
            col = colours.get(alg)
            ax.plot(radius, mean, "-o", ms=3, color=col, label=label(alg, ds))
            if np.isfinite(spread).any():
                ax.fill_between(radius, mean - spread, mean + spread, color=col, alpha=0.2, lw=0)
    finally:
        ctx.__exit__(None, None, None)
    ax.set_xlabel(_r_label(ds))
    ax.set_ylabel(r"best $\lambda$ over $c_r$, mean over $\ell_r$")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(frameon=False)
    ax.set_title(rf"Ring quality against agent size (N = {int(b.attrs['n_agents'])}; band: $\pm$ seed "
                 r"std at the best $c_r$)", fontsize=9)
    return fig


def _panels_at_radius(ds, name, radius, n_agents, margin):
    """The setting of a figure drawn at the grid radius nearest ``radius`` (default 0.08), one
    panel per algorithm: (N, radii, target, radius index, sensing values, algorithms, figure,
    axes [A])."""
    _need(ds, name)
    n = pick_n(ds, n_agents)
    radii = np.asarray(ds["radius"].values, float)
    target = 0.08 if radius is None else float(radius)
    algs = algorithms(ds)
    fig = _figure(3.4 * len(algs) + margin, 3.4)
    fig.dpi = 110
    axes = fig.subplots(1, len(algs), squeeze=False, sharey=True)[0]
    return (n, radii, target, nearest(radii, target), np.asarray(ds["sensing"].values, float), algs,
            fig, axes)


def fig_tuning(ds, *, radius=None, n_agents=None, **_):
    """Figure 6: lambda against c_r and l_r at the grid radius nearest ``radius`` (default 0.08)."""
    n, radii, target, ri, sensing, algs, fig, axes = _panels_at_radius(ds, "tuning", radius, n_agents, 0.8)
    m = None
    missing = outside = total = 0
    for k, alg in enumerate(algs):
        mean = seed_mean(ds, alg, n)[ri]  # [L, C]
        miss, out = cell_state(ds, alg, ("sensing",), n_agents=n_index(ds, n), radius=ri)
        missing, outside, total = missing + int(miss.sum()), outside + int(out.sum()), total + miss.size
        caut, log, xlabel = _caut_axis(ds, alg)
        m = _heat(axes[k], caut, sensing, mean, outside=np.broadcast_to(out[:, None], mean.shape), xlog=log)
        axes[k].set_xlabel(xlabel)
        axes[k].set_title(label(alg, ds), fontsize=10)
    axes[0].set_ylabel(_l_label(ds))
    _value_ticks(axes[0], y=sensing)
    fig.colorbar(m, ax=axes.tolist(), label=LAM_LABEL, shrink=0.9)
    fig.suptitle(rf"How $c_r$ and $\ell_r$ affect $\lambda$ at $r = {radii[ri]:.4g}$ "
                 rf"(grid radius nearest {target:g}; N = {n}; mean over seeds)"
                 + _missing_note(missing, outside, total), fontsize=10)
    return fig


def fig_curves(ds, *, radius=None, n_agents=None, **_):
    """lambda against c_r at the grid radius nearest ``radius`` (default 0.08), one panel per
    algorithm and one line per l_r: the seed mean [C] and +- its standard error (seed std [C] /
    sqrt(seeds run)); cells not done are left out and named in the title."""
    n, radii, target, ri, sensing, algs, fig, axes = _panels_at_radius(ds, "curves", radius, n_agents, 0.4)
    missing = outside = total = 0
    ctx = quiet()
    try:
        for k, alg in enumerate(algs):
            lam = lam_sweep(ds, alg, n)[ri]  # [L, C, Z], NaN where not done or not in the grid
            miss, out = cell_state(ds, alg, ("sensing",), n_agents=n_index(ds, n), radius=ri)
            missing, outside, total = missing + int(miss.sum()), outside + int(out.sum()), total + miss.size
            caut, log, xlabel = _caut_axis(ds, alg)
            ax = axes[k]
            for li, l_r in enumerate(sensing):
                if miss[li] or out[li]:
                    continue
                runs = np.sum(np.isfinite(lam[li]), axis=-1)  # [C]
                mean = np.nanmean(lam[li], axis=-1)
                err = np.nanstd(lam[li], axis=-1) / np.sqrt(np.maximum(runs, 1))
                line, = ax.plot(caut, mean, lw=1.0, label=rf"$\ell_r = {l_r:g}$")
                ax.fill_between(caut, mean - err, mean + err, color=line.get_color(), alpha=0.25, lw=0)
            if log:
                ax.set_xscale("log")
            ax.set_xlim(caut.min(), caut.max())
            ax.set_xlabel(xlabel)
            ax.set_ylim(0, 1.02)
            ax.grid(alpha=0.3)
            ax.set_title(label(alg, ds), fontsize=10)
            if ax.lines:
                ax.legend(frameon=False, fontsize=8)
    finally:
        ctx.__exit__(None, None, None)
    axes[0].set_ylabel(LAM_LABEL)
    fig.suptitle(rf"$\lambda$ against $c_r$ at $r = {radii[ri]:.4g}$ (grid radius nearest {target:g}; "
                 rf"N = {n}; {ds.sizes['caut_index']} $c_r$ values; line: seed mean, band: $\pm$ its "
                 r"standard error)" + _missing_note(missing, outside, total), fontsize=10)
    return fig


def fig_scaling(ds, *, radius=None, sensing=None, **_):
    """Figure 7: lambda against N and c_r at (r, l_r) nearest (0.15, 1.0), for the algorithms with an
    N sweep there; each N is drawn at its value (rows between the midpoints, a tick at each N)."""
    ri, li = scaling_point(ds, radius, sensing)
    _need(ds, "scaling", radius=radius, sensing=sensing)
    algs = n_sweep_algorithms(ds, ri, li)
    ns = np.asarray(ds["n_agents"].values, int)
    fig = _figure(3.8 * len(algs) + 0.8, 3.6)
    fig.dpi = 110
    axes = fig.subplots(1, len(algs), squeeze=False, sharey=True)[0]
    m = None
    missing = outside = total = 0
    ctx = quiet()
    try:
        for k, alg in enumerate(algs):
            lam = ds["lam"].sel(algorithm=alg).isel(radius=ri, sensing=li)
            a = np.array(lam.transpose("n_agents", "caut_index", "seed").values, dtype=float)
            miss, out = cell_state(ds, alg, ("n_agents",), radius=ri, sensing=li)
            missing, outside, total = missing + int(miss.sum()), outside + int(out.sum()), total + miss.size
            a[miss | out] = np.nan
            mean = np.nanmean(a, axis=-1)  # [M, C]
            caut, log, xlabel = _caut_axis(ds, alg)
            m = _heat(axes[k], caut, ns, mean, outside=np.broadcast_to(out[:, None], mean.shape), xlog=log)
            axes[k].set_xlabel(xlabel)
            axes[k].set_title(label(alg, ds), fontsize=10)
    finally:
        ctx.__exit__(None, None, None)
    axes[0].set_yticks(ns, [str(v) for v in ns])
    axes[0].set_ylabel(r"number of agents $N$")
    fig.colorbar(m, ax=axes.tolist(), label=LAM_LABEL, shrink=0.9)
    r, l_r = ds["radius"].values[ri], ds["sensing"].values[li]
    fig.suptitle(rf"Effect of $N$ and $c_r$ on $\lambda$ at $r = {r:.4g}$, $\ell_r = {l_r:.4g}$ "
                 "(mean over seeds; methods with an N sweep)"
                 + _missing_note(missing, outside, total), fontsize=10)
    return fig


FIGURES = {
    "cloud": fig_cloud,
    "best": fig_best,
    "lines": fig_lines,
    "tuning": fig_tuning,
    "curves": fig_curves,
    "scaling": fig_scaling,
}


def supports(store, name: str, *, radius=None, sensing=None) -> tuple[bool, str]:
    """Whether figure ``name`` can be drawn from this store, and if not, why. The scaling figure
    needs a method whose grid holds an N sweep at the (r, l_r) nearest ``radius``, ``sensing``."""
    ds = open_store(store)
    kind = store_kind(ds)
    size = {d: ds.sizes.get(d, 1) for d in ("radius", "sensing", "caut_index", "n_agents")}
    need = {
        "cloud": ("sweep", ("radius", "sensing", "caut_index")),
        "best": (None, ("radius", "sensing")),
        "lines": (None, ("radius",)),
        "tuning": ("sweep", ("sensing", "caut_index")),
        "curves": ("sweep", ("caut_index",)),
        "scaling": ("sweep", ("n_agents", "caut_index")),
    }
    if name not in need:
        raise ConfigError(f"figure: unknown value {name!r}; allowed: {', '.join(FIGURES)}, all")
    want_kind, dims = need[name]
    if want_kind is not None and kind != want_kind:
        return False, f"the {name} figure needs a sweep store (this is a {kind} store)"
    if name == "best":
        if size["radius"] < 2 and size["sensing"] < 2:
            return False, "the best figure needs several radius or sensing values"
        return True, ""
    short = [d for d in dims if size[d] < 2]
    if short:
        return False, f"the {name} figure needs at least 2 values of {', '.join(short)}"
    if name == "scaling":
        ri, li = scaling_point(ds, radius, sensing)
        if not n_sweep_algorithms(ds, ri, li):
            return False, (f"the scaling figure needs an N sweep: no method of this grid has 2 or "
                           f"more N at r = {ds['radius'].values[ri]:g}, l_r = {ds['sensing'].values[li]:g}")
    return True, ""


def _need(ds, name, **point):
    ok, why = supports(ds, name, **point)
    if not ok:
        raise ConfigError(f"figure: {why}")


def plot(store_path, figure: str, out, **opts) -> list[str]:
    """Draw ``figure`` (a ``FIGURES`` name or ``all``) from the store into ``out``.

    ``out`` is a file (its suffix picks the format: .png, .pdf, .svg) or, for ``all`` or an ``out``
    with no suffix, a directory that receives ``<name>.png``. ``all`` writes every figure the store
    supports. Options: ``radius`` (tuning, curves, scaling), ``sensing`` (scaling), ``n_agents``,
    ``threshold`` (cloud), ``argmax`` (best), ``dpi`` (default 110). None values are ignored.
    Returns the paths written.
    """
    opts = {k: v for k, v in opts.items() if v is not None}
    dpi = opts.pop("dpi", None)
    ds = open_store(store_path)
    store_kind(ds)
    out = Path(out)
    if figure == "all":
        point = {k: opts.get(k) for k in ("radius", "sensing")}
        names = [n for n in FIGURES if supports(ds, n, **point)[0]]
        if not names:
            raise ConfigError(f"store: {store_path} supports none of the figures")
        return [_save(FIGURES[n](ds, **opts), out / f"{n}.png", dpi) for n in names]
    if figure not in FIGURES:
        raise ConfigError(f"figure: unknown value {figure!r}; allowed: {', '.join(FIGURES)}, all")
    if out.suffix == "" or out.is_dir():
        out = out / f"{figure}.png"
    return [_save(FIGURES[figure](ds, **opts), out, dpi)]
