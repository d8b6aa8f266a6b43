"""The plug-in contract's engine side (docs/METHODS.md): registration from files, packages and
Python; plug-ins compiled into the built-ins' kernels (a file copy of `potential` gives its results
bit for bit); counters, scratch and window metrics allocated and reported per method and rule;
origins in stores and a refused resume; Dask payloads; bad plug-ins as one-line ConfigErrors."""
import json
import os
import pathlib
import shutil
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import tiring
from tiring import plugins, registry
from tiring.errors import ConfigError

DATA = pathlib.Path(__file__).parent / "data" / "plugin_core"
SHORT = dict(radius=0.1, sensing=0.8, cautiousness=0.3, t_end=45.0, window=15.0)


@pytest.fixture
def clean_registry():
    """Plug-ins registered by a test are removed afterwards."""
    before = set(registry.METHODS) | set(registry.RULES)
    yield
    for name in (set(registry.METHODS) | set(registry.RULES)) - before:
        registry.unregister(name)


def _method(**kw):
    base = dict(name="pc_tmp", avoid="tiring.kernels.avoid.potential:avoid", caut_min=0.0,
                caut_max=1.0, caut_scale="linear", caut_meaning="gain", needs_neighbours=True)
    base.update(kw)
    return tiring.Method(**base)


def _file(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


# ---------------------------------------------------------------- same kernels, same numbers

@pytest.mark.parametrize("n_agents", [20, 40])  # all-pairs lists, spatial hash
def test_a_file_copy_of_potential_gives_its_results_bit_for_bit(clean_registry, n_agents):
    plugins.load_file(DATA / "potential_copy.py")
    kw = dict(SHORT, n_agents=n_agents)
    builtin = tiring.simulate(tiring.Params(algorithm="potential", **kw), [0, 1], precision="f64")
    params = tiring.Params(algorithm="potcopy", **kw)
    copy = tiring.simulate(params, [0, 1], precision="f64")
    for m in ("lam", "fatness", "tangentness", "collisions", "min_distance", "ring_radius", "speed"):
        assert np.array_equal(getattr(builtin, m), getattr(copy, m), equal_nan=True), m
    # its counter: one per avoid call, that is N per step (counted independently here)
    assert copy.potcopy_calls.tolist() == [params.n_steps * n_agents] * 2
    assert "potcopy_calls" in copy.to_dict() and "potcopy_calls" not in builtin.to_dict()
    assert copy.lp3.tolist() == [0, 0] and copy.brakes.tolist() == [0, 0]


def test_scratch_and_counters_exist_only_in_their_methods_states(clean_registry):
    from tiring import engine, runtime
    from tiring.kernels.state import BatchShape

    plugins.load_file(DATA / "potential_copy.py")
    runtime.ensure("cpu", "f64")
    shape = BatchShape(4, 5, 64, 4)
    copy = engine.swarm_state(shape, tiring.Params(algorithm="potcopy", n_agents=5))
    orca = engine.swarm_state(shape, tiring.Params(algorithm="orca", n_agents=5))
    assert copy.potcopy_count.shape == (4, 5) and copy.potcopy_calls.shape == (4,)
    assert not hasattr(copy, "lp3") and not hasattr(copy, "orca_order") and not hasattr(copy, "lines")
    assert hasattr(orca, "lp3") and hasattr(orca, "proj_lines") and not hasattr(orca, "potcopy_calls")
    assert not hasattr(orca, "cbc_pair")


def test_a_rule_plugin_combines_with_any_method_and_adds_its_metric(clean_registry):
    plugins.load_file(DATA / "ring_copy.py")
    for alg in ("orca",):  # one method with a counter and scratch of its own keeps this short
        kw = dict(SHORT, algorithm=alg, n_agents=12)
        ring = tiring.simulate(tiring.Params(**kw), [3], precision="f64")
        copy = tiring.simulate(tiring.Params(rule="ringcopy", **kw), [3], precision="f64")
        assert np.array_equal(ring.lam, copy.lam) and np.array_equal(ring.lp3, copy.lp3)
        # the rule's window metric is the mean speed, which the engine also computes itself
        np.testing.assert_allclose(copy.speed_copy, ring.speed, rtol=1e-12)
        assert not hasattr(ring, "speed_copy")


# ---------------------------------------------------------------- grids, stores, workers

def test_grid_methods_table_store_origin_and_refused_resume(clean_registry, tmp_path):
    shutil.copy(DATA / "potential_copy.py", tmp_path / "potcopy.py")
    (tmp_path / "grids").mkdir()
    grid = tmp_path / "grids" / "g.toml"
    grid.write_text(textwrap.dedent("""
        algorithms = ["potential", "potcopy"]
        n_agents = [6]
        radius = [0.1]
        sensing = [0.8]
        seeds = {range = [0, 2]}
        [methods]
        potcopy = "../potcopy.py"
        [cautiousness]
        count = 2
        [params]
        t_end = 30
        window = 10
        """))
    out = tmp_path / "s.zarr"
    from tiring.sweep import run_grid

    run_grid(grid, out, progress=False)
    ds = tiring.open_results(out)
    calls = ds["potcopy_calls"].values  # [A, M, R, L, C, Z]
    n_steps = tiring.Params(algorithm="potcopy", n_agents=6, radius=0.1, t_end=30, window=10).n_steps
    assert np.all(calls[1] == 6 * n_steps) and np.all(calls[0] == 0)
    np.testing.assert_array_equal(ds["lam"].values[0], ds["lam"].values[1])
    data = (tmp_path / "potcopy.py").read_bytes()
    import zarr

    record = zarr.open_group(str(out), mode="r").attrs["plugins"]["potcopy"]
    assert record["origin"] == plugins.file_origin("potcopy.py", data)
    assert record["label"] == "Potential (plug-in copy)" and record["caut_scale"] == "linear"
    # the file changes: the resume is refused, naming the method and both origins
    (tmp_path / "potcopy.py").write_bytes(data + b"\n# changed\n")
    before = sorted(p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file())
    with pytest.raises(ConfigError) as err:
        run_grid(grid, out, progress=False)
    text = str(err.value)
    assert "'potcopy'" in text and record["origin"] in text
    assert plugins.file_origin("potcopy.py", data + b"\n# changed\n") in text and "\n" not in text
    assert sorted(p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file()) == before


def test_a_task_on_a_worker_without_the_plugin_reports_its_counter_as_zero(clean_registry, tmp_path):
    """A worker that has not loaded a plug-in yet runs a built-in task of a grid with one: the
    plug-in's counter is 0 there (the driver's payload says it is a counter), a plug-in rule's
    metric NaN."""
    from tiring import grid, sweep

    spec = {"algorithms": ["potential", "potcopy"], "n_agents": [5], "radius": [0.1],
            "sensing": [0.8], "seeds": [0], "cautiousness": {"count": 1},
            "methods": {"potcopy": str(DATA / "potential_copy.py"),
                        "ringcopy": str(DATA / "ring_copy.py")},
            "params": {"t_end": 15, "window": 5, "potcopy": {"rule": "ringcopy"}}}
    g = grid.parse(spec)
    task = g.tasks()[0]
    assert task.algorithm == "potential"
    payload = sweep.task_payload(g, task, "cpu", "f64")
    registry.unregister("potcopy")
    registry.unregister("ringcopy")
    values = sweep.run_task(payload)["values"]
    assert values["potcopy_calls"].tolist() == [[[0.0]]]
    assert np.isnan(values["speed_copy"]).all() and np.isfinite(values["lam"]).all()


def test_a_worker_process_loads_a_file_plugin_from_its_payload(clean_registry):
    plugins.load_file(DATA / "potential_copy.py")
    payload = plugins.payload(["potcopy", "orca"], ["ring"])
    assert [p["name"] for p in payload] == ["potcopy"] and payload[0]["kind"] == "file"
    code = textwrap.dedent("""
        import json, sys
        from tiring import plugins, registry
        spec = json.loads(sys.stdin.read())
        plugins.ensure(spec)
        print(registry.get("potcopy").origin)
        """)
    env = dict(os.environ, PYTHONPATH=str(pathlib.Path(tiring.__file__).parent.parent))
    out = subprocess.run([sys.executable, "-c", code], input=json.dumps(payload), text=True,
                         capture_output=True, env=env, check=True, cwd="/")
    assert out.stdout.strip() == registry.get("potcopy").origin
    bad = [dict(payload[0], source=payload[0]["source"] + "#")]
    registry.unregister("potcopy")  # as on a worker that does not have it yet
    with pytest.raises(ConfigError, match="does not match its sha256"):
        plugins.ensure(bad)


def test_python_registration_runs_in_process_but_is_refused_for_dask(clean_registry):
    m = tiring.register_method(_method(name="pc_py"))
    assert m.origin.startswith("python ")
    res = tiring.simulate(tiring.Params(algorithm="pc_py", n_agents=5, **SHORT), [0])
    ref = tiring.simulate(tiring.Params(algorithm="potential", n_agents=5, **SHORT), [0])
    assert np.array_equal(res.lam, ref.lam)
    with pytest.raises(ConfigError, match="registered from Python"):
        plugins.check_shippable(["pc_py"], ["ring"])


def test_an_installed_entry_point_is_found_by_name(clean_registry, tmp_path, monkeypatch):
    """A package advertising group tiring.methods (a dist-info on sys.path, as pip leaves it)."""
    shutil.copy(DATA / "potential_copy.py", tmp_path / "pc_ep_module.py")
    dist = tmp_path / "pc_fake_pkg-1.2.3.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: pc-fake-pkg\nVersion: 1.2.3\n")
    (dist / "entry_points.txt").write_text(
        "[tiring.methods]\npotcopy = pc_ep_module:PLUGINS\norca = pc_ep_module:PLUGINS\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    m = registry.get("potcopy")
    assert m.origin == "package pc-fake-pkg 1.2.3"
    assert registry.get("orca").origin == "builtin"  # a built-in is never looked up there
    with pytest.raises(ConfigError, match="clashes with the built-in"):
        plugins.load_entry_point("orca")


# ---------------------------------------------------------------- bad plug-ins

@pytest.mark.parametrize("change,match", [
    (dict(name="orca"), "clashes with the built-in"),
    (dict(name="Bad-Name"), "expected a name"),
    (dict(caut_min=2.0, caut_max=1.0), "empty"),
    (dict(caut_scale="log", caut_min=0.0), "log scale needs bounds"),
    (dict(caut_scale="log", caut_min=-1.0, caut_max=1.0), "log scale needs bounds"),
    (dict(caut_min="0"), "caut_min: expected a number"),
    (dict(caut_scale="logarithmic"), "caut_scale"),
    (dict(needs_neighbours=1), "needs_neighbours"),
    (dict(caut_meaning=""), "caut_meaning"),
    (dict(t_end=-1.0), "t_end"),
    (dict(avoid=print), "not a Taichi function"),
    (dict(avoid="nocolon"), "module:function"),
    (dict(scratch=(tiring.Scratch("x", "f16", ("S",), "m"),)), "dtype"),
    (dict(scratch=(tiring.Scratch("pos", "float", ("S",), "m"),)), "taken"),
    (dict(scratch=(tiring.Scratch("x", "float", ("N", "S"), "m"),)), "shape"),
    (dict(scratch=(tiring.Scratch("x", "float", ("S", "Q"), "m"),)), "shape entry"),
    (dict(counters=(tiring.Counter("lp3", "other meaning"),)), "another meaning"),
    (dict(counters=("lp3",)), "tiring.Counter entries"),
])
def test_a_bad_declaration_is_one_config_error(clean_registry, change, match):
    with pytest.raises(ConfigError, match=match) as err:
        tiring.register_method(_method(**change))
    assert "\n" not in str(err.value)
    assert "pc_tmp" not in registry.METHODS


def test_a_plugin_of_another_origin_cannot_take_a_registered_name(clean_registry, tmp_path):
    plugins.load_file(DATA / "potential_copy.py")
    plugins.load_file(DATA / "potential_copy.py")  # the same bytes again: a no-op
    other = tmp_path / "other.py"
    other.write_text((DATA / "potential_copy.py").read_text() + "\n# another file\n")
    with pytest.raises(ConfigError, match=r"'potcopy': clashes with the plug-in .*file potential_copy.py"):
        plugins.load_file(other)


@pytest.mark.parametrize("text,match", [
    ("x = 1\n", "PLUGINS"),
    ("import tiring\nPLUGINS = [tiring.Method(name='pc_half', caut_min=0.0)]\n",
     r"line 2: TypeError: .*missing"),
    ("def f(:\n", r"line 1: SyntaxError"),
    ("import no_such_module_here\n", r"line 1: ModuleNotFoundError"),
])
def test_a_bad_file_is_one_config_error_with_its_line(clean_registry, tmp_path, text, match):
    path = _file(tmp_path, "bad.py", text)
    with pytest.raises(ConfigError, match=match) as err:
        plugins.load_file(path)
    assert "\n" not in str(err.value)


def test_a_missing_file_or_grid_entry(clean_registry, tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        plugins.load_file(tmp_path / "nope.py")
    shutil.copy(DATA / "potential_copy.py", tmp_path / "p.py")
    spec = {"algorithms": ["potential"], "radius": [0.1], "sensing": [0.5], "seeds": [0],
            "cautiousness": {"count": 1}, "methods": {"other": str(tmp_path / "p.py")}}
    with pytest.raises(ConfigError, match="declares potcopy, not 'other'"):
        from tiring import grid

        grid.parse(spec)


BAD_COMPILE = """
    import taichi as ti
    import tiring


    @ti.func
    def avoid(state: ti.template(), s, i, u_star):
        out = u_star
        out += state.no_such_field[s]
        return out


    PLUGINS = [tiring.Method(name="pc_badc", avoid=avoid, caut_min=0.0, caut_max=1.0,
                             caut_scale="linear", caut_meaning="x", needs_neighbours=False)]
    """


def test_an_avoid_taichi_cannot_compile_names_the_plugin_line(clean_registry, tmp_path):
    path = _file(tmp_path, "bad_compile.py", BAD_COMPILE)
    plugins.load_file(path)
    with pytest.raises(ConfigError) as err:
        tiring.simulate(tiring.Params(algorithm="pc_badc", n_agents=4, **SHORT), [0])
    text = str(err.value)
    line = path.read_text().splitlines().index("    out += state.no_such_field[s]") + 1
    assert "\n" not in text and f"bad_compile.py, line {line}, in avoid" in text
    assert "no_such_field" in text and "site-packages" not in text


WRITES = """
    import taichi as ti
    import tiring


    @ti.func
    def avoid(state: ti.template(), s, i, u_star):
        state.vel[s, i] = state.vel[s, i] * 0.5
        return u_star


    @ti.func
    def slow_down(state: ti.template(), s, i):
        state.vel[s, i] *= 0.5


    @ti.func
    def avoid_hidden(state: ti.template(), s, i, u_star):
        slow_down(state, s, i)
        return u_star


    @ti.func
    def avoid_branch(state: ti.template(), s, i, u_star):
        if state.caut[s] > 0.5:
            slow_down(state, s, i)
        return u_star


    def method(name, f):
        return tiring.Method(name=name, avoid=f, caut_min=0.0, caut_max=1.0, caut_scale="linear",
                             caut_meaning="x", needs_neighbours=False)


    PLUGINS = [method("pc_w1", avoid), method("pc_w2", avoid_hidden), method("pc_w3", avoid_branch)]
    """


def test_an_avoid_writing_agent_state(clean_registry, tmp_path):
    """Detected in its source (file and line) or by the probe step; a write the probe does not
    reach (a helper, on a branch the probe's c_r does not take) is not: the run goes on and the
    write takes effect (documented in docs/METHODS.md)."""
    path = _file(tmp_path, "writes.py", WRITES)
    plugins.load_file(path)
    line = path.read_text().splitlines().index("    state.vel[s, i] = state.vel[s, i] * 0.5") + 1
    with pytest.raises(ConfigError, match=rf"pc_w1'?: avoid writes the agents' state, state.vel \(.*writes.py, line {line}\)"):
        tiring.simulate(tiring.Params(algorithm="pc_w1", n_agents=4, **SHORT), [0])
    with pytest.raises(ConfigError, match="changed the agents' state, field vel,"):
        tiring.simulate(tiring.Params(algorithm="pc_w2", n_agents=4, **SHORT), [0])
    kw = dict(SHORT, n_agents=4, cautiousness=0.9)
    undetected = tiring.simulate(tiring.Params(algorithm="pc_w3", **kw), [0])
    none = tiring.simulate(tiring.Params(algorithm="none", **kw), [0])
    assert undetected.speed[0] < 0.5 * none.speed[0]  # halved every step: the agents stall
