"""Bad plug-ins (issue #20 item 6): each is refused with exit code 2 and one line on stderr, before
any simulation starts, and no store is created or touched.

Every case is a plug-in file named on the command line (``tiring run --methods FILE``) or in a
grid's ``[methods]`` table, or an installed entry point (a dist-info folder written here, found
through PYTHONPATH); the grids point at a fresh ``--out`` that must not appear, and the last
case resumes a real store whose plug-in file changed, which must stay byte for byte as it was.
"""
from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "ENABLE_TAICHI_HEADER_PRINT": "0", "PYTHONPATH": str(ROOT)}

GOOD_AVOID = '''\
@ti.func
def avoid(sw: ti.template(), s, i, u_star):
    return 0.5 * u_star
'''

FIELDS = ('name="{name}", avoid=avoid, caut_min=0.0, caut_max=1.0, caut_scale="linear", '
          'caut_meaning="a test method", needs_neighbours=False')


def plugin_text(name="mine", avoid=GOOD_AVOID, fields=FIELDS) -> str:
    return ("import taichi as ti\nimport tiring\n\n\n" + avoid
            + f"\n\nPLUGINS = [tiring.Method({fields.format(name=name)})]\n")


def cli(args, env=None, timeout=240):
    proc = subprocess.run([sys.executable, "-m", "tiring.cli", *map(str, args)], capture_output=True,
                          text=True, env=env or ENV, timeout=timeout)
    return proc.returncode, proc.stdout, proc.stderr


def assert_refused(rc, err, *words):
    # Taichi's "[Taichi] Starting on arch=..." when a check had to start it (compiling) is its own
    lines = [x for x in err.strip().splitlines() if not x.startswith("[Taichi] Starting on")]
    assert rc == 2, err
    assert len(lines) == 1 and lines[0].startswith("tiring: error: "), err
    assert "Traceback" not in err
    for w in words:
        assert w.lower() in lines[0].lower(), (w, lines[0])


def tree(path: Path) -> dict:
    """Every file under ``path`` with its bytes: to show that a store was not touched."""
    return {str(p.relative_to(path)): p.read_bytes() for p in sorted(path.rglob("*")) if p.is_file()}


def grid_text(algorithms, methods: dict) -> str:
    table = "\n".join(f'{k} = "{v}"' for k, v in methods.items())
    return textwrap.dedent(f"""\
        algorithms = {algorithms!r}
        n_agents = [4]
        radius = [0.05]
        sensing = [0.5]
        seeds = [0]
        [cautiousness]
        count = 2
        [params]
        t_end = 3
        window = 1
        [methods]
        """).replace("'", '"') + table + "\n"


def refuse_both_ways(tmp_path, text, *words, name="mine"):
    """The plug-in file ``text`` named on the command line (a single run) and in a grid: both
    refused (``assert_refused``); the grid's store is not created."""
    plugin = tmp_path / "plugin.py"
    plugin.write_text(text)
    rc, _, err = cli(["run", "--methods", plugin, "--algorithm", name, "--n-agents", "4",
                      "--t-end", "1", "--window", "0", "--seeds", "0"])
    assert_refused(rc, err, *words)
    grid = tmp_path / "grid.toml"
    grid.write_text(grid_text(["none", name], {name: "plugin.py"}))
    out = tmp_path / "store.zarr"
    rc, _, err = cli(["run", "--grid", grid, "--out", out])
    assert_refused(rc, err, *words)
    assert not out.exists()


# ---------------------------------------------------------------- not found

def test_a_missing_file(tmp_path):
    rc, _, err = cli(["run", "--methods", tmp_path / "nope.py", "--algorithm", "mine"])
    assert_refused(rc, err, "nope.py", "not found")
    grid = tmp_path / "grid.toml"
    grid.write_text(grid_text(["none", "mine"], {"mine": "nope.py"}))
    rc, _, err = cli(["run", "--grid", grid, "--out", tmp_path / "s.zarr"])
    assert_refused(rc, err, "nope.py", "not found")
    assert not (tmp_path / "s.zarr").exists()


def test_an_entry_point_whose_module_is_missing(tmp_path):
    """An installed package (its dist-info, as pip writes it) advertising a module it lacks."""
    info = tmp_path / "site" / "ghost_pkg-1.0.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: ghost-pkg\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text("[tiring.methods]\nghost = no_such_module_here:METHOD\n")
    env = {**ENV, "PYTHONPATH": os.pathsep.join([str(tmp_path / "site"), str(ROOT)])}
    rc, _, err = cli(["run", "--algorithm", "ghost", "--t-end", "1", "--window", "0", "--seeds", "0"],
                     env=env)
    assert_refused(rc, err, "ghost", "no_such_module_here")


def test_an_unknown_algorithm_still_names_the_choices(tmp_path):
    rc, _, err = cli(["run", "--algorithm", "nosuchmethod", "--t-end", "1"])
    assert_refused(rc, err, "nosuchmethod", "potential")


# ---------------------------------------------------------------- clashes

def test_a_name_that_is_a_builtins(tmp_path):
    refuse_both_ways(tmp_path, plugin_text(name="potential"), "potential", "built-in",
                     name="potential")


def test_a_name_that_another_plugin_has(tmp_path):
    (tmp_path / "one.py").write_text(plugin_text(name="twin"))
    (tmp_path / "two.py").write_text(plugin_text(name="twin").replace("0.5 * u_star", "0.25 * u_star"))
    rc, _, err = cli(["run", "--methods", tmp_path / "one.py", "--methods", tmp_path / "two.py",
                      "--algorithm", "twin", "--t-end", "1", "--window", "0", "--seeds", "0"])
    assert_refused(rc, err, "twin", "clash")
    grid = tmp_path / "grid.toml"
    grid.write_text(grid_text(["none", "twin"], {"twin": "one.py", "other": "two.py"}))
    rc, _, err = cli(["run", "--grid", grid, "--out", tmp_path / "s.zarr"])
    assert rc == 2 and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "s.zarr").exists()


# ---------------------------------------------------------------- the declaration

def test_a_missing_contract_field(tmp_path):
    fields = FIELDS.replace(', caut_meaning="a test method"', "")
    refuse_both_ways(tmp_path, plugin_text(fields=fields), "caut_meaning")


def test_a_contract_field_of_the_wrong_type(tmp_path):
    refuse_both_ways(tmp_path, plugin_text(fields=FIELDS.replace("caut_min=0.0", 'caut_min="0"')),
                     "caut_min")
    refuse_both_ways(tmp_path, plugin_text(fields=FIELDS.replace("needs_neighbours=False",
                                                                 "needs_neighbours=1")),
                     "needs_neighbours")


def test_an_avoid_that_is_not_a_taichi_function(tmp_path):
    refuse_both_ways(tmp_path, plugin_text(avoid=GOOD_AVOID.replace("@ti.func\n", "")),
                     "avoid", "ti.func")


def test_an_empty_cautiousness_range(tmp_path):
    refuse_both_ways(tmp_path, plugin_text(fields=FIELDS.replace("caut_min=0.0", "caut_min=2.0")),
                     "c_r range", "empty")


def test_a_log_scale_with_a_bound_not_above_zero(tmp_path):
    fields = FIELDS.replace('caut_scale="linear"', 'caut_scale="log"')
    refuse_both_ways(tmp_path, plugin_text(fields=fields), "log")


# ---------------------------------------------------------------- the avoid function itself

def test_an_avoid_taichi_cannot_compile(tmp_path):
    """Taichi's own message, cut down to the plug-in's file and line."""
    broken = GOOD_AVOID.replace("return 0.5 * u_star", "return 0.5 * u_star + undefined_name")
    text = plugin_text(avoid=broken)
    line = 1 + text.splitlines().index("    return 0.5 * u_star + undefined_name")
    refuse_both_ways(tmp_path, text, "plugin.py", f"line {line}", "undefined_name")


def test_an_avoid_that_writes_agent_state(tmp_path):
    writes = GOOD_AVOID.replace("    return 0.5 * u_star",
                                "    sw.vel[s, i] = u_star\n    return 0.5 * u_star")
    refuse_both_ways(tmp_path, plugin_text(avoid=writes), "vel")


# ---------------------------------------------------------------- resume with changed code

def test_resuming_a_store_whose_plugin_changed_is_refused_and_leaves_it_alone(tmp_path):
    plugin = tmp_path / "plugin.py"
    plugin.write_text(plugin_text())
    grid = tmp_path / "grid.toml"
    grid.write_text(grid_text(["none", "mine"], {"mine": "plugin.py"}))
    out = tmp_path / "store.zarr"
    rc, _, err = cli(["run", "--grid", grid, "--out", out])
    assert rc == 0, err
    before = tree(out)
    plugin.write_text(plugin_text().replace("0.5 * u_star", "0.4 * u_star"))
    rc, _, err = cli(["run", "--grid", grid, "--out", out])
    assert_refused(rc, err, "mine", "sha256")
    assert tree(out) == before
    plugin.write_text(plugin_text())  # the same code again: the store is complete, nothing runs
    rc, _, err = cli(["run", "--grid", grid, "--out", out])
    assert rc == 0, err
