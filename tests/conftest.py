import os

import pytest

os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "0")

if os.environ.get("PYTEST_XDIST_WORKER"):
    # each pytest-xdist worker (and the tiring processes its tests start) keeps Taichi's offline
    # kernel cache in a folder of its own: a process writes the cache under a lock file when it
    # exits, and one that finds another process's lock warns on stderr (after the last line that
    # test_interrupt reads) and keeps its kernels out of the cache
    import taichi as ti

    _base = (os.environ.get("TI_OFFLINE_CACHE_FILE_PATH")
             or ti.lang.impl.default_cfg().offline_cache_file_path)
    os.environ["TI_OFFLINE_CACHE_FILE_PATH"] = os.path.join(
        _base, "pytest-" + os.environ["PYTEST_XDIST_WORKER"])

# The test files, slowest first: under pytest-xdist (pyproject.toml: two workers, each file whole
# in one of them) the files are handed out in this order, so that no long file starts last while
# the other worker idles. Seconds single-process, cold kernel cache, on a shared 2-core machine
# (1610 s in all): spatial_hash 232, plugins 228, tune 138, plugin_registry 126, sweep 108,
# precision 104, cbc 82, reliability 69, bad_input 67, plugins_bad 63, inputs 53, plots 47,
# orca 41, engine 39, properties 37, interrupt 31, pairs 27; the rest under 20 each, after these
# in their usual order. split_step: 174 s cold, 40 s warm (2026-12-22, load about 4).
SLOWEST_FIRST = ["test_spatial_hash.py", "test_plugins.py", "test_split_step.py", "test_tune.py", "test_plugin_registry.py",
                 "test_sweep.py", "test_precision.py", "test_cbc.py", "test_reliability.py",
                 "test_bad_input.py", "test_plugins_bad.py", "test_inputs.py", "test_plots.py",
                 "test_orca.py", "test_engine.py", "test_properties.py", "test_interrupt.py",
                 "test_pairs.py"]


def pytest_collection_modifyitems(config, items):
    if hasattr(config, "workerinput"):  # a pytest-xdist worker; a single process keeps file order
        rank = {name: i for i, name in enumerate(SLOWEST_FIRST)}
        items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: tests keep their order


TINY_GRID = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data", "tiny.toml")


@pytest.fixture(scope="session")
def tiny_reference(tmp_path_factory):
    """tests/data/tiny.toml (36 simulations in 6 tasks) swept once per test process (each
    pytest-xdist worker that runs a file using it), in that process, uninterrupted:
    the reference store that test_sweep, test_reliability and test_lost_values compare against.
    Tests copy it before they damage or resume anything; they may only read it (a rerun of the
    complete store, which computes nothing, is reading)."""
    from tiring import sweep

    out = str(tmp_path_factory.mktemp("tiny-ref") / "ref.zarr")
    summary = sweep.run_grid(TINY_GRID, out, progress=False)
    assert summary["complete"] and summary["tasks_run"] == 6
    return out
