"""Simulation parameters (SPEC section 1) and the quantities derived from them.

Units: lengths in the paper's length units, times in seconds, speeds in length/s, accelerations in
length/s^2. ``Params`` is frozen and validated on construction; an invalid value raises
``ConfigError`` naming the field, the value and the allowed range.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields, asdict, replace
import math

from .errors import ConfigError
from . import registry
from .memory import approx, check_batch, history_slots, memory_limit, neighbour_list_start, swarm_bytes  # noqa: F401 (the memory model, tiring.memory)

NEIGHBOUR_MODES = ("auto", "all_pairs", "hash")
CBC_SOLVERS = ("kernel", "osqp")
SAFETY_FACTOR = 2.1  # D_s / r
MAX_STEPS = 2**31 - 1  # the engine counts steps (t_end, delay, window, sample_every) in int32
MAX_ENTRIES = 2**31 - 1  # entries of one swarm's array (the delay buffer, the neighbour lists)


def safety_distance(radius):
    """D_s = 2.1 r, the distance ORCA and CBC keep between agent centres (a float or a numpy
    array of radii; the kernels' ``tiring.kernels.common.safety_distance`` uses the same factor)."""
    return SAFETY_FACTOR * radius


# lengths beyond this (the ring's radius is 3.7) would overflow the squared distances of the
# start lattice and the metrics (a radius of 1e300 reported ring_radius inf, 1e308 a non-finite state)
MAX_LENGTH = 1e12


def _finite(name: str, value, *, minimum=None, maximum=None, integer=False, strict_min=False):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{name}: expected a number, got {value!r}")
    if isinstance(value, int) and abs(value) > 2**1000:  # (beyond what a float can hold)
        raise ConfigError(f"{name}: an integer of {len(str(abs(value)))} digits is too large")
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ConfigError(f"{name}: must be finite, got {value!r}")
        if integer and not value.is_integer():
            raise ConfigError(f"{name}: expected an integer, got {value!r}")
    if minimum is not None and (value < minimum or (strict_min and value == minimum)):
        op = ">" if strict_min else ">="
        raise ConfigError(f"{name}: must be {op} {minimum}, got {value!r}")
    if maximum is not None and value > maximum:
        raise ConfigError(f"{name}: must be <= {maximum}, got {value!r}")


@dataclass(frozen=True)
class Params:
    """One parameter set of the ring swarm (SPEC section 1).

    Attributes keep the SPEC names. ``t_end=None`` takes the method's default (32000 s for
    potential and gyro, 12000 s otherwise); ``dt=None`` takes the paper's rule
    dt = min(r / v_max, 0.015) (0.015 for r = 0).

    Extensions beyond the paper:
      sample_every: metrics sample every k-th step inside the window (1 = every step).
      collisions:   False lets agents pass through each other (no respawns), as in Figure 1a.
      neighbours:   "auto", "all_pairs" or "hash": how neighbour sets and collision pairs are found.
      cbc_solver:   "kernel" (exact in-kernel QP) or "osqp" (the paper's per-agent OSQP solve).
      rule:         the swarming rule giving u* (SPEC 2.2): "ring" (the paper's) or a plug-in's
                    (docs/METHODS.md).

    ``window`` is the metric window T: metrics average the states of the last round(T / dt) steps,
    at least one; ``window = 0`` therefore means the final state alone.
    Sizes are checked here too (``MAX_STEPS`` steps, ``MAX_ENTRIES`` entries of a swarm's delay
    buffer and neighbour lists, one swarm's memory against ``memory_limit()``).
    """

    algorithm: str = field(default="none", metadata={"doc": "the avoidance method: none, potential, gyro, cbc or orca"})
    n_agents: int = field(default=20, metadata={"doc": "agents per swarm N"})
    radius: float = field(default=0.0, metadata={"doc": "agent radius r"})
    sensing: float = field(default=1.0, metadata={"doc": "sensing radius l_r"})
    cautiousness: float = field(default=1.0, metadata={"doc": "cautiousness c_r (meaning per method)"})
    alpha: float = field(default=0.001, metadata={"doc": "attraction gain alpha"})
    delay: float = field(default=2.5, metadata={"doc": "communication delay t_d, s"})
    beta: float = field(default=1.0, metadata={"doc": "speed-keeping gain beta"})
    v0: float = field(default=0.12, metadata={"doc": "set-point speed v_0"})
    a_max: float = field(default=0.6, metadata={"doc": "acceleration bound a_max"})
    t_end: float | None = field(default=None, metadata={"doc": "simulated seconds (default per method)"})
    window: float = field(default=2000.0, metadata={"doc": "metric window T, s (0: the final state alone)"})
    dt: float | None = field(default=None, metadata={"doc": "Euler step (default: the paper's rule)"})
    sample_every: int = field(default=1, metadata={"doc": "sample metrics every k steps"})
    collisions: bool = field(default=True, metadata={"doc": "respawn colliding agents"})
    neighbours: str = field(default="auto", metadata={"doc": "auto, all_pairs or hash"})
    cbc_solver: str = field(default="kernel", metadata={"doc": "kernel or osqp"})
    rule: str = field(default="ring", metadata={"doc": "the swarming rule giving u*: ring or a plug-in's (docs/METHODS.md)"})

    def __post_init__(self):
        method = registry.get(self.algorithm) if isinstance(self.algorithm, str) else None
        if method is None:
            raise ConfigError(f"algorithm: expected a string, got {self.algorithm!r}")
        _finite("n_agents", self.n_agents, minimum=2, integer=True)
        object.__setattr__(self, "n_agents", int(self.n_agents))
        _finite("radius", self.radius, minimum=0.0, maximum=MAX_LENGTH)
        _finite("sensing", self.sensing, minimum=0.0, maximum=MAX_LENGTH)
        _finite("cautiousness", self.cautiousness)
        if not (method.caut_min <= self.cautiousness <= method.caut_max):
            raise ConfigError(
                f"cautiousness: {self.cautiousness!r} is outside {self.algorithm}'s range "
                f"[{method.caut_min:g}, {method.caut_max:g}]"
            )
        _finite("alpha", self.alpha, minimum=0.0)
        _finite("delay", self.delay, minimum=0.0)
        _finite("beta", self.beta, minimum=0.0)
        _finite("v0", self.v0, minimum=0.0, strict_min=True)
        _finite("a_max", self.a_max, minimum=0.0, strict_min=True)
        if self.t_end is None:
            object.__setattr__(self, "t_end", method.t_end)
        _finite("t_end", self.t_end, minimum=0.0, strict_min=True)
        _finite("window", self.window, minimum=0.0)
        if self.window > self.t_end:
            raise ConfigError(f"window: {self.window!r} is longer than t_end = {self.t_end!r}")
        if self.dt is not None:
            _finite("dt", self.dt, minimum=0.0, strict_min=True)
            if self.dt > self.t_end:
                raise ConfigError(f"dt: {self.dt!r} is longer than t_end = {self.t_end!r}")
        _finite("sample_every", self.sample_every, minimum=1, integer=True)
        object.__setattr__(self, "sample_every", int(self.sample_every))
        if not isinstance(self.collisions, bool):
            raise ConfigError(f"collisions: expected true or false, got {self.collisions!r}")
        if self.neighbours not in NEIGHBOUR_MODES:
            raise ConfigError(f"neighbours: {self.neighbours!r} is not one of {', '.join(NEIGHBOUR_MODES)}")
        if self.cbc_solver not in CBC_SOLVERS:
            raise ConfigError(f"cbc_solver: {self.cbc_solver!r} is not one of {', '.join(CBC_SOLVERS)}")
        if not isinstance(self.rule, str):
            raise ConfigError(f"rule: expected a name, got {self.rule!r}")
        registry.get_rule(self.rule)
        _check_sizes(self)

    # ---- derived quantities (SPEC section 1) ----
    @property
    def safety_distance(self) -> float:
        """D_s, the distance ORCA and CBC keep between agent centres (``safety_distance``)."""
        return safety_distance(self.radius)

    @property
    def v_max(self) -> float:
        return 2.0 * self.v0

    @property
    def time_step(self) -> float:
        """The Euler step dt, seconds."""
        if self.dt is not None:
            return float(self.dt)
        if self.radius > 0:
            return min(self.radius / self.v_max, 0.015)
        return 0.015

    @property
    def delay_steps(self) -> int:
        """D = max(1, round(t_d / dt)): the delay in steps (D + 1 past states are kept)."""
        return max(1, int(round(self.delay / self.time_step)))

    @property
    def effective_delay(self) -> float:
        return self.delay_steps * self.time_step

    @property
    def n_steps(self) -> int:
        return max(1, int(round(self.t_end / self.time_step)))

    @property
    def window_steps(self) -> int:
        """Metrics sample the states after steps n_steps - window_steps + 1 .. n_steps."""
        return min(self.n_steps, max(1, int(round(self.window / self.time_step))))

    def replace(self, **changes) -> "Params":
        return replace(self, **changes)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def field_names(cls) -> list[str]:
        return [f.name for f in fields(cls)]


def _check_sizes(p: "Params") -> None:
    """Step counts, array sizes and memory that the engine could not hold: ConfigError naming
    the field, the value and the limit."""
    dt = p.time_step
    for name, seconds in (("t_end", p.t_end), ("delay", p.delay)):
        steps = seconds / dt
        if not steps <= MAX_STEPS:  # (also catches an overflow to inf)
            raise ConfigError(f"{name}: {seconds!r} s is {steps:.3g} steps of dt = {dt:g} s, over the "
                              f"limit of {MAX_STEPS} steps (32-bit step counters)")
    if p.sample_every > MAX_STEPS:
        raise ConfigError(f"sample_every: {p.sample_every} is over the limit of {MAX_STEPS} steps")
    N, H, K = p.n_agents, history_slots(p.delay_steps), neighbour_list_start(p)
    for what, entries in (("delay-buffer slots", H), ("neighbour-list entries", K)):
        if N * entries > MAX_ENTRIES:
            raise ConfigError(f"n_agents: {approx(N)} agents x {entries} {what} is {approx(N * entries)} entries "
                              f"of one swarm, over the limit of {MAX_ENTRIES} (32-bit indices)")
    check_batch(p, 1)


def cbc_safety_bound(sensing: float, radius: float, cautiousness: float, a_max: float = 0.6,
                     v0: float = 0.12) -> bool:
    """The paper's CBC safety condition l_r >= D_s + (cbrt(4 c_r a_max) + 2 v_max)^2 / (4 a_max)."""
    d_s = safety_distance(radius)
    v_max = 2.0 * v0
    return sensing >= d_s + (math.pow(4.0 * cautiousness * a_max, 1.0 / 3.0) + 2.0 * v_max) ** 2 / (4.0 * a_max)
