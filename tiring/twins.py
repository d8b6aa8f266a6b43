"""Twin runs: simulations of a task that give the same bits, run once.

A sweep task runs every (c_r, seed) of its cells; where two of them are twins, ``sweep.task_steps``
runs the first and copies its values to the other. Two kinds of twins, both runs that differ only
in c_r, of a method that declares ``caut_via_neighbours`` and a rule that declares
``reads_caut=False``:

**At l_r = 0, proven.** With a sensing range l_r = 0 no agent ever has a neighbour: every list
builder leaves the lists empty for l_r <= 0 (``kernels.neighbours.all_pairs``;
``kernels.pairs.neighbours``, whose test is d^2 <= -1 then; ``kernels.spatial_hash.neighbours``; the
collision scan fills the next step's lists only for l_r > 0), so even two coincident agents are
no neighbours. A method that declares ``caut_via_neighbours`` reads c_r only in the terms of an
agent's neighbours; the built-ins:
  - potential: the gain 2 c_r / l_r of each neighbour's term (``listed_inputs`` computes it once
    per step, inf at l_r = 0, and multiplies nothing with it when no pair is listed);
  - gyro: the steering magnitude, only when the agent has a neighbour;
  - cbc: 1/c_r in each pair's constraint (``avoid.cbc.pair_constraint``), the fast path's
    thresholds, which only gate pairs (``cbc_stage.skip_thresholds``), and OSQP's problems, whose
    rows beyond the box are the neighbours' constraints (``cbc_qp``);
  - orca: the half-planes' 1 / time horizon, one per neighbour;
  - none: never.
A rule with ``reads_caut=False`` (the built-in ring rule) never reads it. Nothing else a run
computes takes c_r: dt, the delay and the metric window come from r, the run length and the
method; the start from the seed alone (``initial.initial_state``); a respawn places the pair by
the other agents' positions (``kernels.collisions.respawn_pair``); the collision pass, the delay
buffer and the metrics read positions and velocities only. So from the same seed the runs
advance through the same states, step by step, bit for bit, and every store value (the metrics
of SPEC 3, the method's counters, the rule's window metrics: functions of the trajectory) is
the same.

**At 0 < l_r < 2r with collisions on, checked after the run** (``caut_isolated``). The same
argument holds for any run in which no agent ever had a neighbour, and these runs are expected
to be such runs: the SPEC start's lattice spacing is max(5 r, l_r) > l_r, and after every
collision pass each pair is at least 2r apart (a pair closer than 2r in (i, j) order respawns,
and a respawned agent lands at least 4r below and left of every other), so no pair is within l_r
when the next step's lists are built. That is real arithmetic; the proof used is the run's own
record instead: the engine reports ``max_neighbours`` ([S] int, the largest neighbour count any
list builder gave any agent of the swarm, ``state.nbr_need``), and a group's first run with
``max_neighbours`` = 0 had no neighbour at any step, so its twins are its copies. Where it had one
(``unconfirmed``), the task simulates the group's other runs after all. quick-paper's r = 0.25,
l_r = 1/3 cells are such (2r = 0.5): 4 x 240 runs, 40 of them distinct.

A plug-in method or rule is never grouped unless it declares both flags (``tiring.registry``:
the defaults are False and True). tests/test_twins.py runs every built-in method's twins of both
kinds both ways and compares the values bit for bit, and a check that fails (a grouping where
agents meet) through the redo.

quick-paper's l_r = 0 cells are 3 840 of its 16 800 runs (4 methods x 4 r x 24 c_r x 10 seeds), of
which 160 are distinct.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from . import registry


def _caut_via_neighbours(p) -> bool:
    """Whether the run's method and rule read c_r only in neighbours' terms (their flags)."""
    return (registry.get(p.algorithm).caut_via_neighbours
            and not registry.get_rule(p.rule).reads_caut)


def caut_inert(p) -> bool:
    """Whether c_r cannot change the results of a run with Params ``p``: l_r = 0 (module
    docstring, proven)."""
    return p.sensing == 0 and _caut_via_neighbours(p)


def caut_isolated(p) -> bool:
    """Whether no agent of a run with Params ``p`` is expected ever to have a neighbour, so that
    c_r cannot change its results if none had: 0 < l_r < 2r with collisions on (module
    docstring; checked after the run, ``unconfirmed``)."""
    return (p.collisions and 0 < p.sensing < 2.0 * p.radius and _caut_via_neighbours(p))


def key(p, seed: int) -> tuple:
    """What a run's results depend on: every field of ``p`` (c_r left out where ``caut_inert``
    or ``caut_isolated``) and the seed. Runs of equal keys are twins (the isolated ones once
    their first run is confirmed, ``unconfirmed``)."""
    inert = caut_inert(p) or caut_isolated(p)
    return (int(seed),) + tuple((f.name, getattr(p, f.name)) for f in dataclasses.fields(p)
                                if not (inert and f.name == "cautiousness"))


def distinct(swarm_params, seeds) -> tuple[list[int], np.ndarray]:
    """(first, twin): ``first`` the indices of the runs to simulate (the first of each key, in
    order), ``twin`` [len(swarm_params)] int64 the position in ``first`` of each run's twin, so
    that ``values[twin]`` gives every run's values from the simulated ones'."""
    first: list[int] = []
    seen: dict = {}
    twin = np.empty(len(swarm_params), dtype=np.int64)
    for i, (p, seed) in enumerate(zip(swarm_params, seeds)):
        k = key(p, seed)
        if k not in seen:
            seen[k] = len(first)
            first.append(i)
        twin[i] = seen[k]
    return first, twin


def unconfirmed(swarm_params, first, twin, max_neighbours) -> list[int]:
    """The runs still to simulate after the ``first`` runs of ``distinct`` ran: every run whose
    group's first run is ``caut_isolated`` and had a neighbour after all (``max_neighbours``
    [len(first)] int, the engine's count per simulated run), itself excepted; [] where no such
    first run met a neighbour."""
    met = np.asarray(max_neighbours) > 0
    return [i for i, g in enumerate(twin)
            if first[g] != i and met[g] and caut_isolated(swarm_params[first[g]])]
