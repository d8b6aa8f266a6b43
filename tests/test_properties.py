"""Property-based tests (hypothesis): arbitrary grids, Params and command lines give a valid
object or one ConfigError / exit 2 with one line, never a traceback.

Cases a run tries: 300 grid dicts, 150 TOML texts, 100 byte files, 300 Params, 150 command lines
of `run`, and 80 of `plot`, 80 of `animate`, 60 of `tune`, 60 `--scheduler` addresses and 80 sets
of TIRING_* variables (about 1400 in all, under a minute). The command lines stop where the simulation would start: the
engine is replaced by a function that records the Params it was given (the simulations
themselves are tested elsewhere), so a "valid run" here means every check passed and the engine
was reached with a valid ``Params``.
"""
from __future__ import annotations

import contextlib
import io
import math

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from tiring import ConfigError, Params, grid as G
from tiring.params import MAX_STEPS, memory_limit, swarm_bytes



def cases(n: int):
    """n examples, no deadline, the same examples every run (derandomized), no example database."""
    return settings(max_examples=n, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])

# values of every kind, with the edges that break naive code: huge ints, nan, inf, -0.0, 1e308
numbers = st.one_of(
    st.integers(min_value=-2**70, max_value=2**70),
    st.sampled_from([0, 1, 2, 3, 5, 20, 2**31 - 1, 2**31, 2**63 - 1, 2**63, 10**400]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-300, 0.05, 0.5, 1.0, 1e12, 1e308]),
)
scalars = st.one_of(numbers, st.booleans(), st.text(max_size=8), st.none())
lists = st.lists(numbers, max_size=6)
axis = st.one_of(
    lists, scalars,
    st.builds(lambda a, b, n: {"linspace": [a, b, n]}, numbers, numbers, numbers),
    st.builds(lambda a, b, n: {"logspace": [a, b, n]}, numbers, numbers, numbers),
    st.builds(lambda a, b: {"range": [a, b]}, numbers, numbers),
    st.dictionaries(st.text(max_size=6), scalars, max_size=2),
)
params_table = st.dictionaries(
    st.sampled_from(["t_end", "window", "dt", "delay", "alpha", "sample_every", "collisions",
                     "neighbours", "v0", "radius", "speed", "potential"]),
    st.one_of(scalars, st.dictionaries(st.sampled_from(["t_end", "window", "dt"]), scalars, max_size=2)),
    max_size=4)
GRID_KEYS = ["algorithms", "radius", "sensing", "seeds", "n_agents", "name", "task_swarms",
             "cautiousness", "params", "select", "colour"]
grid_values = {
    "algorithms": st.one_of(st.lists(st.sampled_from(["none", "potential", "gyro", "cbc", "orca", "x"]),
                                     max_size=3), scalars),
    "cautiousness": st.dictionaries(st.sampled_from(["count", "potential", "cbc", "none", "q"]),
                                    st.one_of(numbers, axis), max_size=3),
    "params": params_table,
    "select": st.lists(st.dictionaries(st.sampled_from(["radius", "sensing", "n_agents", "algorithms",
                                                        "seeds"]), st.one_of(lists, scalars), max_size=2),
                       max_size=2),
}
VALID_GRID = {"algorithms": ["none", "potential"], "radius": [0.0, 0.05], "sensing": [1.0],
              "seeds": {"range": [0, 2]}, "cautiousness": {"count": 2}, "params": {"t_end": 30}}
# a valid grid with one to three of its keys replaced by arbitrary values
grid_dicts = st.dictionaries(st.sampled_from(GRID_KEYS),
                             st.deferred(lambda: st.one_of(axis, numbers)), min_size=1, max_size=3).flatmap(
    lambda keys: st.fixed_dictionaries({k: grid_values.get(k, st.one_of(axis, numbers)) for k in keys})
).map(lambda changes: {**VALID_GRID, **changes})


def _grid_or_config_error(fn, *args):
    try:
        g = fn(*args)
    except ConfigError as e:
        assert "\n" not in str(e) and str(e)
        return None
    assert g.total_simulations > 0 and g.selected.any()
    for alg in g.algorithms:  # what a valid grid asks of the engine fits it
        p = g.base_params(alg, int(g.n_agents[-1]), float(g.radius[0]), float(g.sensing[0]))
        assert p.n_steps <= MAX_STEPS and p.delay_steps <= MAX_STEPS
    assert G.parse(g.spec()).fingerprint() == g.fingerprint()
    return g


@cases(300)
@given(grid_dicts)
def test_grid_dicts(spec):
    _grid_or_config_error(lambda s: G.parse(s), spec)


toml_values = st.one_of(
    st.sampled_from(["0", "-1", "1e12", "1e400", "nan", "inf", "-inf", "99999999999999999999", "true",
                     '"x"', "[]", "[0.0, 0.05]", "[0.05, 0.0]", "[5, 20]", "[1.5]", "{range = [0, 3]}",
                     "{range = [0, 100000000000]}", "{linspace = [0.5, 1.0, 2]}",
                     "{linspace = [0, 1, 1000000000]}", "{logspace = [0, 1, 2]}", "[", "{a = 1}"]),
    st.text(max_size=6))
toml_lines = st.lists(st.tuples(st.sampled_from(["algorithms", "radius", "sensing", "seeds", "n_agents",
                                                  "task_swarms", "name", "[params]", "t_end", "window",
                                                  "[cautiousness]", "count", "[[select]]", "x"]),
                                toml_values), max_size=10)


def _toml(lines) -> str:
    out = ['algorithms = ["none", "potential"]', "radius = [0.0]", "sensing = [1.0]", "seeds = [0]"]
    for key, value in lines:
        out.append(key if key.startswith("[") else f"{key} = {value}")
    return "\n".join(out) + "\n"


@cases(150)
@given(toml_lines)
def test_grid_toml_texts(lines):
    _grid_or_config_error(lambda t: G.loads(t), _toml(lines))


@cases(100)
@given(st.binary(max_size=200))
def test_grid_files_of_any_bytes(tmp_path_factory, data):
    p = tmp_path_factory.mktemp("g") / "g.toml"
    p.write_bytes(data)
    _grid_or_config_error(lambda path: G.load(path), str(p))


PARAM_VALUES = {
    "algorithm": st.one_of(st.sampled_from(["none", "potential", "gyro", "cbc", "orca"]), scalars),
    "neighbours": st.one_of(st.sampled_from(["auto", "all_pairs", "hash"]), scalars),
    "cbc_solver": st.one_of(st.sampled_from(["kernel", "osqp"]), scalars),
    "collisions": scalars,
}
# the defaults with one to three fields replaced by arbitrary values
param_values = st.lists(st.sampled_from(Params.field_names()), min_size=1, max_size=3, unique=True).flatmap(
    lambda keys: st.fixed_dictionaries({k: PARAM_VALUES.get(k, st.one_of(numbers, st.none()))
                                        for k in keys}))


@cases(300)
@given(param_values)
def test_params(kw):
    try:
        p = Params(**kw)
    except ConfigError as e:
        assert "\n" not in str(e) and str(e).split(":")[0] in Params.field_names()
        return
    # a valid Params has every derived size in range
    assert 1 <= p.window_steps <= p.n_steps <= MAX_STEPS
    assert 1 <= p.delay_steps <= MAX_STEPS
    assert math.isfinite(p.time_step) and p.time_step > 0


class _Reached(Exception):
    pass


option_values = st.one_of(
    st.sampled_from(["0", "-1", "1", "2", "20", "1e12", "1e400", "nan", "inf", "-0", "0.05", "0:8",
                     "8:2", "0,3,5", "0:100000000000000", "99999999999999999999", "", "x", "hash",
                     "orca", "f16", "tpu"]),
    st.text(alphabet="0123456789.:,-eE", max_size=8))
options = st.lists(st.tuples(st.sampled_from(
    ["--algorithm", "--n-agents", "--radius", "--sensing", "--cautiousness", "--delay", "--t-end",
     "--window", "--dt", "--sample-every", "--neighbours", "--seeds", "--precision", "--arch",
     "--v0", "--a-max", "--bogus"]), option_values), max_size=5)


@cases(150)
@given(options)
def test_cli_run_options(monkeypatch_session, opts):
    from tiring import cli

    argv = ["run"] + [x for pair in opts for x in pair]
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            cli.main(argv)
        except SystemExit as e:
            assert e.code == 2, (argv, err.getvalue())
            lines = [l for l in err.getvalue().splitlines() if l.strip()]
            assert len(lines) == 1 and lines[0].startswith("tiring: error: "), (argv, lines)
            return
        except _Reached:
            return
    pytest.fail(f"{argv}: neither exit 2 nor the engine")


@pytest.fixture(scope="module")
def monkeypatch_session():
    """The engine replaced for the command-line property test (see the module docstring)."""
    from tiring import engine

    mp = pytest.MonkeyPatch()

    def reached(run, progress=None):
        # what reaches the engine (a run checked by engine.check_simulation) fits it: step counts
        # and the batch's memory
        params, seeds, precision = run.params[0], run.seeds, run.precision
        assert isinstance(params, Params) and len(seeds) >= 1
        assert params.n_steps <= MAX_STEPS and params.delay_steps <= MAX_STEPS
        assert len(seeds) * swarm_bytes(params, precision or "f64") <= memory_limit()
        raise _Reached

    mp.setattr(engine, "simulate_checked", reached)
    yield mp
    mp.undo()


# ---------------------------------------------------------------- the rest of the command line:
# plot, animate, tune, --scheduler and the environment variables. Each command line ends in
# exit 2 with one line or reaches the library function it would call (replaced by one that
# stops there), never in a traceback.

import os as _os

_ROOT = _os.path.dirname(_os.path.dirname(_os.path.abspath(__file__)))
_QUICK = _os.path.join(_ROOT, "results", "quick.zarr")
_TINY = _os.path.join(_ROOT, "tests", "data", "tiny.toml")


def _reached(*args, **kw):
    raise _Reached


def _exit_2_or_reached(argv, env=None):
    from tiring import cli

    err = io.StringIO()
    with pytest.MonkeyPatch.context() as mp:
        for k, v in (env or {}).items():
            mp.setenv(k, v)
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            try:
                cli.main(argv)
            except SystemExit as e:
                assert e.code == 2, (argv, env, err.getvalue())
                lines = [l for l in err.getvalue().splitlines() if l.strip()]
                assert len(lines) == 1 and lines[0].startswith("tiring: error: "), (argv, env, lines)
                return
            except _Reached:
                return
    pytest.fail(f"{argv} {env}: neither exit 2 nor the library")


def _stub(mp):
    from tiring import animate, engine, plots, sweep, tuning

    mp.setattr(plots, "plot", _reached)
    mp.setattr(animate, "animate", _reached)
    mp.setattr(tuning, "tune", _reached)
    mp.setattr(tuning, "replay", _reached)
    mp.setattr(sweep, "_connect", _reached)
    mp.setattr(engine, "simulate", _reached)
    mp.setattr(engine, "simulate_checked", _reached)  # tiring run's, after its check_simulation


@pytest.fixture(scope="module")
def stubs():
    mp = pytest.MonkeyPatch()
    _stub(mp)
    yield mp
    mp.undo()


outs = st.one_of(st.sampled_from(["f.png", "f.pdf", "f.svg", "f.xyz", "f", "d/", "f.PNG", "a.gif",
                                  "a.mp4", "a.avi", "", "results", "/proc/x.png"]),
                 st.text(alphabet="abc./_", max_size=6))
plot_options = st.lists(st.tuples(st.sampled_from(["--figure", "--radius", "--sensing", "--n-agents",
                                                   "--bogus"]),
                                  st.one_of(option_values, st.sampled_from(
                                      ["cloud", "best", "lines", "tuning", "scaling", "all", "pie"]))),
                        max_size=4)


@cases(80)
@given(plot_options, outs)
def test_cli_plot_options(stubs, tmp_path_factory, opts, out):
    where = str(tmp_path_factory.mktemp("p") / out) if out and not out.startswith("/") else out
    argv = ["plot", _QUICK, "--out", where] + [x for pair in opts for x in pair]
    _exit_2_or_reached(argv)


animate_options = st.lists(st.tuples(st.sampled_from(["--frames", "--fps", "--every", "--trail", "--seed",
                                                      "--radius", "--t-end", "--algorithm"]),
                                     option_values), max_size=4)


@cases(80)
@given(animate_options, outs)
def test_cli_animate_options(stubs, tmp_path_factory, opts, out):
    where = str(tmp_path_factory.mktemp("a") / out) if out and not out.startswith("/") else out
    argv = ["animate", "--out", where] + [x for pair in opts for x in pair]
    _exit_2_or_reached(argv)


tune_options = st.lists(st.tuples(st.sampled_from(["--budget", "--tuning-seeds", "--splits", "--arch",
                                                   "--precision", "--grid"]),
                                  st.one_of(option_values, st.sampled_from(["demo", "quick", "nope"]))),
                        max_size=4)


@cases(60)
@given(tune_options, st.booleans())
def test_cli_tune_options(stubs, tmp_path_factory, opts, replay):
    base = ["tune", "--grid", _TINY] + (["--replay", _QUICK] if replay else
                                        ["--out", str(tmp_path_factory.mktemp("t") / "t.zarr")])
    _exit_2_or_reached(base + [x for pair in opts for x in pair])


schedulers = st.one_of(st.sampled_from(["tcp://head:8786", "head:8786", "not a url", "localhost:abc",
                                        "http://x", "tcp://[::1", "tcp://[::1]:8786", "tcp://", ":8786",
                                        "tls://h:1", "tcp://h:99999", "inproc://x", ""]),
                       st.text(max_size=12))


@cases(60)
@given(schedulers)
def test_cli_scheduler_addresses(stubs, tmp_path_factory, address):
    out = str(tmp_path_factory.mktemp("s") / "s.zarr")
    _exit_2_or_reached(["run", "--grid", _TINY, "--out", out, "--scheduler", address])
    assert not _os.path.exists(out)


env_names = st.sampled_from(["TIRING_CPU_THREADS", "TIRING_MAX_MEMORY_MB", "TIRING_MAX_NEIGHBOUR_MB",
                             "TIRING_PROGRESS_SECONDS", "TIRING_CLAIM_TTL"])


@cases(80)
@given(st.dictionaries(env_names, st.one_of(option_values, st.sampled_from(["done:2", "written:x", "2"])),
                       min_size=1, max_size=3))
def test_cli_environment_variables(stubs, env):
    _exit_2_or_reached(["run", "--n-agents", "5", "--t-end", "10", "--window", "1"], env=env)
