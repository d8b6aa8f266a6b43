"""The tuner's method: one surrogate of lambda over every cell of an algorithm and its cautiousness
values, and seeds spent where the choice of a cell is still in doubt.

The problem, for one algorithm: K cells (each an (N, r, l_r) of the grid, at integer grid
positions ``coords [K, D]``), C cautiousness values (indices c on the method's linear or log
scale) and Z tuning seeds. ``ev [K, C, Z]`` holds lambda for every (cell, c, seed) run so far, NaN
elsewhere. A value c of a cell is always run on a prefix of the seeds (seed 0, then 1, ...), so
values are compared on common seeds (the same initial headings).

What a cell's answer should be is the exhaustive sweep's: the c with the best mean over all Z
tuning seeds. The method estimates that mean for every (cell, c) (``estimates``):

- the *surrogate* mu [K, C]: a kernel average (Gaussian in grid steps, over cells and over c) of
  every evaluation of the algorithm so far; its two bandwidths are chosen among a few by
  leave-one-out prediction of the measured (cell, c) means, so a densely sampled algorithm gets
  local averages and a sparsely sampled one wide ones; on a grid finer than 24 c_r values (the
  paper's 100) the c bandwidths are tried both in index steps and in steps of a 24-value grid,
  since neighbouring values there are close and a wide average may predict better (version 4;
  on 24 values or fewer the method is version 3's, choice for choice);
- a value's true mean is its seeds' mean shrunk toward the surrogate, theta = (n ybar + w mu) /
  (n + w) after n seeds (w pseudo-seeds); the mean over all Z seeds is then (n ybar + (Z - n)
  theta) / Z, known exactly once all Z seeds are run, with a variance from the pooled per-seed
  spread for the Z - n seeds still unknown.

One round, for every cell still open (``round_requests``):

1. round 0, the *screen*: ``screen`` values spread evenly over the index range, on seed 0 (half
   of a cell's share of the budget, at most 6 values, or 12 on a grid finer than 24 values:
   ``setting_for``, version 6); in
   every other cell (a checkerboard over the grid) the lowest value and the midpoints between
   those, so that neighbouring cells screen different values and the surrogate sees twice as many. A cell whose screened
   values all give the same lambda is flat (c_r has no effect there, e.g. l_r = 0) and closes.
2. later rounds, *leader, then challenger*: the leader is the value with the best estimate; it
   runs its next seed until it has every seed (its mean over the tuning seeds, the quantity the
   exhaustive sweep picks by, is then known exactly). After that the challenger does: the value
   not yet run on every seed with the best upper bound (estimate + ``kappa`` standard
   deviations), a value never run included (its estimate is the surrogate's); a challenger whose
   estimate overtakes becomes the leader. A cell closes when no value beats its leader with
   probability ``stop`` or more (normal approximation), or when nothing is left to run.

Each round's requests are ordered by that probability (the most doubtful cell first), so when the
algorithm's cap of ``cap`` simulations cuts a round, the seeds go where the choice is least sure;
the remaining cells close on what they have. A cell's answer is the value with the best estimate,
which may be a value it never ran when the surrogate puts it above everything run.

Everything here is a pure function of ``ev``: ``next_requests`` replays the rounds from an empty
table, each round seeing only the evaluations requested before it, so an interrupted tune resumes
with exactly the requests (and the answers) of an uninterrupted one; ``Rounds`` follows a running
search without replaying the rounds already complete.
"""
from __future__ import annotations

from dataclasses import dataclass, asdict

import numpy as np
from scipy.special import ndtr


@dataclass(frozen=True)
class Setting:
    version: int = 6  # of the method's rules: a store tuned by other rules is not resumed
    screen: int = 6  # values spread over the index range, on seed 0 (setting_for: see there)
    stagger: bool = True  # every other cell screens the midpoints (see screen_values)
    weight: float = 1.5  # pseudo-seeds of the surrogate in a value's estimate of its true mean
    kappa: float = 1.0  # standard deviations in the challenger's upper bound
    stop: float = 0.02  # a cell closes when no value beats its leader with this probability
    sd_prior: float = 0.15  # per-seed standard deviation of lambda before any is measured
    prior_weight: float = 4.0  # pseudo-observations of sd_prior in the pooled spread
    cell_bandwidths: tuple = (0.3, 0.5, 0.7, 1.0, 1.5)  # surrogate bandwidths tried, grid steps
    caut_bandwidths: tuple = (0.5, 1.0, 1.5, 2.5, 4.0)  # over cells and over c index
    caut_reference: int = 24  # the c_r count caut_bandwidths was chosen on (quick's)
    caut_scaled: str = "both"  # on a finer grid also those widths in its steps (caut_bandwidths)

    def as_dict(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}


def setting_for(C: int, Z: int, budget: float) -> Setting:
    """The default setting for C values and Z seeds. The screen takes half of a cell's share of
    the budget (``budget * C * Z``, at least 2 values), at most 6 values on a grid of up to
    ``caut_reference`` (24) values and at most 12 on a finer one: there the two screens of the
    checkerboard together cover a 24-value grid, the resolution the surrogate's bandwidths were
    chosen on. Version 4 screened at most 6 values at any resolution, which at the paper's 100 c_r
    left a narrow optimum between screened values; version 5 took half the share without a cap
    (25 values at 10%), which left too little for the seeds of the leaders. On grids of up to 24
    values every version from 4 on screens the same."""
    cap = Setting.screen if C <= Setting.caut_reference else Setting.caut_reference // 2
    return Setting(screen=int(min(cap, C, max(2, budget * C * Z // 2))))


def depth(ev: np.ndarray) -> np.ndarray:
    """Seeds run per (cell, value): the length of its evaluated prefix. [K, C] int."""
    run = ~np.isnan(ev)
    return np.argmin(np.concatenate([run, np.zeros(ev.shape[:2] + (1,), bool)], axis=2), axis=2)


def caut_bandwidths(C: int, s: Setting) -> list[float]:
    """The c bandwidths the surrogate tries, in index steps: ``s.caut_bandwidths``, and on a grid
    finer than ``s.caut_reference`` values also the same widths in steps of the reference grid
    (so that a fine grid can average over as much of the c_r range as a coarse one)."""
    span = (C - 1) / (s.caut_reference - 1)
    if span <= 1 or s.caut_scaled == "off":
        return list(s.caut_bandwidths)
    scaled = [h * span for h in s.caut_bandwidths]
    return scaled if s.caut_scaled == "scaled" else sorted(set(s.caut_bandwidths) | set(scaled))


def surrogate(tot: np.ndarray, n: np.ndarray, coords: np.ndarray, s: Setting) -> np.ndarray:
    """Kernel average of the evaluations: ``tot [K, C]`` (sum of lambda over the seeds run),
    ``n [K, C]`` (seeds run), cells at ``coords [K, D]``. Returns mu [K, C], lambda.

    mu = (Wk tot Wc' + g/2) / (Wk n Wc' + 1/2), with Gaussian weights Wk over the cells' grid
    distance and Wc over the index distance and half a pseudo-seed of the overall mean g; the
    bandwidths are the pair whose leave-one-out prediction of the measured (cell, c) means (each
    from every other (cell, c)) has the least seed-weighted squared error."""
    C = tot.shape[1]
    d2 = np.sum((coords[:, None, :] - coords[None, :, :]) ** 2, axis=2).astype(float)
    dc2 = ((np.arange(C)[:, None] - np.arange(C)[None, :])).astype(float) ** 2
    g = tot.sum() / max(n.sum(), 1.0)
    run = n > 0
    ybar = tot[run] / n[run]
    best, mu = np.inf, None
    for hk in s.cell_bandwidths:
        wk = np.exp(-0.5 * d2 / hk ** 2)
        for hc in caut_bandwidths(C, s):
            wc = np.exp(-0.5 * dc2 / hc ** 2)
            num, den = wk @ tot @ wc.T, wk @ n @ wc.T
            loo = (num - tot + 0.5 * g) / (den - n + 0.5)  # the (cell, c) itself has weight 1
            err = float(np.sum(n[run] * (ybar - loo[run]) ** 2))
            if err < best:
                best, mu = err, (num + 0.5 * g) / (den + 0.5)
    return mu


def estimates(ev: np.ndarray, coords: np.ndarray, s: Setting):
    """The estimated mean over all Z seeds of every (cell, value) and its variance.

    Returns (n [K, C] seeds run, est [K, C], var [K, C]); var is 0 where all Z seeds are run."""
    K, C, Z = ev.shape
    n = depth(ev).astype(float)
    y = np.where(np.isnan(ev), 0.0, ev)
    tot = y.sum(axis=2)
    ybar = tot / np.maximum(n, 1.0)
    resid = np.where(np.isnan(ev), 0.0, y - ybar[:, :, None])
    ss, dof = float(np.sum(resid ** 2)), float(np.sum(np.maximum(n - 1, 0)))
    sig2 = (s.prior_weight * s.sd_prior ** 2 + ss) / (s.prior_weight + dof)
    mu = surrogate(tot, n, np.asarray(coords, float), s)
    theta = (tot + s.weight * mu) / (n + s.weight)
    est = (tot + (Z - n) * theta) / Z
    left = (Z - n) / Z
    var = left / Z * sig2 + left ** 2 * sig2 / (n + s.weight)
    return n, est, var


def screen_values(C: int, screen: int, shifted: bool) -> list[int]:
    """The screened indices: ``screen`` evenly spaced over [0, C - 1]; or, shifted, the lowest
    index and ``screen - 1`` midpoints between those (the range's low end stays in every screen:
    for potential and gyro it is c_r = 0, often far better or far worse than any other value)."""
    step = (C - 1) / max(screen - 1, 1)
    if not shifted:
        return sorted({int(round(i * step)) for i in range(min(screen, C))})
    return sorted({0, *(int(round((i + 0.5) * step)) for i in range(min(screen, C) - 1))})


def round_requests(ev: np.ndarray, coords: np.ndarray, s: Setting, rnd: int, open_: np.ndarray) -> list:
    """The requests of round ``rnd`` from ``ev [K, C, Z]`` (only what earlier rounds asked for),
    as (cell, c, seed), the most doubtful cell first; closes cells in ``open_`` [K] bool."""
    K, C, Z = ev.shape
    if rnd == 0:
        parity = np.asarray(coords, np.int64).sum(axis=1) % 2 * s.stagger
        return [(k, c, 0) for k in range(K) for c in screen_values(C, s.screen, bool(parity[k]))]
    n, est, var = estimates(ev, coords, s)
    doubt = []
    for k in np.nonzero(open_)[0]:
        first = ev[k, n[k] > 0, 0]
        if rnd == 1 and len(first) > 1 and np.ptp(first) == 0:
            open_[k] = False
            continue
        lead = int(np.argmax(est[k]))
        spread = np.sqrt(var[k] + var[k, lead])
        beats = np.where(spread > 0, ndtr((est[k] - est[k, lead]) / np.where(spread > 0, spread, 1)), 0)
        beats[lead] = 0
        todo = n[k] < Z
        bound = np.where(todo, est[k] + s.kappa * np.sqrt(var[k]), -np.inf)
        bound[lead] = -np.inf
        ch = int(np.argmax(bound))
        if beats.max() < s.stop or not todo.any():
            open_[k] = False
            continue
        c = lead if todo[lead] else ch
        doubt.append((-float(beats.max()), int(k), c, int(n[k, c])))
    doubt.sort()
    return [(k, c, z) for _, k, c, z in doubt]


class Rounds:
    """The rounds of one algorithm's search, replayed from an empty table and then followed as
    evaluations arrive: ``ev [K, C, Z]`` only ever gains the values a round asked for, so the
    rounds already complete never change and are not replayed again (a whole tune costs each
    round once, not once per round before it)."""

    def __init__(self, shape: tuple):
        self.known = np.zeros(shape, bool)  # [K, C, Z] evaluations the completed rounds asked for
        self.open_ = np.ones(shape[0], bool)  # [K] cells still searched
        self.rnd = 0
        self.want = None  # the requests of round rnd, once planned

    def next(self, ev: np.ndarray, coords, s: Setting, cap: int) -> tuple[list, np.ndarray]:
        """(missing, open_): the evaluations still missing from the first round that is not
        complete, as [(cell, c, seed)] ([] when the search has ended), and which cells that round
        still searches ([K] bool)."""
        while True:  # ends: every round asks for at least one new evaluation
            if self.want is None:
                seen = np.where(self.known, ev, np.nan)
                room = cap - int(self.known.sum())
                self.want = round_requests(seen, coords, s, self.rnd, self.open_)[: max(room, 0)]
            if not self.want:
                self.open_[:] = False
                return [], self.open_.copy()
            missing = [q for q in self.want if np.isnan(ev[q])]
            if missing:
                return missing, self.open_.copy()
            for q in self.want:
                self.known[q] = True
            self.rnd, self.want = self.rnd + 1, None


def next_requests(ev: np.ndarray, coords, s: Setting, cap: int) -> tuple[list, np.ndarray]:
    """The rounds replayed on ``ev [K, C, Z]`` from an empty table (``Rounds.next``): what an
    interrupted tune resumes with."""
    return Rounds(ev.shape).next(ev, coords, s, cap)


def answers(ev: np.ndarray, coords, s: Setting) -> tuple[np.ndarray, np.ndarray]:
    """Each cell's chosen index (the best estimate) and that estimate: ([K] int, [K] float)."""
    _, est, _ = estimates(ev, coords, s)
    best = np.argmax(est, axis=1)
    return best.astype(np.int64), est[np.arange(len(best)), best]
