"""The fields of a batch of S independent swarms of N agents.

Every array has the swarm dimension first. Shapes and units:
  pos, vel:        [S, N] vec2, length units and length/s (the current state)
  ustar:           [S, N] vec2, length/s^2, the desired input u* of SPEC 2.2
  u:               [S, N] vec2, length/s^2, the applied input after avoidance and clip
  hist:            [S, H, N] vec2, length units: ring buffer of past positions; slot t mod (D+1)
                   holds the state at time t*dt (D = the swarm's delay in steps, H >= D+1)
  nbr:             [S, N, K] i32, neighbour indices of each agent in ascending order
  nbr_count:       [S, N] i32, how many of nbr are valid
  nbr_need:        [S] i32, the largest neighbour count seen (> K means the list overflowed)
  per-swarm data:  radius, sensing, caut, dt, alpha, beta, v0, a_max  ([S] float)
                   delay_steps, n_steps, win_first, sample_every, collide  ([S] i32)
  counters:        step, collisions, collisions_window, failed_step, n_samples ([S] i32), then
                   the method's declared counters ([S] i32 each)
  accumulators:    sum_phi, sum_tau, sum_radius, sum_speed ([S] f64), the rule's window
                   metrics ([S] f64 each), min_d2 ([S] float, squared length units)
  collision scan:  scan_d (closest pair at the last scan), travel (farthest move since) ([S] float)
  rec_pos, rec_vel: [S, R, N] vec2, recorded states of the current chunk (R = 1 when unused)
  respawned:       [S, N] i32, 1 for the agents that respawned in the current collision pass
Then the fields only one part of the engine uses, each group commented where it is made: the
spatial hash's grid and its collision pass's buffers, the all-pairs mode's Verlet pair lists, and
the scratch fields that the batch's method and rule declare (``tiring.registry.Scratch``, docs/METHODS.md): only
those of the method and rule the batch runs.
"""

from dataclasses import dataclass

import taichi as ti

from .. import runtime


@dataclass(frozen=True)
class BatchShape:
    """The sizes a state is allocated for: S swarm slots of N agents, H delay-buffer slots, K
    neighbour-list entries, R record slots, f64 or f32, T hash buckets (None: the default for
    N)."""

    S: int
    N: int
    H: int
    K: int
    R: int = 1
    is64: bool = True
    hash_table_size: int | None = None


DTYPES = {"i32": ti.i32, "f32": ti.f32, "f64": ti.f64}


@ti.data_oriented
class SwarmState:
    """The fields of one batch (module docstring) for ``shape`` (``BatchShape``), the ``method``
    and the ``rule`` (``tiring.registry``) it runs."""

    busy = False  # a run is using it (tiring.engine: swarm_state, _run)

    def __init__(self, shape: BatchShape, method, rule):
        S, N, H, K, R = shape.S, shape.N, shape.H, shape.K, shape.R
        self.S, self.N, self.H, self.K, self.R = S, N, H, K, R
        self.L = K + 4
        self.is64 = shape.is64
        self.method, self.rule = method.name, rule.name
        self.swarm_block = runtime.swarm_block(S)  # the swarm loops' block (tiring.runtime)
        self._common_fields(S, N, H, K, R)
        self._hash_fields(S, N, shape.hash_table_size)
        self._pair_fields(S, N)
        self.COUNTERS = ("step", "collisions", "collisions_window", "n_samples") + tuple(
            c.name for c in method.counters)
        self.WINDOW_METRICS = tuple(w.name for w in rule.metrics)
        for c in method.counters:
            setattr(self, c.name, ti.field(ti.i32, shape=S))
        for w in rule.metrics:
            setattr(self, w.name, ti.field(ti.f64, shape=S))
        for f in tuple(method.scratch) + tuple(rule.scratch):
            self._scratch(f)
        self._load_groups()

    def _load_groups(self):
        """The per-swarm fields ``load`` fills, by the dtype of the array it reads them from:
        ``LOAD_FLOAT`` ([S] float: the parameters, min_d2, scan_d, travel, the pair skin),
        ``LOAD_INT`` ([S] i32: the parameters, the counters, nbr_need, failed_step, nbr_tag, the
        pair count) and ``LOAD_F64`` ([S] f64: the accumulators and the rule's window metrics);
        ``load_fields`` holds the fields themselves in the same order."""
        pair = self.pair_lists
        self.LOAD_FLOAT = ("radius", "sensing", "caut", "dt", "alpha", "beta", "v0", "a_max",
                           "min_d2", "scan_d", "travel") + (("pair_skin",) if pair else ())
        self.LOAD_INT = (("delay_steps", "n_steps", "win_first", "sample_every", "collide")
                         + self.COUNTERS + ("nbr_need", "failed_step", "nbr_tag")
                         + (("pair_count",) if pair else ()))
        self.LOAD_F64 = ("sum_phi", "sum_tau", "sum_radius", "sum_speed") + self.WINDOW_METRICS
        self.load_fields = tuple(tuple(getattr(self, name) for name in names)
                                 for names in (self.LOAD_FLOAT, self.LOAD_INT, self.LOAD_F64))

    def _scratch(self, f):
        """A declared scratch field ``state.<name>`` (``tiring.registry.Scratch``)."""
        sizes = {"S": self.S, "N": self.N, "K": max(self.K, 1), "L": self.L}
        shape = tuple(sizes[d] if isinstance(d, str) else int(d) for d in f.shape)
        if f.dtype == "vec2":
            value = ti.math.vec2.field(shape=shape)
        elif f.dtype == "vec4":
            value = ti.Vector.field(4, float, shape=shape)
        else:
            value = ti.field(DTYPES.get(f.dtype, float), shape=shape)
        setattr(self, f.name, value)

    def _common_fields(self, S, N, H, K, R):
        """The fields every method and mode uses (the module docstring lists them)."""
        v2 = ti.math.vec2
        self.pos = v2.field(shape=(S, N))
        self.vel = v2.field(shape=(S, N))
        self.ustar = v2.field(shape=(S, N))
        self.u = v2.field(shape=(S, N))
        self.hist = v2.field(shape=(S, H, N))
        self.nbr = ti.field(ti.i32, shape=(S, N, max(K, 1)))
        self.nbr_count = ti.field(ti.i32, shape=(S, N))
        self.nbr_need = ti.field(ti.i32, shape=S)
        self.respawned = ti.field(ti.i32, shape=(S, N))
        self.rec_pos = v2.field(shape=(S, R, N))
        self.rec_vel = v2.field(shape=(S, R, N))
        for name in ("radius", "sensing", "caut", "dt", "alpha", "beta", "v0", "a_max", "min_d2",
                     "scan_d", "travel"):
            setattr(self, name, ti.field(float, shape=S))
        for name in ("delay_steps", "n_steps", "win_first", "sample_every", "collide", "step",
                     "collisions", "collisions_window", "failed_step", "n_samples"):
            setattr(self, name, ti.field(ti.i32, shape=S))
        for name in ("sum_phi", "sum_tau", "sum_radius", "sum_speed"):
            setattr(self, name, ti.field(ti.f64, shape=S))

    def _hash_fields(self, S, N, hash_table_size):
        # the spatial hash's grid (tiring/kernels/spatial_hash.py): T buckets per swarm (a power
        # of two >= 2N); bucket b lists grid_sorted[s, grid_start[s, b]:grid_start[s, b+1]] (agent
        # indices, ascending; grid_start [S, T+1]); grid_key [S, N] each agent's cell key
        # cx + cy*gx (its bucket is key mod T); in bucket order, grid_bucket [S, N] the keys and
        # grid_pos [S, N] vec2 the positions as binned (after the move, before any respawn of the
        # step); per swarm the grid's corner, 1/cell, size gx, gy, direct (1: no two cells share a
        # bucket) and tag (k+1: the grid is valid for the state at the start of step k; 0: stale)
        T = hash_table_size if hash_table_size is not None else 1 << max(4, (2 * N - 1).bit_length())
        if T & (T - 1):
            raise ValueError(f"hash_table_size: must be a power of two, got {T}")
        self.T = T
        self.grid_start = ti.field(ti.i32, shape=(S, T + 1))
        self.grid_sorted = ti.field(ti.i32, shape=(S, N))
        self.grid_key = ti.field(ti.i32, shape=(S, N))
        self.grid_bucket = ti.field(ti.i32, shape=(S, N))
        self.grid_pos = ti.math.vec2.field(shape=(S, N))
        self.grid_corner = ti.math.vec2.field(shape=S)
        self.grid_inv = ti.field(float, shape=S)
        for name in ("grid_gx", "grid_gy", "grid_direct", "grid_tag"):
            setattr(self, name, ti.field(ti.i32, shape=S))
        # the hash's collision pass (tiring/kernels/collisions.py): the colliding pairs (i, j) of
        # the step in the order found (at most grid_pairs_cap), and the neighbour lists it builds
        # for the next step: grid_nbr_want[s] = k+1 when the neighbour search ran in step k,
        # grid_nbr_tag[s] = k+1 when state.nbr holds the lists of the state at the start of step k
        # (0: no); grid_pair_count [S] i32 the colliding pairs met so far in the step's scan
        self.grid_pairs_cap = 64
        self.grid_pairs = ti.Vector.field(2, ti.i32, shape=(S, self.grid_pairs_cap))
        self.grid_pair_count = ti.field(ti.i32, shape=S)
        self.grid_nbr_want = ti.field(ti.i32, shape=S)
        self.grid_nbr_tag = ti.field(ti.i32, shape=S)

    def _pair_fields(self, S, N):
        # the all-pairs mode's Verlet pair lists (tiring/kernels/pairs.py), for N <= pairs.MAX_N:
        # pair_list [S, N(N-1)/2] i32 (i * 256 + j), pair_count [S] i32 (-1: rebuild), pair_ref
        # [S, N] vec2 the positions at the build, pair_skin [S] float (length units), nbr_tag [S]
        # i32 (k+1: state.nbr holds the lists of the state at the start of step k)
        from .pairs import MAX_N

        self.pair_lists = N <= MAX_N
        P = N * (N - 1) // 2 if self.pair_lists else 1
        self.pair_list = ti.field(ti.i32, shape=(S, max(P, 1)))
        self.pair_count = ti.field(ti.i32, shape=S)
        self.pair_ref = ti.math.vec2.field(shape=(S, N if self.pair_lists else 1))
        self.pair_skin = ti.field(float, shape=S)
        self.nbr_tag = ti.field(ti.i32, shape=S)


def make_load_kernel():
    """Kernel ``load(state, floats, ints, f64s, agents, count)``: a batch's start in one launch
    (one compiled kernel per state, where a ``from_numpy`` per field compiled one per field).

    floats [S, len(LOAD_FLOAT)] (the state's float type), ints [S, len(LOAD_INT)] i32 and f64s
    [S, len(LOAD_F64)] f64 hold the per-swarm fields in the order of ``SwarmState.LOAD_*``.
    agents [S, N, count, 2] (the state's float type) holds the first ``count`` of pos (length
    units), vel (length/s) and ustar (length/s^2); with pos, every slot of the delay buffer
    ``hist`` gets it too. ``count`` = 0 leaves the agents alone (agents may then be any
    [1, 1, 1, 2] array)."""

    @ti.kernel
    def load(state: ti.template(), floats: ti.types.ndarray(), ints: ti.types.ndarray(),
             f64s: ti.types.ndarray(), agents: ti.types.ndarray(), count: ti.i32):
        for s in range(state.S):
            for j, f in ti.static(enumerate(state.load_fields[0])):
                f[s] = floats[s, j]
            for j, f in ti.static(enumerate(state.load_fields[1])):
                f[s] = ints[s, j]
            for j, f in ti.static(enumerate(state.load_fields[2])):
                f[s] = f64s[s, j]
        for s, i in ti.ndrange(state.S, state.N):
            if count > 0:
                p = ti.math.vec2(agents[s, i, 0, 0], agents[s, i, 0, 1])
                state.pos[s, i] = p
                for h in range(state.H):
                    state.hist[s, h, i] = p
            if count > 1:
                state.vel[s, i] = ti.math.vec2(agents[s, i, 1, 0], agents[s, i, 1, 1])
            if count > 2:
                state.ustar[s, i] = ti.math.vec2(agents[s, i, 2, 0], agents[s, i, 2, 1])

    return load


def make_unload_kernel():
    """Kernel ``unload(state, floats, ints, f64s)``: every per-swarm field that ``load`` fills,
    read back in one launch into arrays of the shapes and order ``load`` reads them from."""

    @ti.kernel
    def unload(state: ti.template(), floats: ti.types.ndarray(), ints: ti.types.ndarray(),
               f64s: ti.types.ndarray()):
        for s in range(state.S):
            for j, f in ti.static(enumerate(state.load_fields[0])):
                floats[s, j] = f[s]
            for j, f in ti.static(enumerate(state.load_fields[1])):
                ints[s, j] = f[s]
            for j, f in ti.static(enumerate(state.load_fields[2])):
                f64s[s, j] = f[s]

    return unload
