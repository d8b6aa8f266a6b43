"""The same kernels on a GPU backend (CUDA, Vulkan or Metal). Skipped where Taichi finds none."""
import functools
import subprocess
import sys

import numpy as np
import pytest

import tiring
from tiring import Params

pytestmark = pytest.mark.gpu


@functools.lru_cache(maxsize=1)
def gpu_found() -> bool:
    code = ("import taichi as ti; ti.init(arch=ti.gpu, log_level=ti.ERROR); "
            "print(ti.lang.impl.current_cfg().arch != ti.cpu)")
    try:
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    except Exception:
        return False
    return out.stdout.strip().endswith("True")


@pytest.fixture(autouse=True)
def _need_gpu():
    if not gpu_found():
        pytest.skip("no GPU backend found by Taichi")


from test_precision import SETTINGS  # one collision-prone setting per method


@pytest.mark.parametrize("algorithm", list(SETTINGS))
def test_gpu_matches_cpu_short_run(algorithm):
    p = Params(algorithm=algorithm, t_end=3.0, window=1.0, **SETTINGS[algorithm])
    cpu = tiring.simulate(p, range(8), arch="cpu", precision="f64", record_every=50)
    gpu = tiring.simulate(p, range(8), arch="gpu", precision="f64", record_every=50)
    np.testing.assert_allclose(gpu.positions, cpu.positions, atol=1e-6)
    np.testing.assert_allclose(gpu.lam, cpu.lam, atol=1e-6)


def test_gpu_bench_runs():
    from tiring import bench

    rep = bench.run(arch="gpu", precision="f32", algorithm="none", quick=True)
    assert rep["rows"] and rep["rows"][0]["agent_steps_per_s"] > 0
