"""The tuner on synthetic landscapes at the paper's resolution, with the truth known (issue 24).

    python benchmarks/tuner_synthetic.py [--landscapes 40] [--splits 2] [--budget 0.05] [--screen S]

Four cells (2 x 2, as tuner-ref's r x l_r) x 100 c_r x 10 seeds, tuned on 5 seeds and judged on
the other 5, as ``tiring tune --replay`` does. Two kinds of landscape:
- ``plateau``: potential-like, a wide plateau near 0.6 with a gentle trend, 0 at c_r index 0, per-seed
  spread 0.045;
- ``jagged``: cbc-like, a broad bump (0.15 to 0.6) and 0-3 narrow peaks (0.5-2% of the range wide,
  up to 0.35 high), per-seed spread 0.2.
The per-seed noise is correlated along c_r on one seed (AR(1), 0.3), as common initial headings make it.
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
    return truth, np.clip(truth[:, :, None] + sd * e, 0, 1)


def figure5(regret: np.ndarray) -> list:
    """|mean regret| over each r's two l_r cells (COORDS order)."""
    return [abs(regret[[0, 1]].mean()), abs(regret[[2, 3]].mean())]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--landscapes", type=int, default=40)
    ap.add_argument("--splits", type=int, default=2)
    ap.add_argument("--budget", type=float, default=0.05)
    ap.add_argument("--screen", type=int, default=None)
    a = ap.parse_args(argv)
    k = 5
    for kind in ("plateau", "jagged"):
        rng = np.random.default_rng(123)
        gap, reg, fig, oreg, ofig, egap = [], [], [], [], [], []
        for _ in range(a.landscapes):
            truth, table = landscape(rng, kind)
            K, C, Z = table.shape
            s = method.setting_for(C, k, a.budget)
            if a.screen is not None:
                s = dataclasses.replace(s, screen=a.screen)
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
