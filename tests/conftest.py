import os

import pytest

os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "0")

TINY_GRID = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data", "tiny.toml")


@pytest.fixture(scope="session")
def tiny_reference(tmp_path_factory):
    """tests/data/tiny.toml (36 simulations in 6 tasks) swept once, in this process, uninterrupted:
    the reference store that test_sweep, test_reliability and test_lost_values compare against.
    Tests copy it before they damage or resume anything; they may only read it (a rerun of the
    complete store, which computes nothing, is reading)."""
    from tiring import sweep

    out = str(tmp_path_factory.mktemp("tiny-ref") / "ref.zarr")
    summary = sweep.run_grid(TINY_GRID, out, progress=False)
    assert summary["complete"] and summary["tasks_run"] == 6
    return out
