"""Twin runs (tiring/twins.py): the runs a task simulates once give the same bits as simulating
each of them, for every built-in method (both CBC solvers), through collisions and respawns, at
l_r = 0 and at 0 < l_r < 2r (checked after the run: a check that fails simulates the twins after
all); and nothing is grouped where c_r can act (l_r >= 2r, a plug-in that does not declare it)."""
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
    # l_r = 0: proven twins; 0.25 < 2r = 0.3: isolated twins, checked after the run; 0.6: none
    spec = {"algorithms": algorithms, "n_agents": [8], "radius": [0.15],
            "sensing": [0.0, 0.25, 0.6], "seeds": [0, 1], "cautiousness": {"count": 3},
            "task_swarms": 1, "params": dict({"t_end": t_end, "window": t_end / 4}, **extra)}
    g = grid.parse(spec)
    collided = {0.0: 0, 0.25: 0}
    for task in g.tasks():
        (_, l), = task.cells
        runs, distinct = _runs(g, task)
        l_r = float(g.sensing[l])
        assert distinct == (2 if l_r < 0.3 else runs)  # one per seed where l_r < 2r
        a = _task_values(g, task, monkeypatch, grouped=True)
        b = _task_values(g, task, monkeypatch, grouped=False)
        assert a.keys() == b.keys()
        for name in a:
            assert np.array_equal(a[name], b[name], equal_nan=True), (task.algorithm, name)
        if l_r < 0.3:
            collided[l_r] += int(np.sum(a["collisions"]))
            assert not np.array_equal(a["collisions"][0, :, 0], a["collisions"][0, :, 1]) or \
                not np.array_equal(a["lam"][0, :, 0], a["lam"][0, :, 1])  # the seeds differ
    assert min(collided.values()) > 0  # the twins of both kinds went through respawns


def test_isolated_twins_that_met_are_simulated_after_all(monkeypatch):
    """Where the check after the run fails (here forced: l_r = 0.6 >= 2r taken as isolated, and
    agents meet), the group's other runs are simulated and every value is their own."""
    spec = {"algorithms": ["potential"], "n_agents": [8], "radius": [0.15], "sensing": [0.6],
            "seeds": [0, 1], "cautiousness": {"count": 3}, "task_swarms": 1,
            "params": {"t_end": 40, "window": 10}}
    g = grid.parse(spec)
    task, = g.tasks()
    b = _task_values(g, task, monkeypatch, grouped=False)
    assert not np.array_equal(b["lam"][0, 0], b["lam"][0, 1])  # c_r acts: copies would be wrong
    redone = []
    unconfirmed = twins.unconfirmed

    def spy(*args):
        redone.append(unconfirmed(*args))
        return redone[-1]

    monkeypatch.setattr(twins, "caut_isolated", lambda p: p.sensing > 0)
    monkeypatch.setattr(twins, "unconfirmed", spy)
    a = _task_values(g, task, monkeypatch, grouped=True)
    assert redone == [[2, 3, 4, 5]]  # c_r 1 and 2 of both seeds
    for name in a:
        assert np.array_equal(a[name], b[name], equal_nan=True), name


@pytest.mark.parametrize("algorithm, neighbours", [
    ("potential", "all_pairs"), ("orca", "all_pairs"), ("cbc", "all_pairs"), ("gyro", "hash")])
def test_max_neighbours_against_brute_force(algorithm, neighbours):
    """The engine's max_neighbours is the largest neighbour count of any agent at any step's
    start (the states recorded after every step, counted in numpy), 0 for the isolated run."""
    from tiring.engine import run_batch

    p = tiring.Params(algorithm=algorithm, n_agents=6, radius=0.15, sensing=0.25, t_end=20,
                      window=5, neighbours=neighbours)
    swarms = [p, p.replace(sensing=1.0), p.replace(sensing=1.0)]
    out = run_batch(swarms, [0, 0, 1], arch="cpu", precision="f64", record_every=1)
    for s, q in enumerate(swarms):
        x = out["positions"][s]  # [T, N, 2]: the start, then the state after every step
        d2 = np.sum((x[:, :, None, :] - x[:, None, :, :]) ** 2, axis=-1)
        counts = np.sum(d2 <= q.sensing ** 2, axis=-1) - 1  # the agent itself left out
        assert out["max_neighbours"][s] == counts.max(), s
    assert out["max_neighbours"][0] == 0 and out["max_neighbours"][1] >= 3


def test_no_twins_where_c_r_can_act():
    base = tiring.Params(algorithm="orca", n_agents=5, radius=0.1, sensing=0.0, cautiousness=1.0)
    other = base.replace(cautiousness=2.0)
    assert twins.key(base, 3) == twins.key(other, 3)
    assert twins.key(base, 3) != twins.key(base, 4)  # another seed
    assert twins.key(base, 3) != twins.key(base.replace(radius=0.2), 3)
    sensed = base.replace(sensing=0.5)  # l_r >= 2r = 0.2
    assert twins.key(sensed, 3) != twins.key(sensed.replace(cautiousness=2.0), 3)
    isolated = base.replace(sensing=0.15)  # 0 < l_r < 2r: grouped, checked after the run
    assert twins.caut_isolated(isolated) and not twins.caut_inert(isolated)
    assert twins.key(isolated, 3) == twins.key(isolated.replace(cautiousness=2.0), 3)
    assert not twins.caut_isolated(isolated.replace(collisions=False))  # agents may overlap
    assert not twins.caut_isolated(base.replace(sensing=0.2))  # l_r = 2r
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
