"""ORCA (SPEC 4 `orca`, issue 4) against RVO2.

References:
  * pyrvo: RVO2's C++ in float32, `RVOSimulator.do_step`; the agent's velocity afterwards is the
    linear-program result.
  * RVO2 in float64: the very sources pyrvo ships (site-packages/pyrvo/src), with `float` turned
    into `double`, compiled here once with g++ (skipped without a compiler). It separates our
    algorithm from pyrvo's float32 rounding: near-tangent lines (linear program 1's discriminant
    close to 0) amplify float32 round-off to ~sqrt(eps32) * v_0 ~ 3e-5, beyond the 1e-5 tolerance,
    and near-parallel lines in linear program 3 (jams) to O(v_0). Ours equals this build to ~3e-16
    (same order of operations, RVO2's reciprocal divisions), so every agent beyond 1e-5 from
    pyrvo is shown to be one where pyrvo is at least as far from its own double-precision build.

Inputs are rounded to float32 first, so every implementation sees identical states. pyrvo's
neighbour test is strict (d^2 < neighbor_dist^2) and ours is d <= l_r: pyrvo gets
neighbor_dist = l_r (1 + 1e-5), and generated states keep every pair out of the band
(l_r, l_r (1 + 2e-5)] (boundary pairs sit at exactly l_r).
"""
import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
import time

import numpy as np
import pytest

import tiring

pyrvo = pytest.importorskip("pyrvo")

N = 20
B = 250  # swarms per control() call: every call shares one compiled kernel and one state
NUDGE = 1e-5
TOL = 1e-5  # absolute, length/s: pyrvo's float32 against our float64
A_FREE = 1e3  # a_max large enough that the clip never acts (|u| <= 2 v_max / dt ~ 33)


def f32(a):
    return np.asarray(a, dtype=np.float32).astype(np.float64)


# ---------------------------------------------------------------- references

def pyrvo_velocities(params, pos, vel, pref, dt):
    """RVO2 (pyrvo, float32) new velocities [B, N, 2]: one simulator per swarm."""
    out = np.empty_like(pos)
    n = pos.shape[1]
    neighbor_dist = params.sensing * (1.0 + NUDGE)
    radius = params.safety_distance / 2.0
    for b in range(pos.shape[0]):
        sim = pyrvo.RVOSimulator(dt, neighbor_dist, n, params.cautiousness, 1.0, radius, params.v0)
        for i in range(n):
            sim.add_agent(tuple(pos[b, i]), neighbor_dist, n, params.cautiousness, 1.0, radius,
                          params.v0, tuple(vel[b, i]))
            sim.set_agent_pref_velocity(i, tuple(pref[b, i]))
        sim.do_step()
        for i in range(n):
            out[b, i] = sim.get_agent_velocity(i).to_tuple()
    return out


_DRIVER = r"""
#include "RVOSimulator.h"
#include "Vector2.h"
extern "C" void rvo2_velocities(int n_swarms, int n_agents, const double *pos, const double *vel,
                                const double *pref, double time_step, double neighbor_dist,
                                double radius, double time_horizon, double max_speed,
                                double *out) {
  for (int b = 0; b < n_swarms; ++b) {
    RVO::RVOSimulator sim(time_step, neighbor_dist, n_agents, time_horizon, 1.0, radius,
                          max_speed);
    for (int i = 0; i < n_agents; ++i) {
      const int k = 2 * (b * n_agents + i);
      sim.addAgent(RVO::Vector2(pos[k], pos[k + 1]), neighbor_dist, n_agents, time_horizon, 1.0,
                   radius, max_speed, RVO::Vector2(vel[k], vel[k + 1]));
      sim.setAgentPrefVelocity(i, RVO::Vector2(pref[k], pref[k + 1]));
    }
    sim.doStep();
    for (int i = 0; i < n_agents; ++i) {
      const RVO::Vector2 w = sim.getAgentVelocity(i);
      out[2 * (b * n_agents + i)] = w.x();
      out[2 * (b * n_agents + i) + 1] = w.y();
    }
  }
}
"""


def _build_rvo2_f64():
    """Compile pyrvo's RVO2 sources in double precision; the ctypes function, or None."""
    import re

    src = os.path.join(os.path.dirname(pyrvo.__file__), "src")
    cxx = shutil.which("g++") or shutil.which("c++")
    if cxx is None or not os.path.isdir(src):
        return None
    names = ["Agent.cc", "KdTree.cc", "Line.cc", "Obstacle.cc", "RVOSimulator.cc", "Vector2.cc"]
    headers = [f for f in os.listdir(src) if f.endswith(".h")]
    digest = hashlib.sha1(_DRIVER.encode())
    for f in sorted(names + headers):
        with open(os.path.join(src, f), "rb") as fh:
            digest.update(fh.read())
    build = os.path.join(tempfile.gettempdir(), f"tiring_rvo2_f64_{digest.hexdigest()[:12]}")
    lib = os.path.join(build, "librvo2_f64.so")
    if not os.path.exists(lib):
        work = tempfile.mkdtemp(prefix="rvo2_f64_")
        for f in names + headers:
            with open(os.path.join(src, f)) as fh:
                text = fh.read()
            text = re.sub(r"\bfloat\b", "double", text)
            text = re.sub(r"\b(\d+\.\d*)F\b", r"\1", text)
            with open(os.path.join(work, f), "w") as fh:
                fh.write(text)
        with open(os.path.join(work, "Export.h"), "w") as fh:
            fh.write("#define RVO_EXPORT\n")
        with open(os.path.join(work, "driver.cc"), "w") as fh:
            fh.write(_DRIVER)
        tmp_lib = os.path.join(work, "librvo2_f64.so")
        cmd = [cxx, "-O2", "-shared", "-fPIC", "-I", work, "-o", tmp_lib] + \
            [os.path.join(work, f) for f in names + ["driver.cc"]]
        if subprocess.run(cmd, capture_output=True).returncode != 0:
            return None
        os.makedirs(build, exist_ok=True)
        os.replace(tmp_lib, lib)
    dll = ctypes.CDLL(lib)
    fn = dll.rvo2_velocities
    dp = ctypes.POINTER(ctypes.c_double)
    fn.argtypes = [ctypes.c_int, ctypes.c_int, dp, dp, dp] + [ctypes.c_double] * 5 + [dp]
    fn.restype = None
    return fn


@pytest.fixture(scope="module")
def rvo2_f64():
    fn = _build_rvo2_f64()

    def run(params, pos, vel, pref, dt):
        if fn is None:
            return None
        dp = ctypes.POINTER(ctypes.c_double)
        arrays = [np.ascontiguousarray(a, dtype=np.float64) for a in (pos, vel, pref)]
        out = np.empty_like(arrays[0])
        fn(arrays[0].shape[0], arrays[0].shape[1], *[a.ctypes.data_as(dp) for a in arrays], dt,
           params.sensing * (1.0 + NUDGE), params.safety_distance / 2.0, params.cautiousness,
           params.v0, out.ctypes.data_as(dp))
        return out

    return run


# ---------------------------------------------------------------- states

def pair_band_ok(pos, l_r):
    """No pair in the ambiguous band (l_r, l_r (1 + 2 NUDGE)] and no coincident agents."""
    d = np.linalg.norm(pos[:, :, None] - pos[:, None, :], axis=-1)
    off = ~np.eye(pos.shape[1], dtype=bool)
    band = (d > l_r) & (d <= l_r * (1 + 2 * NUDGE)) & off
    return ~(band.any(axis=(1, 2)) | ((d == 0) & off).any(axis=(1, 2)))


def random_velocities(rng, shape, v0, speed_max):
    heading = rng.uniform(0, 2 * np.pi, shape)
    speed = rng.uniform(0, speed_max, shape)
    return np.stack([speed * np.cos(heading), speed * np.sin(heading)], axis=-1)


def lattice_pairs(rng, centre_spacing, shape):
    """Pair centres on a coarse lattice [B, N//2, 2] (pairs far beyond each other's sensing)."""
    Bn, half = shape
    side = int(np.ceil(np.sqrt(half)))
    k = np.arange(half)
    grid = np.stack([k % side, k // side], axis=-1) * centre_spacing
    return np.broadcast_to(grid, (Bn, half, 2)) + rng.uniform(-0.1, 0.1, (Bn, 1, 2))


def case(name, rng):
    """(params, pos, vel, ustar) for one family of B swarms, float32-representable."""
    if name == "sparse":
        p = tiring.Params(algorithm="orca", radius=0.05, sensing=1.0, cautiousness=2.0, a_max=A_FREE)
        pos = rng.uniform(-4, 4, (B, N, 2))
        vel = random_velocities(rng, (B, N), p.v0, 2 * p.v0)
        ustar = rng.normal(0, 0.5, (B, N, 2))
    elif name == "dense":
        p = tiring.Params(algorithm="orca", radius=0.1, sensing=1.0, cautiousness=1.0, a_max=A_FREE)
        pos = rng.uniform(-0.6, 0.6, (B, N, 2))
        vel = random_velocities(rng, (B, N), p.v0, 2 * p.v0)
        ustar = rng.normal(0, 2.0, (B, N, 2))
    elif name == "at_v0":
        # |v| = v_0 exactly in both precisions: v_0 = 5/32 and velocities (+-3, +-4)/32, (+-5, 0)/32
        p = tiring.Params(algorithm="orca", radius=0.08, sensing=0.8, cautiousness=3.0, v0=5 / 32,
                          a_max=A_FREE)
        dirs = np.array([[3, 4], [4, 3], [5, 0], [0, 5], [-3, 4], [-4, -3], [0, -5], [-5, 0],
                         [3, -4], [-4, 3], [4, -3], [-3, -4]]) / 32.0
        pos = rng.uniform(-1.5, 1.5, (B, N, 2))
        vel = dirs[rng.integers(0, len(dirs), (B, N))]
        ustar = rng.normal(0, 0.5, (B, N, 2)) * (rng.random((B, N, 1)) < 0.5)  # half: pref = v
    elif name == "boundary":
        # a lattice of spacing exactly l_r = 0.5 (dyadic coordinates): axis neighbours at d = l_r
        p = tiring.Params(algorithm="orca", radius=0.1, sensing=0.5, cautiousness=2.0, a_max=A_FREE)
        k = np.arange(N)
        grid = np.stack([k % 5, k // 5], axis=-1) * 0.5
        corner = np.round(rng.uniform(-2, 2, (B, 1, 2)) * 1024) / 1024
        pos = grid + corner
        vel = random_velocities(rng, (B, N), p.v0, 2 * p.v0)
        ustar = rng.normal(0, 0.5, (B, N, 2))
    elif name == "head_on":
        # pairs approaching along the line through them. Axis-aligned pairs are exactly head-on
        # in both precisions (det(relative_position, w) = 0: the right leg); oblique pairs carry
        # a lateral offset of 1e-3 to 1e-2 of their distance, so that the leg RVO2 picks is not
        # decided by round-off (exactly head-on oblique pairs are a tie float32 and float64 break
        # differently)
        p = tiring.Params(algorithm="orca", radius=0.1, sensing=1.0, cautiousness=2.0, a_max=A_FREE)
        half = N // 2
        centres = np.round(lattice_pairs(rng, 3.0, (B, half)) * 256) / 256
        oblique = rng.random((B, half, 1)) < 0.5
        angle = np.where(oblique[..., 0], rng.uniform(0, 2 * np.pi, (B, half)),
                         rng.integers(0, 4, (B, half)) * np.pi / 2)
        axis = np.round(np.stack([np.cos(angle), np.sin(angle)], axis=-1), 12)
        normal = np.stack([-axis[..., 1], axis[..., 0]], axis=-1)
        gap = np.round(rng.uniform(p.safety_distance * 1.01, p.sensing, (B, half, 1)) * 512) / 1024
        lateral = np.where(oblique, rng.choice([-1, 1], (B, half, 1)) *
                           rng.uniform(1e-3, 1e-2, (B, half, 1)), 0.0) * gap
        speed = np.round(rng.uniform(0.5, 2.0, (B, half, 1)) * 64) / 64 * p.v0
        pos = np.concatenate([centres - gap * axis - lateral * normal,
                              centres + gap * axis + lateral * normal], axis=1)
        vel = np.concatenate([speed * axis, -speed * axis], axis=1)
        ustar = np.zeros((B, N, 2))
    elif name == "overlap":
        # pairs and triples closer than D_s: RVO2's collision branch with the simulator's dt
        p = tiring.Params(algorithm="orca", radius=0.1, sensing=1.0, cautiousness=1.5, a_max=A_FREE)
        centres = lattice_pairs(rng, 3.0, (B, N // 2))
        offset = random_velocities(rng, (B, N // 2), 1.0, 1.0) * p.safety_distance * 0.99 / 2
        pos = np.concatenate([centres - offset, centres + offset], axis=1)
        pos[:, -1] = pos[:, 0] + rng.uniform(-1, 1, (B, 2)) * p.safety_distance * 0.5  # a triple
        vel = random_velocities(rng, (B, N), p.v0, 2 * p.v0)
        ustar = rng.normal(0, 0.5, (B, N, 2))
    elif name == "crowd":
        # a jam: everyone overlaps several others and heads inwards, so linear program 2 fails
        p = tiring.Params(algorithm="orca", radius=0.15, sensing=1.0, cautiousness=5.0, a_max=A_FREE)
        pos = rng.uniform(-0.4, 0.4, (B, N, 2))
        vel = -pos / np.linalg.norm(pos, axis=-1, keepdims=True) * p.v0 * rng.uniform(1, 2, (B, N, 1))
        ustar = rng.normal(0, 1.0, (B, N, 2))
    else:
        raise KeyError(name)
    pos, vel, ustar = f32(pos), f32(vel), f32(ustar)
    ok = pair_band_ok(pos, p.sensing)
    assert ok.mean() > 0.9, name
    # replace the few swarms with an ambiguous pair by copies of good ones (keeps B fixed)
    good = np.flatnonzero(ok)
    idx = np.where(ok, np.arange(B), good[np.arange(B) % len(good)])
    return p, pos[idx], vel[idx], ustar[idx]


CASES = ["sparse", "dense", "at_v0", "boundary", "head_on", "overlap", "crowd"]


def lp3_count():
    """LP3 agent-steps of the last control() batch, read from the ORCA state the engine keeps
    cached (N agents, H = 1 history slot; S may be padded beyond B)."""
    from tiring.kernels import cache

    for state in reversed(list(cache._states.values())):
        if state.method == "orca" and state.N == N and state.H == 1 and state.S >= B:
            return int(state.lp3.to_numpy()[:B].sum())
    return -1


@pytest.fixture(scope="module")
def compared(rvo2_f64):
    """Every case: ours (tiring.control), pyrvo and RVO2-f64 velocities, and LP3 counts."""
    rng = np.random.default_rng(20260413)
    out = {}
    for name in CASES:
        p, pos, vel, ustar = case(name, rng)
        dt = float(np.float32(p.time_step))
        u = tiring.control(p, pos, vel, ustar, dt=dt)
        lp3 = lp3_count()
        ours = vel + dt * u
        pref = vel + dt * ustar
        ref32 = pyrvo_velocities(p, pos, vel, f32(pref), dt)
        ref64 = rvo2_f64(p, pos, vel, pref, dt)
        out[name] = dict(params=p, pos=pos, vel=vel, ustar=ustar, dt=dt, ours=ours, ref32=ref32,
                         ref64=ref64, lp3=lp3, u=u)
    return out


# ---------------------------------------------------------------- tests

def test_enough_states(compared):
    assert len(compared) * B >= 1000


WELL_CONDITIONED = ("sparse", "at_v0", "boundary", "head_on")


def test_against_pyrvo(compared):
    """|ours - pyrvo| <= 1e-5 per agent, except where pyrvo's float32 result is itself further
    than that from RVO2 in double precision (near-tangent lines, near-parallel lines in LP3)."""
    have64 = all(c["ref64"] is not None for c in compared.values())
    lines = []
    worst = (0.0, None)
    n_agents = n_over = 0
    for name, c in compared.items():
        err = np.abs(c["ours"] - c["ref32"]).max(axis=-1)
        over = err > TOL
        n_agents += err.size
        n_over += int(over.sum())
        k = np.unravel_index(np.argmax(err), err.shape)
        if err[k] > worst[0]:
            worst = (float(err[k]), (name, int(k[0]), int(k[1])))
        text = f"  {name:9s} max |ours - pyrvo| = {err.max():.2e}, beyond {TOL:g}: {int(over.sum()):4d}"
        if have64:
            own = np.abs(c["ref32"] - c["ref64"]).max(axis=-1)
            # an agent beyond 1e-5 must be one where pyrvo is at least as far from its own f64 build
            assert np.all(err[over] <= own[over] + 1e-7), name
            text += f", max |pyrvo - RVO2 f64| = {own.max():.2e}"
        lines.append(text + f", LP3 agent-steps = {c['lp3']}")
        if name in WELL_CONDITIONED:
            assert over.mean() <= 1e-3, name
    print(f"\nORCA vs pyrvo (float32) over {n_agents} agents in {len(compared) * B} swarm states:")
    print("\n".join(lines))
    print(f"  worst |ours - pyrvo| = {worst[0]:.3e} at {worst[1]}; {n_over} agents "
          f"({100 * n_over / n_agents:.2f} %) beyond {TOL:g}"
          + (", every one where pyrvo's float32 is as far from RVO2 in f64" if have64 else ""))
    assert n_over <= 0.02 * n_agents


def test_against_rvo2_double(compared):
    """The same algorithm: ours equals RVO2 compiled in double precision to round-off."""
    if any(c["ref64"] is None for c in compared.values()):
        pytest.skip("no C++ compiler to build RVO2 in double precision")
    worst = max(float(np.abs(c["ours"] - c["ref64"]).max()) for c in compared.values())
    print(f"\nworst |ours - RVO2 f64| = {worst:.3e}")
    assert worst < 1e-7  # round-off only (LP3 in a jam amplifies float64 round-off to ~1e-8)


def test_cases_exercise_branches(compared):
    """LP3 happens (and only) where it should; boundary neighbours and overlaps act."""
    assert compared["sparse"]["lp3"] >= 0
    assert compared["crowd"]["lp3"] > 100
    assert compared["dense"]["lp3"] > 0
    assert compared["head_on"]["lp3"] == 0
    for name in ("head_on", "overlap", "boundary"):
        c = compared[name]
        moved = np.abs(c["ours"] - (c["vel"] + c["dt"] * c["ustar"])).max(axis=-1)
        assert (moved > 1e-3).mean() > 0.2, name  # avoidance changed many velocities
    # every result respects the speed limit |v_safe| <= v_0 (LP3 in a jam: round-off ~1e-8)
    for c in compared.values():
        assert np.all(np.linalg.norm(c["ours"], axis=-1) <= c["params"].v0 * (1 + 1e-6))


def test_boundary_neighbours_count(compared):
    """Neighbours at exactly d = l_r are avoided: shrinking l_r by 1e-9 changes the answer."""
    c = compared["boundary"]
    p = c["params"]
    u_in = c["u"]
    u_out = tiring.control(p.replace(sensing=p.sensing * (1 - 1e-9)), c["pos"], c["vel"], c["ustar"],
                           dt=c["dt"])
    assert np.abs(u_in - u_out).max() > 1e-3


def test_clip_active(compared):
    """With the default a_max the engine returns clip((v_safe - v) / dt, a_max)."""
    c = compared["dense"]
    p = c["params"].replace(a_max=0.6)
    u = tiring.control(p, c["pos"], c["vel"], c["ustar"], dt=c["dt"])
    free = (c["ours"] - c["vel"]) / c["dt"]
    norm = np.linalg.norm(free, axis=-1, keepdims=True)
    expect = np.where(norm > 0.6, free * (0.6 / np.maximum(norm, 1e-300)), free)
    assert (norm > 0.6).mean() > 0.3  # the clip is active for many agents
    assert np.abs(u - expect).max() < 1e-9


# the whole run records every RECORD_EVERY steps like test_repeatable_after_other_runs, so the two
# share one allocated state and its compiled kernels (ORCA's step kernel: about 16 CPU-s to build)
RECORD_EVERY = 2000


def _whole_run(t_end, window):
    p = tiring.Params(algorithm="orca", radius=0.05, sensing=0.5, cautiousness=2.0, t_end=t_end,
                      window=window)
    t0 = time.perf_counter()
    res = tiring.simulate(p, range(4), record_every=RECORD_EVERY)
    wall = time.perf_counter() - t0
    print(f"\norca r=0.05 l_r=0.5 c_r=2, t_end={t_end}, 4 seeds: {wall:.1f} s wall")
    print(f"  lambda     {np.round(res.lam, 4).tolist()}")
    print(f"  collisions {res.collisions.tolist()} (window {res.collisions_window.tolist()})")
    print(f"  LP3        {res.lp3.tolist()}")
    print(f"  min dist   {np.round(res.min_distance, 4).tolist()}  (D_s = {p.safety_distance:.3f})")
    assert np.all(np.isfinite(res.lam)) and np.all((res.lam >= 0) & (res.lam <= 1))
    assert np.all(res.collisions >= res.collisions_window)
    assert np.all(res.lp3 >= 0)
    assert np.all(res.brakes == 0)
    assert np.all(res.speed <= p.v0 * (1 + 1e-9))  # ORCA never exceeds max_speed = v_0
    return res


def test_whole_run():
    """The whole run of the issue: 12000 s (about 15 s here, so not marked slow)."""
    _whole_run(12000.0, 2000.0)


def test_repeatable_after_other_runs():
    """The neighbour order kept between steps only seeds the sort: a run gives the same numbers
    whatever ran before it in the same state (here: itself, and a run from other seeds)."""
    p = tiring.Params(algorithm="orca", radius=0.05, sensing=0.5, cautiousness=2.0, t_end=300.0,
                      window=100.0)
    first = tiring.simulate(p, range(4), record_every=RECORD_EVERY)
    tiring.simulate(p, range(10, 14), record_every=RECORD_EVERY)  # the same cached state
    again = tiring.simulate(p, range(4), record_every=RECORD_EVERY)
    assert np.array_equal(first.positions, again.positions)
    assert np.array_equal(first.lp3, again.lp3)
