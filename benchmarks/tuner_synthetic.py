"""The tuner on synthetic landscapes at the paper's resolution, with the truth known (issue 24).

    python benchmarks/tuner_synthetic.py [--landscapes 40] [--splits 2] [--budget 0.05] [--screen S]
        [--kinds plateau,jagged,bimodal] [--set FIELD=VALUE ...]

Four cells (2 x 2, as tuner-ref's r x l_r) x 100 c_r x 10 seeds, tuned on 5 seeds and judged on
the other 5, as ``tiring tune --replay`` does. Two kinds of landscape:
- ``plateau``: potential-like, a wide plateau near 0.6 with a gentle trend, 0 at c_r index 0, per-seed
  spread 0.045;
- ``jagged``: cbc-like, a broad bump (0.15 to 0.6) and 0-3 narrow peaks (0.5-2% of the range wide,
  up to 0.35 high), per-seed spread 0.2.
The per-seed noise is correlated along c_r on one seed (AR(1), 0.3), as common initial headings make it.
- ``bimodal``: cbc as tuner-ref's first cbc cell shows it (r = 0.08, l_r = 0.5): a run either forms
  a ring (lambda about 0.75) or deadlocks (about 0.02), nothing between, and a seed that deadlocks
  at one c_r tends to deadlock at its neighbours. The chance of a ring rises with c_r to a cliff
  (from about 0.8 to 0.35 within 2% of the range; placed at 40-85% of it), with per-c_r offsets
  (a jagged true curve); a seed's easiness is a latent N(0, 1) shared by every c_r of a cell
  (logit slope 1.5), plus AR(1) noise along c_r. The truth is the expectation over seeds.
Printed per kind: the tuner's mean gap to the true best c_r; its held-out regret against the
exhaustive choice (mean / p95) and Figure 5 error (|mean regret| over each r's two l_r); the same
regret and Figure 5 error for the *oracle* that picks the true best c_r (the floor that held-out
noise alone sets); and the exhaustive choice's own gap to the truth. ``--screen`` overrides the
screen (6 reproduces method version 4 at 100 c_r; version 6 screens half a cell's share, at
most 12 there).
"""
from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
import sys

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tiring.tuning import driver, method  # noqa: E402

COORDS = np.array([(0, 0), (0, 1), (1, 0), (1, 1)])


def landscape(rng, kind: str, C: int = 100, Z: int = 10):
    """(truth [4, C], table [4, C, Z]) of one synthetic algorithm."""
    x = np.linspace(0, 1, C)
    truth = np.empty((len(COORDS), C))
    centre = rng.uniform(0.15, 0.85)
    peaks = [(rng.uniform(0, 1), rng.uniform(0.1, 0.35), rng.uniform(0.005, 0.02))
             for _ in range(rng.integers(0, 4))]
    for k in range(len(COORDS)):
        if kind == "plateau":
            f = 0.6 - 0.15 * (x - centre) ** 2 + 0.03 * np.sin(17 * x + k)
            f[0], f[1], sd = 0.0, 0.3, 0.045
        else:
            f = 0.15 + 0.45 * np.exp(-((x - centre - 0.04 * (k % 2) - 0.02 * (k // 2)) / 0.15) ** 2)
            for c0, h, w in peaks:
                f = f + h * np.exp(-((x - c0 - 0.01 * k) / w) ** 2)
            sd = 0.2
        truth[k] = np.clip(f, 0, 1)
    e = rng.normal(0, 1, (len(COORDS), C, Z))
    for c in range(1, C):
        e[:, c] = 0.3 * e[:, c - 1] + np.sqrt(1 - 0.3 ** 2) * e[:, c]
    if kind == "bimodal":
        return bimodal(rng, x, Z)
    return truth, np.clip(truth[:, :, None] + sd * e, 0, 1)


def bimodal(rng, x: np.ndarray, Z: int):
    """(truth [4, C], table [4, C, Z]) of a ring-or-deadlock landscape (module docstring)."""
    from scipy.special import expit

    C, cliff = len(x), rng.uniform(0.4, 0.85)
    base = -3.5 + 5.0 * np.clip(x / cliff, 0, 1) - 2.0 * expit((x - cliff) / 0.005)  # logit of a ring
    jag = rng.normal(0, 0.5, C)
    truth, table = np.empty((len(COORDS), C)), np.empty((len(COORDS), C, Z))
    u_mc = rng.normal(0, 1, 4000)
    for k in range(len(COORDS)):
        logit = base + jag + rng.normal(0, 0.2, C) - 0.3 * k
        ring_q = 0.75 + 0.05 * np.sin(9 * x + k)  # lambda of a ring run
        truth[k] = (expit(logit[:, None] + 1.5 * u_mc[None, :]).mean(axis=1) * (ring_q - 0.02) + 0.02)
        u = rng.normal(0, 1, Z)
        e = rng.normal(0, 1, (C, Z))
        for c in range(1, C):
            e[c] = 0.3 * e[c - 1] + np.sqrt(1 - 0.3 ** 2) * e[c]
        ring = rng.uniform(0, 1, (C, Z)) < expit(logit[:, None] + 1.5 * u[None, :] + 0.8 * e)
        table[k] = np.clip(np.where(ring, ring_q[:, None] + rng.normal(0, 0.08, (C, Z)),
                                    0.02 + rng.normal(0, 0.01, (C, Z))), 0, 1)
    return truth, table


def figure5(regret: np.ndarray) -> list:
    """|mean regret| over each r's two l_r cells (COORDS order)."""
    return [abs(regret[[0, 1]].mean()), abs(regret[[2, 3]].mean())]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--landscapes", type=int, default=40)
    ap.add_argument("--splits", type=int, default=2)
    ap.add_argument("--budget", type=float, default=0.05)
    ap.add_argument("--screen", type=int, default=None)
    ap.add_argument("--kinds", default="plateau,jagged")
    ap.add_argument("--set", nargs="*", default=[], metavar="FIELD=VALUE",
                    help="override fields of the method's Setting (e.g. kappa=2 leader_first=True)")
    a = ap.parse_args(argv)
    over = {}
    for item in a.set:
        key, value = item.split("=", 1)
        kind_of = type(getattr(method.Setting(), key))
        over[key] = value == "True" if kind_of is bool else kind_of(value)
    k = 5
    for kind in a.kinds.split(","):
        rng = np.random.default_rng(123)
        gap, reg, fig, oreg, ofig, egap = [], [], [], [], [], []
        for _ in range(a.landscapes):
            truth, table = landscape(rng, kind)
            K, C, Z = table.shape
            s = method.setting_for(C, k, a.budget)
            if a.screen is not None:
                s = dataclasses.replace(s, screen=a.screen)
            s = dataclasses.replace(s, **over)
            i = np.arange(K)
            for split in range(a.splits):
                order = np.arange(Z) if split == 0 else np.random.default_rng(split).permutation(Z)
                tune, held = table[:, :, order[:k]], table[:, :, order[k:]].mean(axis=2)
                ev = np.full(tune.shape, np.nan)
                best, _ = driver.search(driver.Problem(kind, list(range(K)), COORDS), ev,
                                        lambda want: [tune[q] for q in want], s,
                                        int(a.budget * K * C * k))
                ex = tune.mean(axis=2).argmax(axis=1)
                r, o = held[i, ex] - held[i, best], held[i, ex] - held[i, truth.argmax(axis=1)]
                gap.extend(truth.max(axis=1) - truth[i, best])
                egap.extend(truth.max(axis=1) - truth[i, ex])
                reg.extend(r)
                oreg.extend(o)
                fig.extend(figure5(r))
                ofig.extend(figure5(o))
        print(f"{kind:8s} budget {a.budget:g} screen {s.screen}: gap to the truth {np.mean(gap):.4f}; "
              f"regret {np.mean(reg):.4f} / p95 {np.percentile(reg, 95):.3f}, Figure 5 error "
              f"{np.mean(fig):.4f} | oracle: regret {np.mean(oreg):.4f} / p95 "
              f"{np.percentile(oreg, 95):.3f}, Figure 5 error {np.mean(ofig):.4f} | exhaustive "
              f"choice's gap to the truth {np.mean(egap):.4f}", flush=True)


if __name__ == "__main__":
    main()
