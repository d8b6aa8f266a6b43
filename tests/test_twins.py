"""Twin runs (tiring/twins.py): the runs a task simulates once give the same bits as simulating
each of them, for every built-in method (both CBC solvers), through collisions and respawns; and
nothing is grouped where c_r can act (l_r > 0, a plug-in that does not declare it)."""
import numpy as np
import pytest

import tiring
from tiring import grid, registry, sweep, twins


def _task_values(g, task, monkeypatch, grouped: bool):
    if not grouped:  # every run simulated: each is its own twin
        monkeypatch.setattr(twins, "distinct", lambda ps, seeds: (list(range(len(ps))),
                                                                  np.arange(len(ps))))
    try:
        return sweep.run_task(sweep.task_payload(g, task, "cpu", "f64"))["values"]
    finally:
        monkeypatch.undo()


def _runs(g, task):
    """(runs, distinct runs) of a task, counted by tiring.twins on its Params."""
    ps, seeds = sweep.task_runs(sweep.task_payload(g, task, "cpu", "f64"))
    return len(ps), len(twins.distinct(ps, seeds)[0])


@pytest.mark.parametrize("algorithms, extra", [
    (["potential", "gyro", "orca", "cbc"], {}),
    (["cbc"], {"cbc": {"cbc_solver": "osqp"}}),
])
def test_twins_give_the_bits_of_their_own_runs(monkeypatch, algorithms, extra):
    t_end = 6 if extra else 40
    spec = {"algorithms": algorithms, "n_agents": [8], "radius": [0.15], "sensing": [0.0, 0.6],
            "seeds": [0, 1], "cautiousness": {"count": 3}, "task_swarms": 1,
            "params": dict({"t_end": t_end, "window": t_end / 4}, **extra)}
    g = grid.parse(spec)
    collided = 0
    for task in g.tasks():
        (_, l), = task.cells
        runs, distinct = _runs(g, task)
        assert distinct == (2 if g.sensing[l] == 0 else runs)  # one per seed at l_r = 0
        a = _task_values(g, task, monkeypatch, grouped=True)
        b = _task_values(g, task, monkeypatch, grouped=False)
        assert a.keys() == b.keys()
        for name in a:
            assert np.array_equal(a[name], b[name], equal_nan=True), (task.algorithm, name)
        if g.sensing[l] == 0:
            collided += int(np.sum(a["collisions"]))
            assert not np.array_equal(a["collisions"][0, :, 0], a["collisions"][0, :, 1]) or \
                not np.array_equal(a["lam"][0, :, 0], a["lam"][0, :, 1])  # the seeds differ
    assert collided > 0  # the twins went through respawns


def test_no_twins_where_c_r_can_act():
    base = tiring.Params(algorithm="orca", n_agents=5, radius=0.1, sensing=0.0, cautiousness=1.0)
    other = base.replace(cautiousness=2.0)
    assert twins.key(base, 3) == twins.key(other, 3)
    assert twins.key(base, 3) != twins.key(base, 4)  # another seed
    assert twins.key(base, 3) != twins.key(base.replace(radius=0.2), 3)
    sensed = base.replace(sensing=0.5)
    assert twins.key(sensed, 3) != twins.key(sensed.replace(cautiousness=2.0), 3)
    first, twin = twins.distinct([base, sensed, other, base], [3, 3, 3, 4])
    assert first == [0, 1, 3] and twin.tolist() == [0, 1, 0, 2]
    # a plug-in must declare both flags: the defaults never group runs
    assert registry.Method.__dataclass_fields__["caut_via_neighbours"].default is False
    assert registry.Rule.__dataclass_fields__["reads_caut"].default is True


def test_a_plugin_is_not_grouped_unless_it_declares_it():
    import dataclasses

    origin = "file twin_tmp.py sha256 0"
    method = dataclasses.replace(registry.get("potential"), name="twin_tmp", origin=origin,
                                 caut_via_neighbours=False, listed_inputs=None, scratch=())
    rule = dataclasses.replace(registry.get_rule("ring"), name="ring_tmp", origin=origin,
                               reads_caut=True)
    try:
        registry.register_method(method)
        registry.register_rule(rule)
        p = tiring.Params(algorithm="twin_tmp", n_agents=5, radius=0.1, sensing=0.0, cautiousness=0.5)
        assert not twins.caut_inert(p)
        assert twins.key(p, 0) != twins.key(p.replace(cautiousness=0.7), 0)
        registry.register_method(dataclasses.replace(method, caut_via_neighbours=True,
                                                     origin=origin + "1"), replace=True)
        assert twins.caut_inert(p)
        assert not twins.caut_inert(p.replace(rule="ring_tmp"))  # a rule that may read c_r
    finally:
        registry.unregister("twin_tmp")
        registry.unregister("ring_tmp")
