"""The tuner's method: racing over the cautiousness values of every cell at once, with candidates
passed between neighbouring cells.

The problem, for one algorithm: K cells (each an (N, r, l_r) of the grid), C cautiousness values
(indices c on the method's linear or log scale) and Z tuning seeds. ``ev [K, C, Z]`` holds lambda
for every (cell, c, seed) run so far, NaN elsewhere. A candidate c of a cell is always run on a
prefix of the seeds (seed 0, then 1, ...), so two candidates are compared on their common seeds
(common random numbers: the same initial headings), the paired comparison of F-Race.

One round, for every cell still open (``round_requests``):

1. *screen* (round 0): ``screen`` values spread evenly over the index range, on seed 0. When the
   screened values span at most ``flat_tol`` (0: exactly the same lambda) the cell is flat (c_r
   has no effect there, e.g. l_r = 0 or a swarm that never rings) and it is closed at once.
2. *propose*: new candidates on seed 0: the leaders of the neighbouring cells (one grid step away
   in N, r or l_r; what the tuner learns in one cell seeds the search in the next), and the
   midpoints around the cell's ``leaders`` best values, the gap halving every round down to one
   index step (refinement between screened values, since lambda(c_r) may have several maxima).
3. *race*: the leader is the best mean among the candidates run on the most seeds. A candidate is
   dropped once it trails the leader, on their common seeds, by more than ``kappa`` standard errors
   of the paired difference (the cell's own spread of differences, shrunk toward the algorithm's
   pooled spread while a cell has few seeds). Survivors behind the leader in seeds catch up; when
   all survivors are level, the ``pool`` best run one more seed.

A cell closes when the race has one survivor and nothing new is proposed, or when all survivors
have every seed. Its answer is the leader. The whole algorithm's spending is capped at ``cap``
simulations: a round that would overrun it is cut evenly across cells (every cell's first
request, then every cell's second, ...; a cell's racing requests before its new candidates) and
the remaining cells close on what they have.

Everything here is a pure function of ``ev``: ``next_requests`` replays the rounds from an empty
table, each round seeing only the evaluations requested before it, so an interrupted tune resumes
with exactly the requests (and the answers) of an uninterrupted one.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass, asdict

import numpy as np


@dataclass(frozen=True)
class Setting:
    screen: int = 6  # values spread over the index range, on seed 0
    leaders: int = 2  # values refined around per round
    pool: int = 2  # survivors that run one more seed when all are level
    kappa: float = 1.5  # standard errors behind the leader that drop a candidate
    sd_prior: float = 0.15  # standard deviation of a paired difference before any is measured
    prior_weight: float = 4.0  # pseudo-observations of the pooled spread in a cell's estimate
    neighbours: bool = True  # propose the neighbouring cells' leaders
    flat_tol: float = 0.0  # a cell whose screened values on seed 0 span at most this is flat
    min_gap: float = 1.0  # refinement stops below this gap (index steps)

    def as_dict(self) -> dict:
        return asdict(self)


def setting_for(C: int, Z: int, budget: float) -> Setting:
    """The default setting for C values and Z seeds, its screen cut to at most half of a cell's
    share of the budget (``budget * C * Z``) so that the race keeps the other half."""
    return Setting(screen=int(min(Setting.screen, C, max(2, budget * C * Z // 2))))


def neighbours(coords: np.ndarray) -> list[list[int]]:
    """For cells at integer grid positions ``coords [K, D]``: the cells one step away on one axis."""
    coords = np.asarray(coords, dtype=np.int64)
    out = []
    for k in range(len(coords)):
        diff = np.abs(coords - coords[k]).sum(axis=1)
        out.append([int(j) for j in np.nonzero(diff == 1)[0]])
    return out


def _depth(evk: np.ndarray) -> np.ndarray:
    """Seeds run per candidate (the length of its evaluated prefix): [C] int."""
    return np.argmin(np.concatenate([~np.isnan(evk), np.zeros((evk.shape[0], 1), bool)], axis=1), axis=1)


@dataclass
class CellState:
    depth: np.ndarray  # [C] seeds run per value
    mean: np.ndarray  # [C] mean lambda over those seeds (NaN where none)
    leader: int  # the best mean among the values run on the most seeds
    alive: list  # values still in the race (leader first)
    flat: bool  # every screened value gave the same lambda on seed 0


def _pooled_var(ev: np.ndarray, states) -> float | None:
    """Mean squared deviation of paired differences (candidate minus leader, per seed, centred)
    over every cell and candidate run on two or more common seeds; None when there is none."""
    ss = dof = 0.0
    for k, st in enumerate(states):
        lead = ev[k, st.leader]
        for c in np.nonzero(st.depth >= 2)[0]:
            if c == st.leader:
                continue
            n = min(st.depth[c], st.depth[st.leader])
            if n < 2:
                continue
            d = ev[k, c, :n] - lead[:n]
            ss += float(np.sum((d - d.mean()) ** 2))
            dof += n - 1
    return ss / dof if dof else None


def _state(evk: np.ndarray, tol: float = 0.0) -> CellState:
    depth = _depth(evk)
    run = np.nonzero(depth > 0)[0]
    mean = np.full(len(depth), np.nan)
    for c in run:
        mean[c] = float(np.mean(evk[c, :depth[c]]))
    top = depth.max()
    deepest = [int(c) for c in run if depth[c] == top]
    leader = max(deepest, key=lambda c: (mean[c], -c))
    first = evk[run, 0]
    return CellState(depth, mean, leader, [leader], bool(len(run) > 1 and np.ptp(first) <= tol))


def _race(evk: np.ndarray, st: CellState, var_pool: float, s: Setting) -> list[int]:
    """Values not yet statistically behind the leader, leader first, best mean first."""
    lead = evk[st.leader]
    diffs = []
    for c in np.nonzero(st.depth > 0)[0]:
        if c == st.leader:
            continue
        n = int(min(st.depth[c], st.depth[st.leader]))
        d = evk[c, :n] - lead[:n]
        diffs.append((int(c), n, d))
    ss = sum(float(np.sum((d - d.mean()) ** 2)) for _, n, d in diffs if n >= 2)
    dof = sum(n - 1 for _, n, d in diffs if n >= 2)
    var = (s.prior_weight * var_pool + ss) / (s.prior_weight + dof)
    alive = []
    for c, n, d in diffs:
        if d.mean() + s.kappa * np.sqrt(var / n) >= 0:
            alive.append(c)
    alive.sort(key=lambda c: (-st.mean[c], c))
    return [st.leader] + alive


def _proposals(st: CellState, leaders_nearby, C: int, gap: float, s: Setting) -> list[int]:
    """New values for a cell (run on seed 0): neighbours' leaders and midpoints around its best."""
    new = set()
    if s.neighbours:
        new.update(int(c) for c in leaders_nearby)
    if gap >= s.min_gap:
        step = max(1, int(round(gap)))
        for c in st.alive[: s.leaders]:
            new.update((c - step, c + step))
    return sorted(c for c in new if 0 <= c < C and st.depth[c] == 0)


def _race_requests(st: CellState, Z: int, s: Setting) -> list[tuple[int, int]]:
    """(c, seed) for the survivors: catch up with the leader, or all one seed deeper."""
    if len(st.alive) < 2:
        return []
    top = st.depth[st.leader]
    behind = [(c, int(st.depth[c])) for c in st.alive if st.depth[c] < top]
    if behind:
        return behind
    if top >= Z:
        return []
    return [(c, int(top)) for c in st.alive[: s.pool]]


def round_requests(ev: np.ndarray, nbrs, s: Setting, rnd: int, open_: np.ndarray) -> tuple[list, list]:
    """The requests of round ``rnd`` from ``ev [K, C, Z]`` (only what earlier rounds asked for):
    (proposals, races), each a list of (cell, c, seed); closes cells in ``open_`` [K] bool."""
    K, C, Z = ev.shape
    if rnd == 0:
        screen = sorted({int(round(x)) for x in np.linspace(0, C - 1, min(s.screen, C))})
        return [(k, c, 0) for k in range(K) for c in screen], []
    states = [_state(ev[k], s.flat_tol) for k in range(K)]  # closed cells too: their leaders guide neighbours
    var_pool = _pooled_var(ev, states)
    var_pool = s.sd_prior ** 2 if var_pool is None else var_pool
    gap = (C - 1) / max(min(s.screen, C) - 1, 1) / 2 ** rnd
    props, races = [], []
    for k in range(K):
        if not open_[k]:
            continue
        st = states[k]
        if st.flat:
            open_[k] = False
            continue
        st.alive = _race(ev[k], st, var_pool, s)
        new = _proposals(st, [states[j].leader for j in nbrs[k]], C, gap, s)
        race = _race_requests(st, Z, s)
        if not new and not race:
            open_[k] = False
            continue
        props.extend((k, c, 0) for c in new)
        races.extend((k, c, z) for c, z in race)
    return props, races


def _fair(requests: list) -> list:
    """The requests interleaved across cells (every cell's first, then every cell's second, ...),
    so that a round cut by the budget cap is cut evenly."""
    per = {}
    for q in requests:
        per.setdefault(q[0], []).append(q)
    out, depth = [], 0
    while len(out) < len(requests):
        out.extend(qs[depth] for qs in per.values() if depth < len(qs))
        depth += 1
    return out


def next_requests(ev: np.ndarray, nbrs, s: Setting, cap: int) -> tuple[list, np.ndarray]:
    """Replay the rounds on ``ev [K, C, Z]``.

    Returns (missing, open_): the evaluations still missing from the first round that is not
    complete, as [(cell, c, seed)] ([] when the tune is finished), and which cells that round
    still searches ([K] bool; a closed cell's answer is final).
    """
    known = np.zeros(ev.shape, bool)
    open_ = np.ones(ev.shape[0], bool)
    for rnd in itertools.count():  # ends: every round asks for at least one new evaluation
        seen = np.where(known, ev, np.nan)
        props, races = round_requests(seen, nbrs, s, rnd, open_)
        room = cap - int(known.sum())
        want = _fair(races + props)[: max(room, 0)]
        if not want:
            break
        missing = [q for q in want if np.isnan(ev[q])]
        if missing:
            return missing, open_
        for q in want:
            known[q] = True
    return [], np.zeros(ev.shape[0], bool)


def answers(ev: np.ndarray) -> np.ndarray:
    """Each cell's chosen index: the best mean among the values run on the most seeds. [K] int."""
    return np.array([_state(ev[k]).leader for k in range(ev.shape[0])], dtype=np.int64)
