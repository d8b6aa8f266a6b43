"""The one memory model of a batch's state: the delay buffer's and the first neighbour list's
sizes, the bytes of one swarm's fields, the limit a batch must fit and the check against it.

Everything that sizes or estimates a swarm's state calls this module: ``Params`` (a swarm that
cannot fit is refused), the engine (the buffer it allocates, the list capacity it starts with,
the cap on growing lists), grids and sweeps (a task's batch), ``tiring bench`` (bytes per swarm).
``state_bytes`` counts the fields ``tiring.kernels.state.SwarmState`` allocates for one swarm,
group by group, and ``declared_bytes`` those the batch's method and rule declare
(``tiring.registry.Scratch``, counters, window metrics); tests/test_engine.py checks both against
an allocated state. No Taichi here.
"""
from __future__ import annotations

from dataclasses import dataclass
import os

from .errors import ConfigError

HISTORY_ROUND = 64  # the delay buffer's slots are rounded up to a multiple of this
HASH_LIST_START = 32  # the spatial hash's first neighbour-list capacity (lists grow on demand)
HASH_LIST_PACKED_MAX = 64  # the largest packing bound a hash list starts at (neighbour_list_start)
PAIR_LISTS_MAX_N = 64  # the all-pairs mode keeps Verlet pair lists up to this N (kernels/pairs.py)
# neighbours = "auto" uses the spatial hash from this N on: all pairs with their Verlet lists beat it
# 1.4-3.5x at N = 40-64 for every method (benchmarks/README.md "Hash or all pairs, again")
HASH_CROSSOVER = PAIR_LISTS_MAX_N + 1
HASH_PAIRS = 64  # colliding pairs the hash's collision pass holds per swarm and step
GROUPS = ("common", "hash", "pairs")  # the field groups of every state
DTYPE_BYTES = {"i32": 4, "f32": 4, "f64": 8}  # a Scratch's dtype ("float", vectors: per float)


def history_slots(delay_steps: int) -> int:
    """Slots of a delay buffer holding D = ``delay_steps`` steps: D + 1 rounded up to a multiple
    of HISTORY_ROUND (a batch's buffer is sized by its longest delay)."""
    return -(-(int(delay_steps) + 1) // HISTORY_ROUND) * HISTORY_ROUND


def neighbour_mode(params) -> str:
    """'all_pairs' or 'hash' for a ``Params`` (``neighbours = "auto"`` resolved by N)."""
    if params.neighbours == "auto":
        return "hash" if params.n_agents >= HASH_CROSSOVER else "all_pairs"
    return params.neighbours


def packing_bound(params) -> int | None:
    """The most neighbours an agent of ``params`` can have once no two agents overlap: the
    neighbours' discs of radius r are disjoint, lie within l_r + r of the agent and outside its
    own disc, so there are at most ((l_r + r)^2 - r^2) / r^2 = (l_r / r)^2 + 2 l_r / r of them.
    None for point agents (r = 0), where nothing bounds it."""
    r, l_r = params.radius, params.sensing
    return int((l_r / r) ** 2 + 2 * l_r / r) if r > 0 else None


def neighbour_list_start(params) -> int:
    """The neighbour-list capacity the engine starts a swarm of ``params`` with: N - 1 in the
    all-pairs mode; with the spatial hash the packing bound where it is at most
    HASH_LIST_PACKED_MAX (a list that overflows makes the engine redo the whole batch, so a
    start that no settled swarm can pass saves a late redo; only a crowded start with overlaps
    can still pass it), else HASH_LIST_START; at most N - 1. ``auto`` is resolved by N."""
    n = params.n_agents - 1
    if neighbour_mode(params) == "all_pairs":
        return n
    bound = packing_bound(params)
    packed = bound is not None and bound <= HASH_LIST_PACKED_MAX
    return min(n, max(HASH_LIST_START, bound) if packed else HASH_LIST_START)


def hash_buckets(n_agents: int) -> int:
    """Buckets of a swarm's spatial-hash table: the power of two >= 2N, at least 16."""
    return 1 << max(4, (2 * n_agents - 1).bit_length())


@dataclass(frozen=True)
class StateShape:
    """The per-swarm sizes of a state: N agents, H delay-buffer slots, K neighbour-list entries,
    R recorded states per chunk, L scratch half-planes (default K + 4), T hash buckets (default ``hash_buckets(N)``) and the
    bytes of a float (4 for f32, 8 for f64)."""

    n_agents: int
    history: int
    neighbours: int
    records: int = 1
    lines: int | None = None
    buckets: int | None = None
    float_bytes: int = 8


def neighbour_list_bytes(n_agents: int, capacity: int) -> int:
    """Bytes of one swarm's neighbour lists ``nbr [N, K]`` i32 (K = ``capacity``, at least 1)."""
    return 4 * n_agents * max(capacity, 1)


def _group_bytes(shape: StateShape) -> dict[str, int]:
    """Bytes of one swarm's fields, per group of ``SwarmState`` (its ``_<group>_fields``)."""
    N, H, K, R, f = shape.n_agents, shape.history, max(shape.neighbours, 1), shape.records, shape.float_bytes
    T = shape.buckets if shape.buckets is not None else hash_buckets(N)
    vec2 = 2 * f
    pair_lists = N <= PAIR_LISTS_MAX_N
    P = N * (N - 1) // 2 if pair_lists else 1
    return {
        # pos, vel, ustar, u, respawned, nbr_count [N]; hist [H, N]; nbr [N, K]; rec_pos, rec_vel
        # [R, N]; 11 floats, 10 i32 and 4 f64 per swarm
        "common": (4 * N * vec2 + H * N * vec2 + neighbour_list_bytes(N, K) + 2 * 4 * N + 1 * 4
                   + 2 * R * N * vec2 + 11 * f + 10 * 4 + 4 * 8),
        # grid_start [T + 1], grid_sorted/_key/_bucket [N], grid_pos [N] vec2, grid_corner vec2,
        # grid_inv, 4 i32, grid_pairs [HASH_PAIRS] 2 i32, grid_nbr_want/_tag, grid_pair_count
        "hash": 4 * (T + 1) + 3 * 4 * N + N * vec2 + vec2 + f + 4 * 4 + HASH_PAIRS * 8 + 3 * 4,
        # pair_list [P], pair_count, pair_ref [N or 1] vec2, pair_skin, nbr_tag
        "pairs": 4 * max(P, 1) + 4 + (N if pair_lists else 1) * vec2 + f + 4,
    }


def state_bytes(shape: StateShape, groups=GROUPS) -> int:
    """Bytes of one swarm's fields in a state of ``shape``, summed over ``groups`` (default: all
    the groups ``SwarmState`` allocates)."""
    sizes = _group_bytes(shape)
    unknown = set(groups) - set(sizes)
    if unknown:
        raise ValueError(f"groups: unknown {sorted(unknown)}; known: {', '.join(GROUPS)}")
    return sum(sizes[g] for g in groups)


def declared_bytes(shape: StateShape, method, rule=None) -> int:
    """Bytes per swarm of the fields ``method`` and ``rule`` (``tiring.registry``) declare:
    their Scratch fields ("S" counts once per swarm), one i32 per counter and one f64 per window
    metric."""
    sizes = {"S": 1, "N": shape.n_agents, "K": max(shape.neighbours, 1),
             "L": shape.lines if shape.lines is not None else shape.neighbours + 4}
    total = 4 * len(method.counters)
    scratch = tuple(method.scratch)
    if rule is not None:
        total += 8 * len(rule.metrics)
        scratch += tuple(rule.scratch)
    for f in scratch:
        count = 1
        for d in f.shape:
            count *= sizes[d] if isinstance(d, str) else int(d)
        width = {"vec2": 2, "vec4": 4}.get(f.dtype, 1)
        total += count * width * DTYPE_BYTES.get(f.dtype, shape.float_bytes)
    return total


def float_bytes(precision: str) -> int:
    """4 for 'f32', 8 for 'f64'."""
    return 8 if precision == "f64" else 4


def swarm_bytes(params, precision: str = "f32", groups=GROUPS) -> int:
    """Bytes one swarm of a ``Params`` takes in the engine's state at the start of a run (its own
    delay buffer, the first neighbour-list capacity, no recording), its method's and rule's
    declared fields included."""
    from . import registry

    shape = StateShape(params.n_agents, history_slots(params.delay_steps),
                       neighbour_list_start(params), float_bytes=float_bytes(precision))
    return state_bytes(shape, groups) + declared_bytes(
        shape, registry.get(params.algorithm), registry.get_rule(params.rule))


def memory_limit() -> int:
    """Bytes a batch may take: ``TIRING_MAX_MEMORY_MB`` if set, else this machine's memory."""
    from . import env

    mib = env.value("TIRING_MAX_MEMORY_MB")
    if mib is not None:
        return max(1, int(min(mib, 2.0**42) * 2**20))
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return 2**62


def approx(n) -> str:
    """A count of any size, short: exact up to 15 digits, else '9.36e+305' (also for Python ints
    beyond a float's range)."""
    n = int(n)
    if abs(n) < 10**15:
        return str(n)
    text = str(abs(n))
    return f"{'-' if n < 0 else ''}{text[0]}.{text[1:3]}e+{len(text) - 1}"


def fits(params, swarms: int, precision: str = "f32", beside: int = 0) -> bool:
    """Whether ``swarms`` swarms of ``params`` fit in ``memory_limit()``, beside batches that
    take ``beside`` bytes."""
    return beside + swarms * swarm_bytes(params, precision) <= memory_limit()


def check_batch(params, swarms: int, precision: str = "f32", field: str = "n_agents") -> None:
    """ConfigError (naming ``field``) when ``swarms`` swarms of ``params`` cannot fit in memory."""
    if not fits(params, swarms, precision):
        need, limit = swarms * swarm_bytes(params, precision), memory_limit()
        many = f"{swarms} swarms" if swarms > 1 else "one swarm"
        raise ConfigError(f"{field}: {many} of {params.n_agents} agents with a {params.delay_steps}-step "
                          f"delay need at least {bytes_text(need)}, over the limit of {bytes_text(limit)} "
                          f"(this machine's memory, or TIRING_MAX_MEMORY_MB)")


def bytes_text(n: int) -> str:
    """'3.2 GiB', '1.5 MiB', '512 bytes', '9.36e+305 GiB': a size in the largest unit under it."""
    n = int(n)
    if n >= 2**40:
        return f"{approx(n // 2**30)} GiB"
    for unit, size in (("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{n} bytes"
