"""The split step's serial pieces, each timed alone on a real state (one thread, hot caches).

    python benchmarks/split_serial_pieces.py [--method potential] [--agents 5000] [--steps 1000]

Runs ``tiring.bench.large_spec``'s swarm (SPEC start, the paper's c_r, r = 0.15, l_r = 1, the
spatial hash, f64) for --steps steps with TIRING_SPLIT_STEP=on, keeps the state the split step
ran on, then times kernels that repeat one piece of a step on it 200 times (the fastest of 5):
the grid build (``spatial_hash.build_grid``) and its parts, the rule's desired input, the
respawn marks' clear, the delay buffer, the lists' cap and one metric sample. These are the
parts of a step that the split step runs on one thread (tiring/kernels/split_step.py): the
sizes that bound its gain over one thread (Amdahl). In the split step the same pieces read
data the other thread has just written, so they take longer there than here.
"""
import argparse
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import taichi as ti  # noqa: E402

import tiring  # noqa: E402
from tiring import bench, stage  # noqa: E402
from tiring.kernels import collisions, common, spatial_hash as grid, step  # noqa: E402


@ti.func
def f_build(st: ti.template(), s, k):
    grid.build_grid(st, s)


@ti.func
def f_box(st: ti.template(), s, k):
    lo = st.pos[s, 0]  # build_grid's first loop
    hi = st.pos[s, 0]
    for i in range(1, st.N):
        lo = ti.min(lo, st.pos[s, i])
        hi = ti.max(hi, st.pos[s, i])
    # the result feeds a store (so the loop stays) that leaves the corner as it was for the
    # pieces timed after this one
    st.grid_corner[s] = ti.select(lo[0] > hi[0], lo, st.grid_corner[s])


@ti.func
def f_keys(st: ti.template(), s, k):
    for i in range(st.N):
        st.grid_key[s, i] = grid.cell_key(st, s, st.pos[s, i])


@ti.func
def f_clear_prefix(st: ti.template(), s, k):
    used = grid.used_buckets(st, s)
    for b in range(used):
        st.grid_start[s, b] = 0
    grid.bucket_ends(st, s, used)


@ti.func
def f_desired(st: ti.template(), s, k):
    common.desired_inputs(st, s, k)


@ti.func
def f_clear_marks(st: ti.template(), s, k):
    collisions.clear_respawned(st, s)


@ti.func
def f_history(st: ti.template(), s, k):
    step.push_history(st, s, k)


@ti.func
def f_cap(st: ti.template(), s, k):
    st.nbr_need[s] = ti.max(st.nbr_need[s], grid.cap_lists(st, s))


@ti.func
def f_sample(st: ti.template(), s, k):
    st.win_first[s] = 0
    st.sample_every[s] = 1
    step.sample_metrics(st, s, k)


PIECES = [("build_grid (whole)", f_build), ("  bounding box", f_box), ("  cell keys", f_keys),
          ("  clear + prefix sum (used buckets)", f_clear_prefix), ("desired input (rule)", f_desired),
          ("respawn marks' clear", f_clear_marks), ("delay buffer (push_history)", f_history),
          ("lists' cap (cap_lists)", f_cap), ("one metric sample", f_sample)]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--method", default="potential")
    ap.add_argument("--agents", type=int, default=5000)
    ap.add_argument("--steps", type=int, default=1000)
    a = ap.parse_args()
    os.environ["TIRING_SPLIT_STEP"] = "on"
    kept = {}
    real = stage.split_kernel

    def keeping(*args):
        kernel = real(*args)

        def call(state, *rest):
            kept["state"] = state
            return kernel(state, *rest)
        return call

    stage.split_kernel = keeping
    p = tiring.Params(**bench.large_spec(a.method, a.steps, n_agents=a.agents)["params"])
    tiring.simulate(p, [0], precision="f64")
    if "state" not in kept:
        sys.exit("the split step did not run (needs 2 threads and the spatial hash)")
    state = kept["state"]
    N = state.N
    print(f"{a.method} N = {N} after {a.steps} steps: T = {state.T}, K = {state.K}, grid "
          f"{state.grid_gx.to_numpy()[0]} x {state.grid_gy.to_numpy()[0]} cells "
          f"({'own buckets' if state.grid_direct.to_numpy()[0] else 'shared buckets'})")
    for name, piece in PIECES:
        @ti.kernel
        def repeat(st: ti.template(), reps: ti.i32):
            for _ in range(1):
                for r in range(reps):
                    piece(st, 0, st.step[0] - 1)
        repeat(state, 2)
        best = 1e9
        for _ in range(5):
            t0 = time.perf_counter()
            repeat(state, 200)
            best = min(best, (time.perf_counter() - t0) / 200)
        print(f"{name:<38}{best * 1e6:8.1f} us per step ({best * 1e9 / N:5.2f} ns per agent)")


if __name__ == "__main__":
    main()
