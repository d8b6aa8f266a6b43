"""``tiring.control`` for potential and gyro against the numpy model, to 1e-9 in f64."""
import numpy as np
import pytest

import tiring
from tiring import reference
from tiring.params import Params


def random_states(B, N, rng, spread=1.5, speed=0.2):
    pos = rng.uniform(-spread, spread, (B, N, 2))
    vel = rng.normal(0, speed, (B, N, 2))
    ustar = rng.normal(0, 0.3, (B, N, 2))
    return pos, vel, ustar


@pytest.mark.parametrize("algorithm", ["potential", "gyro"])
@pytest.mark.parametrize("sensing,caut", [(0.5, 0.3), (1.0, 1.0), (0.0, 0.5), (3.0, 0.05)])
def test_control_matches_numpy(algorithm, sensing, caut):
    rng = np.random.default_rng(hash((algorithm, sensing)) % 2**32)
    p = Params(algorithm=algorithm, n_agents=12, sensing=sensing, cautiousness=caut, a_max=0.6)
    pos, vel, ustar = random_states(200, 12, rng)
    u = tiring.control(p, pos, vel, ustar)
    ref = reference.clip(reference.AVOID[algorithm](pos, vel, ustar, sensing, caut), 0.6)
    np.testing.assert_allclose(u, ref, atol=1e-9, rtol=0)
    # with a large a_max the clip is inactive and F itself is compared
    p_big = p.replace(a_max=1e9)
    np.testing.assert_allclose(tiring.control(p_big, pos, vel, ustar),
                               reference.AVOID[algorithm](pos, vel, ustar, sensing, caut), atol=1e-9)


def test_special_cases():
    big = dict(a_max=1e9, sensing=1.0, cautiousness=0.5, n_agents=3)
    pos = np.array([[[0.0, 0.0], [0.0, 0.0], [5.0, 5.0]]])  # 0 and 1 coincide, 2 isolated
    vel = np.array([[[0.0, 0.0], [0.1, 0.0], [0.1, 0.0]]])  # agent 0 at rest
    ustar = np.array([[[0.01, 0.02], [0.03, 0.04], [0.05, 0.06]]])
    U0 = 2 * 0.5 / 1.0  # U(0)
    u = tiring.control(Params(algorithm="potential", **big), pos, vel, ustar)
    np.testing.assert_allclose(u[0, 0], ustar[0, 0] + [U0, 0.0])  # lower index pushed to +x
    np.testing.assert_allclose(u[0, 1], ustar[0, 1] - [U0, 0.0])
    np.testing.assert_allclose(u[0, 2], ustar[0, 2])  # empty neighbourhood
    g = tiring.control(Params(algorithm="gyro", **big), pos, vel, ustar)
    np.testing.assert_allclose(g[0, 0], ustar[0, 0])  # zero speed: no term
    np.testing.assert_allclose(g[0, 1], ustar[0, 1] + [0.0, U0])  # cross = 0: steer left
    np.testing.assert_allclose(g[0, 2], ustar[0, 2])
    # head-on: agent 0 moving +x towards agent 1 steers left (+y)
    pos = np.array([[[0.0, 0.0], [0.5, 0.0], [9.0, 9.0]]])
    vel = np.array([[[0.1, 0.0], [-0.1, 0.0], [0.0, 0.1]]])
    g = tiring.control(Params(algorithm="gyro", **big), pos, vel, np.zeros((1, 3, 2)))
    U = 2 * 0.5 * np.exp(-1.0)
    np.testing.assert_allclose(g[0, 0], [0.0, U])
    np.testing.assert_allclose(g[0, 1], [0.0, -U])  # its left is -y


def test_potential_repels():
    pos = np.array([[[0.0, 0.0], [0.3, 0.0]]])
    u = tiring.control(Params(algorithm="potential", n_agents=2, sensing=1.0, cautiousness=0.5),
                       pos, np.zeros((1, 2, 2)), np.zeros((1, 2, 2)))
    assert u[0, 0, 0] < 0 and u[0, 1, 0] > 0


def test_clip_scales_to_a_max():
    pos = np.array([[[0.0, 0.0], [9.0, 0.0]]])
    ustar = np.array([[[3.0, 4.0], [0.1, 0.0]]])
    u = tiring.control(Params(algorithm="none", n_agents=2, a_max=0.5), pos, np.zeros((1, 2, 2)), ustar)
    np.testing.assert_allclose(u[0, 0], [0.3, 0.4])
    np.testing.assert_allclose(u[0, 1], [0.1, 0.0])
