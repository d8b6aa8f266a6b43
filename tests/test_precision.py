"""f32 against f64: mean lambda over 16 seeds at a collision-prone setting (README "Precision")."""
import numpy as np
import pytest

import tiring
from tiring import Params

SETTINGS = {
    "none": dict(radius=0.05),
    "potential": dict(radius=0.1, sensing=0.5, cautiousness=0.2),
    "gyro": dict(radius=0.1, sensing=0.5, cautiousness=0.3),
    "orca": dict(radius=0.1, sensing=0.5, cautiousness=2.0),
    "cbc": dict(radius=0.1, sensing=1.0, cautiousness=1.0),
}


@pytest.mark.parametrize("algorithm", list(SETTINGS))
def test_f32_close_to_f64(algorithm):
    # 600 s: long enough for collisions and avoidance to shape lambda, short enough that f32 and
    # f64 trajectories have not yet decorrelated (at 1000 s orca differed by 0.024, README)
    p = Params(algorithm=algorithm, t_end=600.0, window=200.0, **SETTINGS[algorithm])
    lam = {}
    for precision in ("f64", "f32"):
        res = tiring.simulate(p, range(16), precision=precision)
        assert np.all(np.isfinite(res.lam))
        lam[precision] = res.lam.mean()
    assert abs(lam["f64"] - lam["f32"]) < TOLERANCE.get(algorithm, 0.02), lam


# ORCA is the exception: its linear programs are round-off sensitive in f32 (pyrvo's own float32
# build is off by up to 0.35 in crowded states, tests/test_orca.py). Measured here: 0.030 at 600 s
# and at 1000 s (0.027 and 0.024 while ORCA's struct stayed f64 in f32 runs, before a7e5d19). One reason the default precision is f64 (README "Precision").
TOLERANCE = {"orca": 0.05}


def test_kernel_structs_follow_the_run_precision():
    """Every ti.dataclass in tiring.kernels has the run's float type whenever its module was
    imported: here before ti.init (as a registry check or a plug-in's import does), then under
    f64, then under f32. A member annotated with Python's float stayed f32 in f64 runs (ORCA's
    Agent: tests/test_orca.py's RVO2-f64 comparison failed after tests/test_registry.py)."""
    import subprocess
    import sys

    code = """if True:
        import importlib, pkgutil
        import taichi as ti
        import tiring.kernels as k
        from tiring import runtime
        mods = [importlib.import_module(m.name) for m in pkgutil.walk_packages(k.__path__, 'tiring.kernels.')]
        structs = [v for m in mods for v in vars(m).values() if isinstance(v, ti.lang.struct.StructType)]
        assert len(structs) >= 2, structs
        for precision in ('f64', 'f32', 'f64'):
            runtime.ensure('cpu', precision)
            for st in structs:
                for name, t in st.members.items():
                    t = getattr(t, 'dtype', t)
                    if ti.types.is_real(t):
                        assert str(t) == precision, (precision, name, str(t))
        print('ok', len(structs))
    """
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0 and "ok" in out.stdout, out.stderr[-2000:]
