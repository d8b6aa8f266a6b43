"""Twin runs: simulations of a task that give the same bits by construction, run once.

A sweep task runs every (c_r, seed) of its cells; where two of them are twins, ``sweep.task_steps``
runs the first and copies its values to the other. One kind of twin is proven here:

**Runs that differ only in c_r, at l_r = 0.** With a sensing range l_r = 0 no agent ever has a
neighbour: every list builder leaves the lists empty for l_r <= 0 (``kernels.neighbours.all_pairs``;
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
the same. A plug-in method or rule is never grouped unless it declares both flags
(``tiring.registry``: the defaults are False and True). tests/test_twins.py runs every built-in
method's twins both ways and compares the values bit for bit.

quick-paper's l_r = 0 cells are 3 840 of its 16 800 runs (4 methods x 4 r x 24 c_r x 10 seeds), of
which 160 are distinct.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from . import registry


def caut_inert(p) -> bool:
    """Whether c_r cannot change the results of a run with Params ``p`` (module docstring)."""
    return (p.sensing == 0 and registry.get(p.algorithm).caut_via_neighbours
            and not registry.get_rule(p.rule).reads_caut)


def key(p, seed: int) -> tuple:
    """What a run's results depend on: every field of ``p`` (c_r left out where ``caut_inert``)
    and the seed. Runs of equal keys are twins."""
    inert = caut_inert(p)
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
