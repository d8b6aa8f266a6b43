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
# build is off by up to 0.35 in crowded states, tests/test_orca.py). Measured here: 0.027 at 600 s
# and 0.024 at 1000 s. One reason the default precision is f64 (README "Precision").
TOLERANCE = {"orca": 0.05}
