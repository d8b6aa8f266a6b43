"""Verdicts on the paper's claims from a sweep store, each with its seed-to-seed uncertainty.

Reads a sweep store only (no Taichi). Every quantity is a function of the per-seed metrics; its
uncertainty is a bootstrap over seeds: a resample draws the store's Z seeds with replacement, the
same draw for every cell and method (the same seed is the same initial state in every cell, so
differences between methods stay paired), and the whole quantity is recomputed from the resampled
seeds, including the choice of the best c_r of each cell. The selection of the best c_r is thus
inside the interval. Intervals are the central 95% of ``boot`` resamples (fixed generator seed,
so the numbers reproduce).

A comparison is "beyond the noise" when its whole interval lies on one side of zero. Verdicts:
``supported`` (every part of the claim beyond the noise), ``partly supported`` (some parts),
``not resolved`` (no part beyond the noise either way), ``not supported`` (no part holds, some part
holds the other way beyond the noise).

The Figure 3-6 quantities use the N of the grid's main slice (20 when the grid has it) and the cells
with l_r > 0 (with l_r = 0 no method sees a neighbour, so all reduce to no avoidance); the Figure 7
quantities use the cells of the N sweep at the (r, l_r) nearest (0.15, 1.0).
"""
from __future__ import annotations

import warnings

import numpy as np

from . import storeview

GOOD = ("orca", "cbc")  # the methods the paper finds better
WEAK = ("potential", "gyro")
STALL = 0.5  # a CBC run is stalled (deadlocked) when its mean speed is below STALL * v0 (the
# Figure 1d deadlock of docs/SNAPSHOTS.md runs at 0.33 v0: most agents stop, a few circle)
FLOCK = {"speed": 0.8, "tangentness": 0.4, "lam": 0.5}  # moving (speed > 0.8 v0), not a ring
MANY = 0.25  # "many c_r": at least this share of a method's c_r values


# ----------------------------------------------------------------------------------------------
# the bootstrap

def seed_weights(Z: int, boot: int, seed: int = 0) -> np.ndarray:
    """[boot, Z] float: how often each seed is drawn in each resample (rows sum to Z)."""
    rng = np.random.default_rng(seed)
    return rng.multinomial(Z, np.full(Z, 1.0 / Z), size=boot).astype(float)


def resampled_mean(x: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Mean over the last axis (seeds) of ``x [..., Z]`` under each resample of ``w [B, Z]``: [B, ...]."""
    return np.einsum("...z,bz->b...", x, w) / w.shape[1]


def interval(point, samples) -> dict:
    """{"value", "lo", "hi"} with the central 95% of the resamples (NaN-aware)."""
    samples = np.asarray(samples, float)
    samples = samples[np.isfinite(samples)]
    if samples.size == 0 or not np.isfinite(point):
        return {"value": float(point), "lo": float("nan"), "hi": float("nan")}
    lo, hi = np.quantile(samples, [0.025, 0.975])
    return {"value": float(point), "lo": float(lo), "hi": float(hi)}


def sign(iv: dict) -> int:
    """+1 / -1 when the interval lies above / below zero, 0 when it straddles zero (or is unknown)."""
    if iv["lo"] > 0:
        return 1
    if iv["hi"] < 0:
        return -1
    return 0


def verdict(parts) -> str:
    """The verdict over the parts of a claim. Each part is an interval (its sign counts; a NaN
    interval is a part not computed yet), a sign (+1 holds beyond the noise), or None (not computed
    yet). A verdict from some parts only says so."""
    signs, missing = [], 0
    for p in parts:
        if isinstance(p, dict):
            p = sign(p) if np.isfinite(p["lo"]) and np.isfinite(p["hi"]) else None
        if p is None:
            missing += 1
        else:
            signs.append(p)
    if not signs:
        return "not computed yet" if missing else "not resolved"
    if all(s > 0 for s in signs):
        v = "supported"
    elif any(s > 0 for s in signs):
        v = "partly supported"
    elif any(s < 0 for s in signs):
        v = "not supported"
    else:
        v = "not resolved"
    return f"{v} (partial: {missing} of {missing + len(signs)} parts not computed yet)" if missing else v


def _nanmean(x, axis):
    """nanmean without the warning for all-NaN slices (cells not done are NaN)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmean(x, axis=axis)


# ----------------------------------------------------------------------------------------------
# reading the store

class Slice:
    """Per-seed metrics of one N over (algorithm, r, l_r > 0, c_r, seed), NaN where a cell is not
    done or not in the grid.

    ``metric(name)`` -> [A, R, L, C, Z]; ``algs``, ``radius [R]``, ``sensing [L]`` (length units),
    ``caut [A, C]``, ``v0`` (length units per second), ``cells [A, R, L]`` bool (done).
    """

    suffix = ""  # a metric's array is ds[name + suffix]

    def __init__(self, ds, n: int):
        self.ds, self.n = ds, n
        self.algs = [str(a) for a in ds["algorithm"].values]
        sensing = np.asarray(ds["sensing"].values, float)
        self.li = np.flatnonzero(sensing > 0)
        self.radius = np.asarray(ds["radius"].values, float)
        self.sensing = sensing[self.li]
        self.caut = np.asarray(ds["cautiousness"].values, float)
        self.v0 = float(ds.attrs["params"][self.algs[0]]["v0"])
        m = storeview.n_index(ds, n)
        keep = []
        for alg in self.algs:
            missing, outside = storeview.cell_state(ds, alg, ("radius", "sensing"), n_agents=m)
            keep.append(~(missing | outside)[:, self.li])
        self.cells = np.array(keep)  # [A, R, L]
        self._m = m

    def metric(self, name: str) -> np.ndarray:
        v = self.ds[name + self.suffix].isel(n_agents=self._m, sensing=self.li)
        a = np.array(v.transpose("algorithm", "radius", "sensing", "caut_index", "seed").values, float)
        a[~self.cells] = np.nan
        return a


class TunedSlice(Slice):
    """A tune store's Slice (``tiring.tuning.driver``): ``metric(name)`` reads ``<name>_eval``
    over the tuning seeds only, [A, R, L, C, Zt] (NaN where the tuner did not run a simulation);
    ``choice [A, R, L]`` int is the tuner's c_r index of each cell (0 where a cell is not done)."""

    suffix = "_eval"

    def __init__(self, ds, n: int):
        super().__init__(ds, n)
        self.tuning_seeds = int(ds.attrs.get("tuning_seeds", ds.sizes["seed"]))
        best = ds["best_caut_index"].isel(n_agents=self._m, sensing=self.li)
        best = np.array(best.transpose("algorithm", "radius", "sensing").values, float)
        self.choice = np.where(self.cells & np.isfinite(best), best, 0).astype(np.int64)

    def metric(self, name: str) -> np.ndarray:
        return super().metric(name)[..., :self.tuning_seeds]


def main_n(ds) -> int:
    """The N of the grid's Figure 3-6 slice: 20 when the store has it, else its most selected N."""
    ns = [int(n) for n in ds["n_agents"].values]
    if 20 in ns:
        return 20
    sel = np.asarray(ds["selected"].values).sum(axis=(0, 2, 3)) if "selected" in ds.variables else None
    return ns[int(np.argmax(sel))] if sel is not None else ns[0]


# ----------------------------------------------------------------------------------------------
# best lambda over c_r (Figures 4 and 5), with the selection inside the resamples

def best_lambda(lam: np.ndarray, w: np.ndarray):
    """Best-over-c_r seed-mean lambda of every cell: (point [..., ], resamples [B, ...], best index
    [...]) from per-seed ``lam [..., C, Z]``; each resample re-picks the best c_r."""
    mean = lam.mean(axis=-1)
    point = np.where(np.isfinite(mean).any(-1), np.nanmax(np.where(np.isfinite(mean), mean, -np.inf), -1), np.nan)
    idx = np.argmax(np.where(np.isfinite(mean), mean, -np.inf), axis=-1)
    rs = resampled_mean(lam, w)  # [B, ..., C]
    boot = np.where(np.isfinite(rs).any(-1), np.max(np.where(np.isfinite(rs), rs, -np.inf), -1), np.nan)
    return point, boot, idx


def held_out_best(lam: np.ndarray) -> np.ndarray:
    """Leave-one-seed-out lambda at a tuned c_r, per seed [..., Z] from ``lam [..., C, Z]``: for
    each seed the c_r is picked by the mean of the other seeds and lambda is read at the left-out
    seed. Its seed mean estimates the best-c_r lambda without the upward bias of picking and reading
    on the same seeds."""
    Z = lam.shape[-1]
    total = lam.sum(axis=-1)
    out = []
    for z in range(Z):
        rest = (total - lam[..., z]) / (Z - 1)
        idx = np.argmax(np.where(np.isfinite(rest), rest, -np.inf), axis=-1)
        out.append(np.take_along_axis(lam[..., z], idx[..., None], axis=-1)[..., 0])
    return np.stack(out, axis=-1)


def _cell_table(sl: Slice, point, boot, idx):
    """Per-method, per-cell best lambda with its interval and the best c_r."""
    out = {}
    for a, alg in enumerate(sl.algs):
        rows = []
        for r, rv in enumerate(sl.radius):
            for l, lv in enumerate(sl.sensing):
                if not sl.cells[a, r, l]:
                    continue
                iv = interval(point[a, r, l], boot[:, a, r, l])
                rows.append({"radius": float(rv), "sensing": float(lv), **iv,
                             "best_c_r": float(sl.caut[a, idx[a, r, l]])})
        out[alg] = rows
    return out


def figure5(sl: Slice, w: np.ndarray) -> dict:
    """Best lambda per cell, its average over l_r against r (Figure 5) and over all cells, each with
    an interval; the held-out (leave-one-seed-out) estimate of the same averages."""
    lam = sl.metric("lam")
    point, boot, idx = best_lambda(lam, w)  # [A, R, L], [B, A, R, L]
    held = held_out_best(lam)  # [A, R, L, Z]
    held_b = _nanmean(resampled_mean(held, w), (2, 3))  # [B, A]
    held_p = _nanmean(held.mean(-1), (1, 2))
    curve_p, curve_b = _nanmean(point, 2), _nanmean(boot, 3)  # [A, R], [B, A, R]
    avg_p, avg_b = _nanmean(point, (1, 2)), _nanmean(boot, (2, 3))
    out = {"cells": _cell_table(sl, point, boot, idx), "vs_r": {}, "average": {}, "held_out_average": {},
           "held_out_vs_r": {}}
    for a, alg in enumerate(sl.algs):
        out["vs_r"][alg] = [interval(curve_p[a, r], curve_b[:, a, r]) for r in range(len(sl.radius))]
        out["average"][alg] = interval(avg_p[a], avg_b[:, a])
        out["held_out_average"][alg] = interval(held_p[a], held_b[:, a])
        out["held_out_vs_r"][alg] = [float(v) for v in _nanmean(held[a].mean(-1), 1)]
    return out, (point, boot), held


# ----------------------------------------------------------------------------------------------
# the claims

def claim_beat(sl: Slice, best, held, w) -> dict:
    """ORCA and CBC beat Potential and Gyro: the paired difference of the average best lambda over
    the cells both hold, for each (good, weak) pair; also per r, without r = 0, and with the
    held-out (leave-one-seed-out) lambda in place of the best."""
    point, boot = best
    pairs, per_r, no_r0, held_pairs = {}, {}, {}, {}
    for g in GOOD:
        for wk in WEAK:
            if g not in sl.algs or wk not in sl.algs:
                continue
            a, b = sl.algs.index(g), sl.algs.index(wk)
            d_p, d_b = point[a] - point[b], boot[:, a] - boot[:, b]  # [R, L], [B, R, L]
            key = f"{g}>{wk}"
            pairs[key] = interval(_nanmean(d_p, (0, 1)), _nanmean(d_b, (1, 2)))
            per_r[key] = [interval(_nanmean(d_p[r], 0), _nanmean(d_b[:, r], 1)) for r in range(len(sl.radius))]
            pos = sl.radius > 0
            no_r0[key] = interval(_nanmean(d_p[pos], (0, 1)), _nanmean(d_b[:, pos], (1, 2)))
            if held is not None:
                h = held[a] - held[b]  # [R, L, Z]
                held_pairs[key] = interval(_nanmean(h.mean(-1), (0, 1)), _nanmean(resampled_mean(h, w), (1, 2)))
    out = {"claim": "ORCA and CBC beat Potential and Gyro at their best c_r",
           "measure": "difference of the mean over (r, l_r > 0) cells of the best-over-c_r lambda",
           "pairs": pairs, "per_r": per_r, "pairs_without_r0": no_r0,
           "verdict": verdict(pairs.values()),
           "verdict_without_r0": verdict(no_r0.values())}
    if held is not None:  # a tune store has no leave-one-seed-out choice
        out.update(pairs_held_out=held_pairs, verdict_held_out=verdict(held_pairs.values()))
    return out


def claim_falls_with_r(sl: Slice, best, w, every_c: bool = True) -> dict:
    """lambda falls with r for all four: the Figure 5 curve's change from the smallest to the largest
    r and at each step; and (``every_c``, a sweep store), for every c_r, the end-to-end change of
    the l_r-mean lambda."""
    point, boot = best
    out = {"claim": "lambda falls with r for all four methods",
           "measure": "best-over-c_r lambda averaged over l_r (Figure 5): change from the smallest to "
                      "the largest r, and at each step of r", "methods": {}}
    signs = []
    for a, alg in enumerate(sl.algs):
        c_p, c_b = _nanmean(point[a], 1), _nanmean(boot[:, a], 2)  # [R], [B, R]
        end = interval(c_p[-1] - c_p[0], c_b[:, -1] - c_b[:, 0])
        steps = [interval(c_p[k + 1] - c_p[k], c_b[:, k + 1] - c_b[:, k]) for k in range(len(c_p) - 1)]
        holds = sign(end) < 0 and not any(sign(s) > 0 for s in steps)
        signs.append(None if not np.isfinite(end["lo"]) else (1 if holds else (-1 if sign(end) > 0 else 0)))
        out["methods"][alg] = m = {
            "end_to_end": end, "steps": steps,
            "steps_rising_beyond_noise": int(sum(sign(s) > 0 for s in steps)),
            "steps_falling_beyond_noise": int(sum(sign(s) < 0 for s in steps)),
            "holds": bool(holds)}
        if every_c:
            lam = sl.metric("lam")[a]  # [R, L, C, Z]
            per_c = lam.mean(-1)  # [R, L, C] seed mean
            rs = resampled_mean(lam, w)  # [B, R, L, C]
            e_p = _nanmean(per_c[-1], 0) - _nanmean(per_c[0], 0)  # [C]
            e_b = _nanmean(rs[:, -1], 1) - _nanmean(rs[:, 0], 1)  # [B, C]
            falls = [sign(interval(e_p[c], e_b[:, c])) for c in range(len(e_p))]
            m["share_of_c_r_falling_beyond_noise"] = float(np.mean([f < 0 for f in falls]))
            m["share_of_c_r_rising_beyond_noise"] = float(np.mean([f > 0 for f in falls]))
    out["verdict"] = verdict(signs)
    return out


def _by_r(x: np.ndarray, w: np.ndarray):
    """Mean of a per-run quantity ``x [R, L, C, Z]`` (a 0/1 flag gives a share of runs) over l_r,
    c_r and seeds, per r: point [R] and resamples [B, R]; NaN cells (not done) are left out."""
    return _nanmean(x.mean(-1), (1, 2)), _nanmean(resampled_mean(x, w), (2, 3))


def _at(x: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """``x [..., C, Z]`` at the c_r index ``idx [...]`` of each cell: [..., Z]."""
    return np.take_along_axis(x, idx[..., None, None], axis=-2)[..., 0, :]


def _at_best(x: np.ndarray, lam: np.ndarray) -> np.ndarray:
    """``x [R, L, C, Z]`` at each cell's best c_r (by seed-mean lambda): [R, L, Z]."""
    mean = lam.mean(-1)
    return _at(x, np.argmax(np.where(np.isfinite(mean), mean, -np.inf), axis=-1))


def _trend(flag, w, name: str) -> dict:
    """Per-r shares of a run property with intervals and the largest-minus-smallest-r change."""
    p, b = _by_r(flag, w)
    return {f"{name}_vs_r": [interval(p[r], b[:, r]) for r in range(len(p))],
            f"{name}_change_largest_minus_smallest_r": interval(p[-1] - p[0], b[:, -1] - b[:, 0])}


def claim_cbc_deadlock(sl: Slice, w) -> dict:
    """CBC deadlocks at large r: the share of stalled runs (mean speed < STALL v0) rises with r."""
    if "cbc" not in sl.algs:
        return {"verdict": "not in this grid"}
    a = sl.algs.index("cbc")
    speed, lam, brakes = sl.metric("speed")[a], sl.metric("lam")[a], sl.metric("brakes")[a]
    stalled = np.where(np.isfinite(speed), (speed < STALL * sl.v0).astype(float), np.nan)
    out = {"claim": "CBC deadlocks (agents stop in a clump) at large r",
           "measure": (f"share of CBC runs whose mean speed over the window is below {STALL} v0: it "
                       "rises from the smallest to the largest r, and is above one half at the largest r"),
           **_trend(stalled, w, "stalled")}
    best_stalled = _at_best(stalled, lam)[:, :, None, :]
    t = _trend(best_stalled, w, "stalled_at_best_c_r")
    out.update(t)
    p, b = _by_r(speed / sl.v0, w)
    out["speed_over_v0_vs_r"] = [interval(p[r], b[:, r]) for r in range(len(p))]
    by_c_p, by_c_b = _nanmean(stalled.mean(-1), (0, 1)), _nanmean(resampled_mean(stalled, w), (1, 2))  # [C]
    out["c_r"] = [float(c) for c in sl.caut[a]]
    out["stalled_vs_c_r"] = [interval(by_c_p[c], by_c_b[:, c]) for c in range(len(by_c_p))]
    dt = np.asarray(sl.ds["dt"].sel(algorithm="cbc").values, float)  # [R]
    agent_steps = sl.n * np.round(float(sl.ds["t_end"].sel(algorithm="cbc")) / dt)
    p, b = _by_r(brakes / agent_steps[:, None, None, None], w)
    out["braking_share_of_agent_steps_vs_r"] = [interval(p[r], b[:, r]) for r in range(len(p))]
    if "orca" in sl.algs:
        o = sl.algs.index("orca")
        so = sl.metric("speed")[o]
        p, b = _by_r(np.where(np.isfinite(so), (so < STALL * sl.v0).astype(float), np.nan), w)
        out["orca_stalled_vs_r"] = [interval(p[r], b[:, r]) for r in range(len(p))]
    change = out["stalled_change_largest_minus_smallest_r"]
    most = out["stalled_vs_r"][-1]  # "most agents deadlock": stalled runs the majority at the largest r
    common = None if not np.isfinite(most["lo"]) else (1 if most["lo"] > 0.5 else (-1 if most["hi"] < 0.5 else 0))
    out["stalled_majority_at_largest_r"] = common
    out["verdict"] = verdict([change, common])
    out["verdict_at_best_c_r"] = verdict([t["stalled_at_best_c_r_change_largest_minus_smallest_r"]])
    return out


def claim_orca_flock(sl: Slice, w) -> dict:
    """ORCA forms flocks at large r: runs that keep moving but not around a ring become more common."""
    if "orca" not in sl.algs:
        return {"verdict": "not in this grid"}
    a = sl.algs.index("orca")
    speed, tau, lam = sl.metric("speed")[a], sl.metric("tangentness")[a], sl.metric("lam")[a]
    flock = (speed > FLOCK["speed"] * sl.v0) & (tau > FLOCK["tangentness"]) & (lam < FLOCK["lam"])
    flock = np.where(np.isfinite(speed), flock.astype(float), np.nan)
    out = {"claim": "ORCA keeps agents moving but in an unplanned flock instead of a ring at large r",
           "measure": (f"share of ORCA runs with mean speed > {FLOCK['speed']} v0, tangentness > "
                       f"{FLOCK['tangentness']} and lambda < {FLOCK['lam']}"),
           **_trend(flock, w, "flock")}
    t = _trend(_at_best(flock, lam)[:, :, None, :], w, "flock_at_best_c_r")
    out.update(t)
    p, b = _by_r(speed / sl.v0, w)
    out["speed_over_v0_vs_r"] = [interval(p[r], b[:, r]) for r in range(len(p))]
    moving = out["speed_over_v0_vs_r"][-1]
    keeps_moving = None if not np.isfinite(moving["lo"]) else (1 if moving["lo"] > FLOCK["speed"] else 0)
    out["verdict"] = verdict([out["flock_change_largest_minus_smallest_r"], keeps_moving])
    out["verdict_at_best_c_r"] = verdict([t["flock_at_best_c_r_change_largest_minus_smallest_r"]])
    return out


def rise_then_fall(m: np.ndarray) -> np.ndarray:
    """For curves ``m [..., M]`` over increasing N: max over interior N of min(rise from the first N,
    fall to the last N); > 0 exactly when some interior N beats both ends."""
    inner = m[..., 1:-1]
    return np.max(np.minimum(inner - m[..., :1], inner - m[..., -1:]), axis=-1)


def claim_rise_fall_with_n(ds, w, radius=0.15, sensing=1.0) -> dict:
    """lambda first rises then falls with N for many c_r (Figure 7), per method with an N sweep."""
    ri = storeview.nearest(ds["radius"].values, radius)
    li = storeview.nearest(ds["sensing"].values, sensing)
    algs = storeview.n_sweep_algorithms(ds, ri, li)
    out = {"claim": "for many c_r, lambda first rises then falls with N",
           "measure": ("per c_r, max over interior N of min(lambda(N) - lambda(N_min), lambda(N) - "
                       f"lambda(N_max)); 'many' = at least {MANY:.0%} of the c_r values beyond the noise"),
           "radius": float(ds["radius"].values[ri]), "sensing": float(ds["sensing"].values[li]),
           "methods": {}}
    signs = []
    for alg in algs:
        missing, outside = storeview.cell_state(ds, alg, ("n_agents",), radius=ri, sensing=li)
        keep = ~(missing | outside)
        ns = np.asarray(ds["n_agents"].values, int)[keep]
        if missing.any() or keep.sum() < 3:  # the whole N sweep, and an interior N needs three
            out["methods"][alg] = {"N": ns.tolist(), "computed": False}
            signs.append(None)
            continue
        lam = ds["lam"].sel(algorithm=alg).isel(radius=ri, sensing=li)
        a = np.array(lam.transpose("caut_index", "n_agents", "seed").values, float)[:, keep]  # [C, M, Z]
        p, b = rise_then_fall(a.mean(-1)), rise_then_fall(resampled_mean(a, w))  # [C], [B, C]
        ivs = [interval(p[c], b[:, c]) for c in range(len(p))]
        n_yes = int(sum(sign(iv) > 0 for iv in ivs))
        best_p, best_b, _ = best_lambda(np.swapaxes(a, 0, 1), w)  # over c_r, per N
        mean_c = a.mean(-1).mean(0)
        n_no = int(sum(sign(iv) < 0 for iv in ivs))
        signs.append(1 if n_yes >= MANY * len(p) else (-1 if n_no > (1 - MANY) * len(p) else 0))
        out["methods"][alg] = {
            "N": ns.tolist(), "computed": True, "c_r": [float(c) for c in ds["cautiousness"].sel(algorithm=alg).values],
            "rise_fall_per_c_r": ivs, "c_r_rise_then_fall_beyond_noise": n_yes,
            "c_r_no_interior_peak_beyond_noise": n_no,
            "c_r_rise_then_fall_point_estimate": int((p > 0).sum()), "c_r_count": len(p),
            "best_lam_vs_N": [interval(best_p[k], best_b[:, k]) for k in range(len(ns))],
            "mean_over_c_r_vs_N": [float(v) for v in mean_c]}
    out["verdict"] = verdict(signs) if algs else "not in this grid"
    return out


# ----------------------------------------------------------------------------------------------
# the whole analysis

def run_lengths(ds) -> dict:
    return {str(a): {"t_end": float(t), "window": float(wd)}
            for a, t, wd in zip(ds["algorithm"].values, ds["t_end"].values, ds["window"].values)}


def progress(ds) -> dict:
    """Cells selected and done, and the compute time the store records."""
    sel = np.asarray(ds["selected"].values, bool) if "selected" in ds.variables else None
    done = np.asarray(ds["done"].values, bool)
    sel = np.ones_like(done) if sel is None else sel
    ts = np.asarray(ds["task_seconds"].values, float) if "task_seconds" in ds.variables else None
    out = {"cells_selected": int(sel.sum()), "cells_done": int((done & sel).sum()),
           "complete": bool((done | ~sel).all()),
           "simulations_done": int((done & sel).sum() * ds.sizes["caut_index"] * ds.sizes["seed"])}
    if ts is not None:
        out["task_seconds_sum"] = float(np.nansum(ts[done & sel]))
    sessions = ds.attrs.get("sessions") or []
    out["sessions"] = sessions
    finished = [s for s in sessions if "finished" in s and "started" in s]
    out["wall_seconds_of_sessions"] = float(sum(s["finished"] - s["started"] for s in finished))
    return out


def analyse(store, *, boot: int = 2000, seed: int = 0) -> dict:
    """Every number the report quotes, as a JSON-ready dict (see the module docstring)."""
    ds = storeview.open_store(store)
    if storeview.store_kind(ds) != "sweep":
        from .errors import ConfigError

        raise ConfigError(f"store: {store} is not a sweep store")
    n = main_n(ds)
    sl = Slice(ds, n)
    w = seed_weights(ds.sizes["seed"], boot, seed)
    fig5, best, held = figure5(sl, w)
    out = {"store": str(store), "grid": ds.attrs.get("grid_name"), "n_agents": n,
           "radius": sl.radius.tolist(), "sensing": sl.sensing.tolist(), "seeds": int(ds.sizes["seed"]),
           "c_r_values": int(ds.sizes["caut_index"]), "bootstrap": {"resamples": boot, "seed": seed},
           "run_lengths": run_lengths(ds), "progress": progress(ds),
           "best_lambda": fig5,
           "claims": {"beat": claim_beat(sl, best, held, w),
                      "falls_with_r": claim_falls_with_r(sl, best, w),
                      "cbc_deadlock": claim_cbc_deadlock(sl, w),
                      "orca_flock": claim_orca_flock(sl, w),
                      "rise_fall_with_n": claim_rise_fall_with_n(ds, w)},
           "collisions_per_run": {a: float(_nanmean(sl.metric("collisions")[k], None))
                                  for k, a in enumerate(sl.algs)},
           "collisions_in_window_per_run": {a: float(_nanmean(sl.metric("collisions_window")[k], None))
                                            for k, a in enumerate(sl.algs)}}
    if "cbc" in sl.algs and "fallbacks" in ds.data_vars:
        out["fallbacks_per_cbc_run"] = float(_nanmean(sl.metric("fallbacks")[sl.algs.index("cbc")], None))
    out["labels"] = {a: storeview.label(a, ds) for a in sl.algs}  # plug-ins too (their store record)
    return out


def compare_tune(store, tune_store) -> dict:
    """The tuner against the exhaustive sweep on seeds the tuner never saw.

    The tune store ran the grid's first K seeds only (its attribute ``tuning_seeds``; K must leave
    seeds over). For every cell both selected and tuned, the exhaustive choice is the c_r with the
    best mean lambda over the same K seeds; both choices are scored by their mean lambda over the
    held-out seeds (the sweep's values there): regret = exhaustive minus tuner (tiring.tuning.heldout's
    score, for a real tune store). Also, for contrast, the old same-seed gap: the exhaustive
    maximum over the tuning seeds' means minus the tuning-seed mean at the tuner's c_r."""
    from .errors import ConfigError

    ds = storeview.open_store(store)
    tu = storeview.open_store(tune_store)
    Z = ds.sizes["seed"]
    k = int(tu.attrs.get("tuning_seeds", Z))
    if k >= Z:
        raise ConfigError(f"tune store: {tune_store!r} was tuned on all {Z} seeds; nothing is held "
                          f"out (tune with --tuning-seeds K < {Z})")
    lam = ds["lam"].values  # [A, M, R, L, C, Z]
    tuning, held = lam[..., :k].mean(axis=-1), lam[..., k:].mean(axis=-1)  # [A, M, R, L, C]
    sel = np.asarray(tu["done"].values, bool) & np.asarray(ds["selected"].values, bool)
    cells = np.argwhere(sel)
    ex = tuning.argmax(axis=-1)[sel]  # [cells]
    tuned = tu["best_caut_index"].values[sel].astype(np.int64)
    h, t = held[sel], tuning[sel]
    i = np.arange(len(cells))
    regret = h[i, ex] - h[i, tuned]
    same_seed = t[i, ex] - t[i, tuned]
    sims = float(tu["simulations"].values[sel].sum())
    exhaustive = float(sel.sum() * ds.sizes["caut_index"] * k)
    caut = ds["cautiousness"].values
    worst = []
    for j in np.argsort(-regret)[:5]:
        a, m, r, l = cells[j]
        worst.append({"algorithm": str(ds["algorithm"].values[a]), "n_agents": int(ds["n_agents"].values[m]),
                      "radius": float(ds["radius"].values[r]), "sensing": float(ds["sensing"].values[l]),
                      "regret": float(regret[j]), "tuned_c_r": float(caut[a, tuned[j]]),
                      "exhaustive_c_r": float(caut[a, ex[j]]),
                      "tuned_seeds_run": int(tu["best_seeds"].values[a, m, r, l])})
    seeds = [int(x) for x in ds["seed"].values]
    return {"cells": int(sel.sum()), "tuning_seeds": seeds[:k], "held_out_seeds": seeds[k:],
            "within_0_02": float(np.mean(regret <= 0.02)),
            "regret_quantiles": {q: float(np.quantile(regret, q)) for q in (0.5, 0.9, 0.95, 0.99, 1.0)},
            "mean_regret": float(regret.mean()), "same_choice": float(np.mean(tuned == ex)),
            "same_seed_within_0_02": float(np.mean(same_seed <= 0.02)),
            "simulations": sims, "exhaustive_simulations": exhaustive, "budget": sims / exhaustive,
            "regret": [float(x) for x in regret], "worst": worst}


# ----------------------------------------------------------------------------------------------
# a tune store: every quantity at the tuned c_r

def _seed_mean(x: np.ndarray, w: np.ndarray):
    """Mean over the seeds run of ``x [..., Zt]`` (NaN: not run) and its resamples under ``w [B,
    Zt]``, each a weighted mean over the seeds run ([...], [B, ...]); NaN where none was run."""
    run = np.isfinite(x)
    point = _nanmean(x, -1)
    num = np.einsum("...z,bz->b...", np.where(run, x, 0.0), w)
    den = np.einsum("...z,bz->b...", run.astype(float), w)
    with np.errstate(invalid="ignore", divide="ignore"):
        return point, np.where(den > 0, num / np.where(den > 0, den, 1), np.nan)


def _share_by_r(flag: np.ndarray, w: np.ndarray, name: str) -> dict:
    """``_trend`` for one method's per-run flag at the tuned c_r, ``flag [R, L, Zt]`` (NaN: not
    run): per r the share over the l_r cells (each cell its seeds' mean) and its change from the
    smallest to the largest r."""
    p, b = _seed_mean(flag, w)  # [R, L], [B, R, L]
    p, b = _nanmean(p, 1), _nanmean(b, 2)
    return {f"{name}_vs_r": [interval(p[r], b[:, r]) for r in range(len(p))],
            f"{name}_change_largest_minus_smallest_r": interval(p[-1] - p[0], b[:, -1] - b[:, 0])}


def claims_at_tuned(sl: "TunedSlice", best, w) -> dict:
    """The claims' parts that read each cell only at its tuned c_r (a tune store's): ``best`` =
    (point [A, R, L], resamples [B, A, R, L]) of lambda there. CBC's share of stalled runs and
    ORCA's share of flocks at the tuned c_r against r, as ``analyse``'s ``..._at_best_c_r``."""
    out = {"beat": claim_beat(sl, best, None, w),
           "falls_with_r": claim_falls_with_r(sl, best, w, every_c=False)}
    speed = _at(sl.metric("speed"), sl.choice)
    if "cbc" in sl.algs:
        a = sl.algs.index("cbc")
        s = speed[a]
        stalled = np.where(np.isfinite(s), (s < STALL * sl.v0).astype(float), np.nan)
        t = _share_by_r(stalled, w, "stalled_at_best_c_r")
        speed_r = _share_by_r(s / sl.v0, w, "speed")["speed_vs_r"]
        out["cbc_deadlock"] = {**t, "speed_over_v0_at_best_c_r_vs_r": speed_r,
                               "verdict_at_best_c_r": verdict([t["stalled_at_best_c_r_change_largest_minus_smallest_r"]])}
    else:
        out["cbc_deadlock"] = {"verdict_at_best_c_r": "not in this grid"}
    if "orca" in sl.algs:
        a = sl.algs.index("orca")
        s, tau = speed[a], _at(sl.metric("tangentness"), sl.choice)[a]
        lam = _at(sl.metric("lam"), sl.choice)[a]
        flock = (s > FLOCK["speed"] * sl.v0) & (tau > FLOCK["tangentness"]) & (lam < FLOCK["lam"])
        flock = np.where(np.isfinite(s), flock.astype(float), np.nan)
        t = _share_by_r(flock, w, "flock_at_best_c_r")
        out["orca_flock"] = {**t, "verdict_at_best_c_r": verdict([t["flock_at_best_c_r_change_largest_minus_smallest_r"]])}
    else:
        out["orca_flock"] = {"verdict_at_best_c_r": "not in this grid"}
    return out


def tuned_vs_n(ds, w, radius=0.15, sensing=1.0) -> dict:
    """Figure 7 from a tune store: per method with an N sweep at the (r, l_r) nearest (radius,
    sensing), lambda at each N's tuned c_r against N, and whether it rises then falls
    (``rise_then_fall`` of that curve, with its interval)."""
    ri = storeview.nearest(ds["radius"].values, radius)
    li = storeview.nearest(ds["sensing"].values, sensing)
    Zt = int(ds.attrs.get("tuning_seeds", ds.sizes["seed"]))
    out = {"radius": float(ds["radius"].values[ri]), "sensing": float(ds["sensing"].values[li]), "methods": {}}
    for alg in storeview.n_sweep_algorithms(ds, ri, li):
        missing, outside = storeview.cell_state(ds, alg, ("n_agents",), radius=ri, sensing=li)
        keep = ~(missing | outside)
        ns = np.asarray(ds["n_agents"].values, int)[keep]
        if missing.any() or keep.sum() < 3:
            out["methods"][alg] = {"N": ns.tolist(), "computed": False}
            continue
        lam = ds["lam_eval"].sel(algorithm=alg).isel(radius=ri, sensing=li)
        lam = np.array(lam.transpose("n_agents", "caut_index", "seed").values, float)[keep, :, :Zt]  # [M, C, Zt]
        idx = np.array(ds["best_caut_index"].sel(algorithm=alg).isel(radius=ri, sensing=li).values)[keep].astype(np.int64)
        p, b = _seed_mean(_at(lam, idx), w)  # [M], [B, M]
        caut = ds["cautiousness"].sel(algorithm=alg).values
        out["methods"][alg] = {
            "N": ns.tolist(), "computed": True, "tuned_c_r": [float(caut[i]) for i in idx],
            "lam_at_tuned_c_r_vs_N": [interval(p[k], b[:, k]) for k in range(len(ns))],
            "rise_then_fall": interval(float(rise_then_fall(p[None])[0]), rise_then_fall(b))}
    return out


def analyse_tuned(store, *, boot: int = 2000, seed: int = 0) -> dict:
    """The numbers ``analyse`` gives for a sweep store that a tune store can give: every quantity
    read at each cell's tuned c_r (the tuner's answer) on the tuning seeds the tuner ran there (an
    answer run on fewer seeds counts with those; one never run is left out; both are counted).

    Left out: the claims' parts over every c_r (shares of all runs, "for many c_r"), which need
    the exhaustive sweep, and the leave-one-seed-out values. The tuned c_r stays fixed in the
    resamples (a sweep's analysis re-picks its best c_r in each), so an interval holds the seed
    noise of the value at the choice, not that of the choice."""
    from .errors import ConfigError

    ds = storeview.open_store(store)
    if storeview.store_kind(ds) != "tune":
        raise ConfigError(f"store: {store} is not a tune store")
    if "speed_eval" not in ds.data_vars:
        raise ConfigError(f"store: {store} holds lambda only (a tune store made before tiring kept "
                          "every metric of the tuner's simulations); tune it again to analyse it")
    n = main_n(ds)
    sl = TunedSlice(ds, n)
    w = seed_weights(sl.tuning_seeds, boot, seed)
    lam = _at(sl.metric("lam"), sl.choice)  # [A, R, L, Zt]: NaN at the seeds not run there (an
    # answer is often a value run on fewer than every tuning seed: the surrogate put it first)
    point, bs = _seed_mean(lam, w)  # NaN where not done or the answer never run
    curve_p, curve_b = _nanmean(point, 2), _nanmean(bs, 3)
    avg_p, avg_b = _nanmean(point, (1, 2)), _nanmean(bs, (2, 3))
    best = {"cells": _cell_table(sl, point, bs, sl.choice), "vs_r": {}, "average": {}}
    for a, alg in enumerate(sl.algs):
        best["vs_r"][alg] = [interval(curve_p[a, r], curve_b[:, a, r]) for r in range(len(sl.radius))]
        best["average"][alg] = interval(avg_p[a], avg_b[:, a])
    sims = np.asarray(ds["simulations"].values, float)
    selected = np.asarray(ds["selected"].values, bool)
    done = np.asarray(ds["done"].values, bool) & selected
    return {"store": str(store), "grid": ds.attrs.get("grid_name"), "kind": "tune", "n_agents": n,
            "radius": sl.radius.tolist(), "sensing": sl.sensing.tolist(), "tuning_seeds": sl.tuning_seeds,
            "c_r_values": int(ds.sizes["caut_index"]), "budget": ds.attrs.get("budget"),
            "bootstrap": {"resamples": boot, "seed": seed}, "run_lengths": run_lengths(ds),
            "progress": {"cells_selected": int(selected.sum()),
                         "cells_done": int(done.sum()), "complete": bool(done.sum() == selected.sum()),
                         "simulations": int(np.nansum(sims[done])),  # the search's
                         "confirmation_simulations": int(np.isfinite(ds["lam_eval"].values[done]).sum()
                                                         - np.nansum(sims[done])),
                         "answers_run_on_fewer_seeds": int(np.sum(sl.cells & ~np.isfinite(lam).all(-1))),
                         "answers_never_run": int(np.sum(sl.cells & ~np.isfinite(point)))},
            "best_lambda": best, "claims": {**claims_at_tuned(sl, (point, bs), w),
                                            "rise_fall_with_n": tuned_vs_n(ds, w)},
            "labels": {a: storeview.label(a, ds) for a in sl.algs}}
