"""Every input checked before anything is created: exit 2 and one line, no traceback, nothing
written. The issue's cases one by one, each through the real command line: scheduler addresses,
plot and animation options, output paths, lengths too large to simulate, environment variables,
a GPU asked for where there is none (and a store that recorded one without computing anything).
"""
from __future__ import annotations

import os
import subprocess
import sys

import pytest

from tiring import ConfigError, runtime, store as S, sweep, grid as G

HERE = os.path.dirname(__file__)
ROOT = os.path.dirname(HERE)
QUICK = os.path.join(ROOT, "results", "quick.zarr")
TINY = os.path.join(HERE, "data", "tiny.toml")
ENV = {**os.environ, "ENABLE_TAICHI_HEADER_PRINT": "0",
       "PYTHONPATH": ROOT + os.pathsep + os.environ.get("PYTHONPATH", "")}
ENV = {k: v for k, v in ENV.items() if not k.startswith("TIRING_")}


def _cli(*args, env=None):
    proc = subprocess.run([sys.executable, "-m", "tiring.cli", *args], capture_output=True, text=True,
                          env={**ENV, **(env or {})}, cwd=ROOT, timeout=300)
    return proc.returncode, proc.stderr


def _refused(code, err, *words):
    lines = [line for line in err.splitlines() if line.strip() and not line.startswith("[Taichi]")]
    assert code == 2 and len(lines) == 1 and lines[0].startswith("tiring: error: "), (code, err)
    for w in words:
        assert w in lines[0], (w, lines[0])


@pytest.mark.parametrize("address", ["not a url", "localhost:abc", "http://x", "tcp://[::1", "tcp://",
                                     "host:99999"])
def test_bad_scheduler_address(tmp_path, address):
    out = tmp_path / "s.zarr"
    _refused(*_cli("run", "--grid", TINY, "--out", str(out), "--scheduler", address), "scheduler")
    assert not out.exists()


@pytest.mark.parametrize("address", ["tcp://head:8786", "head:8786", "tls://10.0.0.1:8786",
                                     "tcp://[::1]:8786"])
def test_good_scheduler_address_passes_the_check(address):
    from tiring import checks

    assert checks.scheduler_address(address) == address


def test_plot_unsupported_format(tmp_path):
    _refused(*_cli("plot", QUICK, "--figure", "cloud", "--out", str(tmp_path / "c.xyz")), "xyz")
    assert not (tmp_path / "c.xyz").exists()


def test_plot_and_snapshots_onto_an_existing_file(tmp_path):
    f = tmp_path / "afile"
    f.write_text("keep")
    _refused(*_cli("plot", QUICK, "--figure", "all", "--out", str(f)), "is a file")
    _refused(*_cli("snapshots", "--out", str(f)), "is a file")
    assert f.read_text() == "keep"


def test_plot_radius_nan_and_store_with_only_none(tmp_path):
    _refused(*_cli("plot", QUICK, "--figure", "tuning", "--radius", "nan", "--out",
                   str(tmp_path / "t.png")), "radius")
    grid = tmp_path / "none.toml"
    grid.write_text('algorithms = ["none"]\nn_agents = [5]\nradius = [0.0]\nsensing = [1.0]\n'
                    'seeds = [0]\n[params]\nt_end = 10\nwindow = 1\n')
    out = str(tmp_path / "none.zarr")
    sweep.run_grid(str(grid), out, progress=False)
    _refused(*_cli("plot", out, "--out", str(tmp_path / "figs")), "supports none of the figures")


@pytest.mark.parametrize("args,word", [(["--frames", "100000000"], "frames"), (["--trail", "-1"], "trail"),
                                       (["--frames", "0"], "frames"), (["--fps", "0"], "fps"),
                                       (["--every", "0"], "every"), (["--trail", "nan"], "trail")])
def test_animate_limits(tmp_path, args, word):
    out = tmp_path / "a.gif"
    _refused(*_cli("animate", "--out", str(out), *args), word)
    assert not out.exists()


@pytest.mark.parametrize("value", ["1e308", "1e300", "1e13"])
def test_lengths_beyond_simulation(value):
    _refused(*_cli("run", "--radius", value), "radius")
    _refused(*_cli("run", "--sensing", value), "sensing")


@pytest.mark.parametrize("name,value", [("TIRING_CPU_THREADS", "abc"), ("TIRING_MAX_MEMORY_MB", "abc"),
                                        ("TIRING_MAX_MEMORY_MB", "0"), ("TIRING_PROGRESS_SECONDS", "abc"),
                                        ("TIRING_CLAIM_TTL", "-1"), ("TIRING_MAX_NEIGHBOUR_MB", "nan")])
def test_bad_environment_variable_before_the_store(tmp_path, name, value):
    out = tmp_path / "s.zarr"
    _refused(*_cli("run", "--grid", TINY, "--out", str(out), env={name: value}), name, repr(value))
    assert not out.exists()


def test_env_variables_also_checked_by_the_api(tmp_path, monkeypatch):
    monkeypatch.setenv("TIRING_CLAIM_TTL", "-1")
    with pytest.raises(ConfigError, match="TIRING_CLAIM_TTL"):
        sweep.run_grid(TINY, str(tmp_path / "s.zarr"), progress=False)
    assert not (tmp_path / "s.zarr").exists()


def test_memory_limit_message_in_readable_units(monkeypatch):
    from tiring import Params

    monkeypatch.setenv("TIRING_MAX_MEMORY_MB", "0.001")
    with pytest.raises(ConfigError) as e:
        Params(n_agents=2000)
    assert "0 GiB" not in str(e.value) and "KiB" in str(e.value) and "MiB" in str(e.value)


def test_missing_out_parent_is_created_as_the_readme_says(tmp_path):
    text = open(os.path.join(ROOT, "README.md"), encoding="utf-8").read()
    assert "missing parent\n  folders are created" in text
    out = tmp_path / "a" / "b" / "s.zarr"
    assert S.choose_action(str(out), G.load(TINY))["action"] == "create"
    assert not (tmp_path / "a").exists()  # deciding touched nothing


# ---------------------------------------------------------------- a GPU where there is none

needs_no_gpu = pytest.mark.skipif("runtime.gpu_backend() is not None", reason="this machine has a GPU")


@needs_no_gpu
def test_arch_gpu_without_gpu_exit_2_before_the_store(tmp_path):
    out = tmp_path / "s.zarr"
    _refused(*_cli("run", "--grid", TINY, "--out", str(out), "--arch", "gpu"), "arch", "gpu")
    assert not out.exists()
    _refused(*_cli("run", "--arch", "gpu", "--t-end", "1", "--window", "0.5"), "arch")


@needs_no_gpu
def test_arch_auto_without_gpu_runs_on_the_cpu():
    proc = subprocess.run([sys.executable, "-m", "tiring.cli", "run", "--arch", "auto", "--n-agents", "5",
                           "--t-end", "1", "--window", "0.5", "--seeds", "0:1", "--json"],
                          capture_output=True, text=True, env=ENV, cwd=ROOT, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert '"arch": "x64"' in proc.stdout or '"arch": "cpu"' in proc.stdout, proc.stdout[:300]


@needs_no_gpu
def test_store_that_recorded_gpu_without_done_cells_resumes_on_cpu(tmp_path, capsys, monkeypatch):
    out = str(tmp_path / "s.zarr")
    g = G.load(TINY)
    S.create(out, g, arch="gpu", precision="f64")  # as the earlier tiring left it, then crashed
    # the resume (the whole grid) through tiring.cli.main in this process, whose kernels are
    # built already (a new process would pay Taichi's start and the kernels' load again)
    for name in [k for k in os.environ if k.startswith("TIRING_")]:
        monkeypatch.delenv(name)
    from tiring.cli import main

    with pytest.raises(SystemExit) as e:
        main(["run", "--grid", TINY, "--out", out, "--arch", "cpu"])
        raise SystemExit(0)
    assert e.value.code == 0, capsys.readouterr().err
    assert S.read_attrs(out)["arch"] == "cpu"
    # a store with done cells keeps its arch
    code, err = _cli("run", "--grid", TINY, "--out", out, "--arch", "auto")
    _refused(code, err, "arch", "computed with --arch cpu")
