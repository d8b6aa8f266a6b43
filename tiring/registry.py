"""The one table of collision-avoidance methods and swarming rules, and the contract they meet.

docs/METHODS.md is the contract in words. A method (``Method``) is an avoidance F (SPEC 4): its
c_r range, scale and meaning, its default run length, its names in figures, whether it needs
neighbour sets, its ``avoid`` Taichi function, the scratch fields and counters it declares and,
optionally, a host stage (``tiring.stage``). A rule (``Rule``) is the desired input u* (SPEC 2.2)
with the extra window metrics it declares; the ring controller ``ring`` is the default. The
built-ins are registered below through the same ``Method`` and ``Rule`` declarations and the
same checks (``register_method``, ``register_rule``) as a plug-in (``tiring.plugins`` loads those
from installed packages and files). Importing this module never imports Taichi: functions named
as "module:function" are imported when a kernel is compiled.
"""
from __future__ import annotations

from dataclasses import dataclass
import importlib
import math
import re

NAME = re.compile(r"^[a-z][a-z0-9_]{0,39}$")
SCALES = ("linear", "log")
DTYPES = ("float", "f32", "f64", "i32", "vec2", "vec4")  # "float": the run's precision
DIMS = ("S", "N", "K", "L")  # swarms, agents, neighbour capacity, line capacity (K + 4)
DEFAULT_RULE = "ring"

# names of the state's own fields (tiring.kernels.state): a scratch field, counter or window
# metric may not take one
RESERVED = frozenset("""
S N H K R L is64 T pos vel ustar u hist nbr nbr_count nbr_need respawned rec_pos
rec_vel radius sensing caut dt alpha beta v0 a_max min_d2 scan_d travel delay_steps n_steps
win_first sample_every collide step collisions collisions_window failed_step n_samples sum_phi
sum_tau sum_radius sum_speed pair_lists pair_list pair_count pair_ref pair_skin nbr_tag
grid_start grid_sorted grid_key grid_bucket grid_pos grid_corner grid_inv grid_gx grid_gy
grid_direct grid_tag grid_pairs_cap grid_pairs grid_pair_count grid_nbr_want grid_nbr_tag lam fatness
tangentness min_distance ring_radius speed seed seeds algorithm cautiousness
""".split())


def _error(where: str, message: str):
    from .errors import ConfigError

    return ConfigError(f"{where}: {message}")


@dataclass(frozen=True)
class Scratch:
    """A field a method or rule declares: allocated in a batch's state only when the batch runs
    it, as ``state.<name>``. ``dtype``: one of DTYPES ("float" follows the run's precision; "vec2",
    "vec4" are float vectors). ``shape``: symbols of DIMS or positive integers, the first "S" (one
    per swarm)."""

    name: str
    dtype: str
    shape: tuple
    meaning: str


@dataclass(frozen=True)
class Counter:
    """A per-swarm event count (``state.<name>``, [S] i32, zeroed at the start of a run) that the
    method increments; reported per simulation as the metric ``name`` (0 for methods that do not
    declare it)."""

    name: str
    meaning: str


@dataclass(frozen=True)
class WindowMetric:
    """A rule's extra metric: its ``sample`` adds the value of the state at each sampled step to
    ``state.<name>[s]`` ([S] f64, zeroed at the start); the metric is that sum / samples (NaN for
    simulations of other rules)."""

    name: str
    units: str
    meaning: str


@dataclass(frozen=True, kw_only=True)
class Method:
    """A collision-avoidance method (docs/METHODS.md). ``avoid`` and ``stage`` are the object
    itself or "module:attribute", imported when first needed."""

    name: str
    avoid: object  # ti.func avoid(state, s, i, u_star) -> vec2, F before the clip, length/s^2
    caut_min: float
    caut_max: float
    caut_scale: str  # "linear" or "log": how sweeps space c_r
    caut_meaning: str
    needs_neighbours: bool
    t_end: float = 12000.0  # default simulated seconds
    label: str = ""  # display name in figures and animations (default: the name)
    caut_short: str = ""  # c_r's meaning and unit, short enough for an axis label
    scratch: tuple = ()  # Scratch fields
    counters: tuple = ()  # Counter declarations
    stage: object = "tiring.stage:KernelStage"  # class of the stage that runs the method
    # True: c_r enters only the terms of an agent's neighbours (avoid, any stage and scratch), so
    # with l_r = 0 (no neighbours, ever) a run's results do not depend on it and a sweep runs one
    # of the runs that differ only in c_r (tiring.twins); False (a plug-in's default): always run
    caut_via_neighbours: bool = False
    # built-ins only (tiring.plugins refuses it): ti.func listed_inputs(state, s), every agent's
    # clipped F into state.u, avoid's bit for bit, for neighbour lists built by the pair pass
    # (tiring.kernels.pairs: the all-pairs mode with pair lists), which also lists their pairs
    # flat in the scratch fields close_pairs and close_count where a method declares them
    listed_inputs: object = None
    origin: str = "builtin"  # set by tiring.plugins: "package NAME VERSION" or "file PATH sha256 H"

    def avoid_func(self):
        """The ``avoid`` Taichi function."""
        return resolve(self.avoid, f"method {self.name!r}: avoid")

    def listed_inputs_func(self):
        """The ``listed_inputs`` Taichi function, or None."""
        if self.listed_inputs is None:
            return None
        return resolve(self.listed_inputs, f"method {self.name!r}: listed_inputs")

    def stage_class(self):
        """The class named by ``stage`` (``tiring.stage`` says what a stage does)."""
        return resolve(self.stage, f"method {self.name!r}: stage")

    @property
    def display(self) -> str:
        return self.label or self.name


@dataclass(frozen=True, kw_only=True)
class Rule:
    """A swarming rule: the desired input u* of SPEC 2.2 (docs/METHODS.md)."""

    name: str
    desired: object  # ti.func desired(state, s, k): writes state.ustar[s, i] for every agent i
    label: str = ""
    needs_neighbours: bool = False  # desired reads state.nbr / state.nbr_count (built before it)
    metrics: tuple = ()  # WindowMetric declarations
    sample: object = None  # ti.func sample(state, s): adds each metric's value to state.<metric>[s]
    scratch: tuple = ()  # Scratch fields
    # whether desired or sample may read state.caut (a plug-in's default: True); the built-in
    # rule does not, which tiring.twins needs to treat runs that differ only in c_r as one
    reads_caut: bool = True
    origin: str = "builtin"

    def desired_func(self):
        return resolve(self.desired, f"rule {self.name!r}: desired")

    def sample_func(self):
        """The ``sample`` Taichi function, or None when the rule declares no metrics."""
        if self.sample is None:
            return None
        return resolve(self.sample, f"rule {self.name!r}: sample")

    @property
    def display(self) -> str:
        return self.label or self.name


def resolve(ref, where: str):
    """The object ``ref`` names ("module:attribute"), or ``ref`` itself."""
    if not isinstance(ref, str):
        return ref
    module, _, attr = ref.partition(":")
    try:
        obj = importlib.import_module(module)
        for part in attr.split("."):
            obj = getattr(obj, part)
    except (ImportError, AttributeError) as e:
        raise _error(where, f"cannot import {ref!r}: {e}") from None
    return obj


# ---------------------------------------------------------------- checks of a declaration

def _check_text(where, value, allow_empty=True):
    if not isinstance(value, str) or (not allow_empty and not value):
        raise _error(where, f"expected a {'non-empty ' if not allow_empty else ''}string, got {value!r}")


def _check_name(where, name):
    if not isinstance(name, str) or not NAME.match(name):
        raise _error(where, f"expected a name of lowercase letters, digits and _ (at most 40, "
                            f"starting with a letter), got {name!r}")


def _check_ref(where, ref, optional=False):
    if ref is None and optional:
        return
    if isinstance(ref, str):
        if ":" not in ref:
            raise _error(where, f"expected a Taichi function or 'module:function', got {ref!r}")
        return
    if not callable(ref):
        raise _error(where, f"expected a Taichi function or 'module:function', got {ref!r}")


def _check_func(where, ref, optional=False):
    """A function reference; an object given directly must be a ``ti.func``."""
    _check_ref(where, ref, optional)
    if ref is not None and not isinstance(ref, str) and not getattr(ref, "_is_taichi_function", False):
        raise _error(where, f"{getattr(ref, '__name__', ref)!r} is not a Taichi function "
                            f"(decorate it with @ti.func)")


def _check_scratch(where, items, reserved_extra=()):
    if not isinstance(items, (tuple, list)):
        raise _error(where, f"expected a tuple of tiring.Scratch, got {items!r}")
    seen = set()
    for f in items:
        if not isinstance(f, Scratch):
            raise _error(where, f"expected tiring.Scratch entries, got {f!r}")
        _check_name(f"{where}: name", f.name)
        if f.name in RESERVED or f.name in reserved_extra or f.name in seen:
            raise _error(where, f"field name {f.name!r} is taken (by the engine's state or "
                                f"another declaration)")
        seen.add(f.name)
        if f.dtype not in DTYPES:
            raise _error(f"{where}: {f.name}", f"dtype {f.dtype!r} is not one of {', '.join(DTYPES)}")
        shape = f.shape
        if not isinstance(shape, (tuple, list)) or not shape or shape[0] != "S":
            raise _error(f"{where}: {f.name}", f"shape must be a tuple starting with 'S', got "
                                               f"{shape!r}")
        for d in shape:
            if not (d in DIMS or (isinstance(d, int) and not isinstance(d, bool) and d >= 1)):
                raise _error(f"{where}: {f.name}", f"shape entry {d!r} is not one of "
                                                   f"{', '.join(DIMS)} or an integer >= 1")
        _check_text(f"{where}: {f.name}: meaning", f.meaning, allow_empty=False)
    return seen


def _check_flags(where: str, entry, names) -> None:
    for name in names:
        v = getattr(entry, name)
        if not isinstance(v, bool):
            raise _error(f"{where}: {name}", f"expected True or False, got {v!r}")


def check_method(m) -> None:
    """ConfigError (one line) unless ``m`` is a complete, consistent ``Method``."""
    if not isinstance(m, Method):
        raise _error("method", f"expected a tiring.Method, got {type(m).__name__}")
    _check_name("method: name", m.name)
    where = f"method {m.name!r}"
    for name in ("caut_min", "caut_max", "t_end"):
        v = getattr(m, name)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or math.isnan(v):
            raise _error(f"{where}: {name}", f"expected a number, got {v!r}")
    if m.caut_min > m.caut_max:
        raise _error(f"{where}: c_r range", f"empty: caut_min {m.caut_min!r} > caut_max {m.caut_max!r}")
    if m.caut_scale not in SCALES:
        raise _error(f"{where}: caut_scale", f"{m.caut_scale!r} is not one of {', '.join(SCALES)}")
    if m.caut_scale == "log" and not (0 < m.caut_min and m.caut_max < math.inf):
        raise _error(f"{where}: c_r range", f"a log scale needs bounds in (0, inf), got "
                                            f"[{m.caut_min!r}, {m.caut_max!r}]")
    if not (0 < m.t_end < math.inf):
        raise _error(f"{where}: t_end", f"expected seconds > 0, got {m.t_end!r}")
    for name in ("caut_meaning", "label", "caut_short", "origin"):
        _check_text(f"{where}: {name}", getattr(m, name), allow_empty=(name != "caut_meaning"))
    _check_flags(where, m, ("needs_neighbours", "caut_via_neighbours"))
    _check_func(f"{where}: avoid", m.avoid)
    _check_func(f"{where}: listed_inputs", m.listed_inputs, optional=True)
    _check_ref(f"{where}: stage", m.stage)
    taken = _check_scratch(f"{where}: scratch", m.scratch)
    if not isinstance(m.counters, (tuple, list)):
        raise _error(f"{where}: counters", f"expected a tuple of tiring.Counter, got {m.counters!r}")
    for c in m.counters:
        if not isinstance(c, Counter):
            raise _error(f"{where}: counters", f"expected tiring.Counter entries, got {c!r}")
        _check_name(f"{where}: counter", c.name)
        if c.name in RESERVED or c.name in taken:
            raise _error(f"{where}: counters", f"name {c.name!r} is taken")
        taken.add(c.name)
        _check_text(f"{where}: counter {c.name}: meaning", c.meaning, allow_empty=False)


def check_rule(r) -> None:
    """ConfigError (one line) unless ``r`` is a complete, consistent ``Rule``."""
    if not isinstance(r, Rule):
        raise _error("rule", f"expected a tiring.Rule, got {type(r).__name__}")
    _check_name("rule: name", r.name)
    where = f"rule {r.name!r}"
    _check_text(f"{where}: label", r.label)
    _check_text(f"{where}: origin", r.origin)
    _check_func(f"{where}: desired", r.desired)
    _check_flags(where, r, ("needs_neighbours", "reads_caut"))
    taken = _check_scratch(f"{where}: scratch", r.scratch)
    if not isinstance(r.metrics, (tuple, list)):
        raise _error(f"{where}: metrics", f"expected a tuple of tiring.WindowMetric, got {r.metrics!r}")
    for w in r.metrics:
        if not isinstance(w, WindowMetric):
            raise _error(f"{where}: metrics", f"expected tiring.WindowMetric entries, got {w!r}")
        _check_name(f"{where}: metric", w.name)
        if w.name in RESERVED or w.name in taken or w.name in _builtin_counter_names():
            raise _error(f"{where}: metrics", f"name {w.name!r} is taken")
        taken.add(w.name)
        _check_text(f"{where}: metric {w.name}: units", w.units)
        _check_text(f"{where}: metric {w.name}: meaning", w.meaning, allow_empty=False)
    if r.metrics:
        _check_func(f"{where}: sample", r.sample)
    elif r.sample is not None:
        raise _error(f"{where}: sample", "given, but the rule declares no metrics")


# ---------------------------------------------------------------- the tables

METHODS: dict[str, Method] = {}  # built-ins first, then plug-ins in registration order
RULES: dict[str, Rule] = {}
BUILTIN: frozenset = frozenset()  # the names of the built-in methods and rules


def _same(a, b) -> bool:
    """Two declarations of one plug-in (a worker or a second load of the same file)."""
    return a.origin == b.origin and a.origin != "builtin"


def _counter_clash(m: Method):
    """A counter of ``m`` whose name another method declares with another meaning, or a rule's
    window metric has."""
    for c in m.counters:
        for other in METHODS.values():
            for d in other.counters:
                if d.name == c.name and d.meaning != c.meaning and other.name != m.name:
                    return c.name, f"method {other.name!r}"
        for r in RULES.values():
            if any(w.name == c.name for w in r.metrics):
                return c.name, f"rule {r.name!r}"
    return None


def _registered(entry, kind: str, replace: bool):
    """The entry already registered as ``entry`` (same kind and origin: registering it again is
    a no-op), None when its name is free (or ``replace`` lets a plug-in of the same kind take it);
    ConfigError when the name is a built-in's or another plug-in's. ``kind``: "method" or "rule"."""
    same_kind = Method if kind == "method" else Rule
    old = METHODS.get(entry.name) or RULES.get(entry.name)
    if old is None:
        return None
    if old.name in BUILTIN:
        raise _error(f"{kind} {entry.name!r}", "clashes with the built-in of that name")
    if isinstance(old, same_kind) and _same(old, entry):
        return old
    if not replace or not isinstance(old, same_kind):
        raise _error(f"{kind} {entry.name!r}", f"clashes with the plug-in of that name "
                                               f"({old.origin}; this one: {entry.origin})")
    return None


def register_method(method: Method, *, replace: bool = False) -> Method:
    """Add ``method`` to the table (docs/METHODS.md). ConfigError for an invalid declaration or
    a name that a built-in or another plug-in (of another origin) has; registering the same
    plug-in again (same origin) is a no-op. ``replace`` lets a plug-in (not a built-in) replace
    an earlier registration of its name."""
    check_method(method)
    old = _registered(method, "method", replace)
    if old is not None:
        return old
    clash = _counter_clash(method)
    if clash:
        raise _error(f"method {method.name!r}", f"counter {clash[0]!r} is declared with another "
                                                f"meaning by {clash[1]}")
    METHODS[method.name] = method
    _metric_cache.clear()
    return method


def register_rule(rule: Rule, *, replace: bool = False) -> Rule:
    """Add a swarming rule (docs/METHODS.md); checks and clashes as ``register_method``."""
    check_rule(rule)
    old = _registered(rule, "rule", replace)
    if old is not None:
        return old
    for w in rule.metrics:
        for m in METHODS.values():
            if any(c.name == w.name for c in m.counters):
                raise _error(f"rule {rule.name!r}", f"metric {w.name!r} is a counter of method {m.name!r}")
        for other in RULES.values():
            for v in other.metrics:
                if v.name == w.name and v.meaning != w.meaning and other.name != rule.name:
                    raise _error(f"rule {rule.name!r}", f"metric {w.name!r} is declared with "
                                                        f"another meaning by rule {other.name!r}")
    RULES[rule.name] = rule
    _metric_cache.clear()
    return rule


def unregister(name: str) -> None:
    """Remove a plug-in method or rule (built-ins stay)."""
    if name in BUILTIN:
        raise _error(name, "a built-in cannot be removed")
    METHODS.pop(name, None)
    RULES.pop(name, None)
    _metric_cache.clear()


def get(name: str) -> Method:
    """The method ``name``: a built-in or a registered plug-in, else one an installed package
    advertises (entry point group ``tiring.methods``); ConfigError when none is."""
    if name not in METHODS and isinstance(name, str):
        load_entry_point(name)
    if name not in METHODS:
        raise _error("algorithm", f"unknown value {name!r}; allowed: {', '.join(METHODS)}")
    return METHODS[name]


def get_rule(name: str) -> Rule:
    """The swarming rule ``name`` (as ``get``, for rules)."""
    if name not in RULES and isinstance(name, str):
        load_entry_point(name)
    if name not in RULES:
        raise _error("rule", f"unknown value {name!r}; allowed: {', '.join(RULES)}")
    return RULES[name]


# ---------------------------------------------------------------- plug-in declarations

ENTRY_POINT_GROUP = "tiring.methods"


def declarations(obj, where: str) -> list:
    """The Method and Rule objects of an entry point's or a plug-in file's object: a Method, a
    Rule, a non-empty list of them, or a module whose ``PLUGINS`` is one."""
    if isinstance(obj, (Method, Rule)):
        return [obj]
    if hasattr(obj, "PLUGINS") and not isinstance(obj, (list, tuple)):
        obj = obj.PLUGINS
    if isinstance(obj, (list, tuple)) and obj and all(isinstance(x, (Method, Rule)) for x in obj):
        return list(obj)
    raise _error(where, f"expected a tiring.Method, a tiring.Rule or a non-empty list PLUGINS "
                        f"of them, got {type(obj).__name__}")


def register_declarations(decls, origin: str, replace_prefix: str | None = None) -> list:
    """Register each declaration with ``origin``; one registered earlier with an origin that
    starts with ``replace_prefix`` (an older version of the same file) is replaced."""
    import dataclasses

    out = []
    for d in decls:
        d = dataclasses.replace(d, origin=origin)
        old = METHODS.get(d.name) or RULES.get(d.name)
        replace = (old is not None and replace_prefix is not None
                   and old.origin.startswith(replace_prefix))
        if isinstance(d, Method):
            out.append(register_method(d, replace=replace))
        else:
            out.append(register_rule(d, replace=replace))
    return out


def entry_points() -> dict:
    """{name: importlib.metadata.EntryPoint} of group ``tiring.methods``."""
    from importlib.metadata import entry_points as _eps

    return {ep.name: ep for ep in _eps(group=ENTRY_POINT_GROUP)}


def _package_origin(ep) -> str:
    dist = getattr(ep, "dist", None)
    if dist is None:
        return f"package {ep.value.split(':')[0].split('.')[0]} unknown-version"
    return f"package {dist.metadata['Name']} {dist.version}"


def load_entry_point(name: str) -> list:
    """Register the plug-ins of the installed entry point ``name`` ([] when there is none).
    Origin: "package DIST VERSION"."""
    ep = entry_points().get(name)
    if ep is None:
        return []
    where = f"plug-in {name!r} (entry point {ep.value!r} in group {ENTRY_POINT_GROUP})"
    if name in BUILTIN:
        raise _error(where, "clashes with the built-in of that name")
    try:
        obj = ep.load()
    except Exception as e:  # noqa: BLE001 - a third party's import error, reported in one line
        text = " ".join(str(e).split()) or type(e).__name__
        raise _error(where, f"cannot import it: {type(e).__name__}: {text}") from None
    decls = declarations(obj, where)
    if name not in {d.name for d in decls}:
        raise _error(where, f"it declares {', '.join(d.name for d in decls)}, not {name!r}")
    return register_declarations(decls, _package_origin(ep))


# ---------------------------------------------------------------- metrics of the results

_metric_cache: dict = {}


def _builtin_counter_names() -> set:
    return {c.name for m in METHODS.values() if m.name in BUILTIN for c in m.counters}


def counters_of(algorithms=None) -> dict:
    """{counter name: meaning}: the built-in methods' counters (always reported, so every store
    and Result has them) and those of the plug-in ``algorithms``, in registration order."""
    key = ("counters", tuple(algorithms or ()))
    if key not in _metric_cache:
        names = set(algorithms or ())
        out = {}
        for m in METHODS.values():
            if m.name in BUILTIN or m.name in names:
                for c in m.counters:
                    out.setdefault(c.name, c.meaning)
        _metric_cache[key] = out
    return dict(_metric_cache[key])


def window_metrics_of(rules=()) -> dict:
    """{metric name: (units, meaning)} of the rules named."""
    out = {}
    for name in rules:
        for w in get_rule(name).metrics:
            out.setdefault(w.name, (w.units, w.meaning))
    return out


# ---------------------------------------------------------------- the built-ins

def _builtins():
    avoid = "tiring.kernels.avoid"
    lines = Scratch("lines", "vec4", ("S", "L"),
                    "half-planes (point, direction) of the agent being solved")
    close_pairs = (  # filled by the pair pass (tiring.kernels.pairs) where a method declares them
        Scratch("close_pairs", "i32", ("S", "N", "K"),
                "the neighbour pairs of the pair lists, flat (tiring.kernels.pairs.close_pair)"),
        Scratch("close_count", "i32", ("S",), "how many close_pairs entries are valid"),
    )
    orca_scratch = (
        lines,
        Scratch("proj_lines", "vec4", ("S", "L"), "linear program 3's projected half-planes"),
        Scratch("orca_order", "i32", ("S", "N", "K"),
                "each agent's neighbours in RVO2's order (kept between steps to seed the sort)"),
        Scratch("orca_count", "i32", ("S", "N"), "how many of orca_order are valid"),
        Scratch("orca_dist2", "float", ("S", "K"), "squared distances of the sorted neighbours"),
        Scratch("orca_sorted", "i32", ("S", "K"), "the sorted neighbours of the agent being solved"),
        Scratch("orca_mark", "i32", ("S", "N"), "marks of the agent's neighbours, or their list slots (0 between agents)"),
        Scratch("orca_pair", "vec4", ("S", "N", "K"),
                "(u, direction) of agent i's half-plane for its k-th neighbour (listed_inputs)"),
    ) + close_pairs
    cbc_scratch = (
        lines,
        Scratch("cbc_flag", "i32", ("S", "N"),
                "each agent's outcome in the last step: 0 solved in kernel, 1 left to OSQP, 2 brake"),
        Scratch("cbc_hold", "i32", ("S",), "1: the swarm stopped before moving, waiting for OSQP"),
        Scratch("cbc_tol", "float", ("S",), "the self-check's tolerance relative to a_max"),
        Scratch("cbc_skip_d2", "float", ("S",), "the fast path's squared distance threshold"),
        Scratch("cbc_skip_q2", "float", ("S",), "the fast path's squared radial speed threshold"),
        Scratch("cbc_pair", "vec2", ("S", "N", "K"),
                "(bn, 1/d) left for agent i by its neighbours below i"),
        Scratch("cbc_pair_next", "i32", ("S", "N"), "how many cbc_pair entries agent i has"),
    )
    methods = [
        Method(name="none", avoid=f"{avoid}.none:avoid", caut_min=-math.inf, caut_max=math.inf,
               caut_scale="linear", t_end=12000.0, caut_meaning="unused", label="None",
               caut_short="unused", needs_neighbours=False, caut_via_neighbours=True),
        Method(name="potential", avoid=f"{avoid}.potential:avoid", caut_min=0.0, caut_max=1.0,
               caut_scale="linear", t_end=32000.0, caut_meaning="repulsive force multiplier",
               label="Potential", caut_short="force multiplier", needs_neighbours=True,
               caut_via_neighbours=True,
               scratch=close_pairs, listed_inputs=f"{avoid}.potential:listed_inputs"),
        Method(name="gyro", avoid=f"{avoid}.gyro:avoid", caut_min=0.0, caut_max=1.0,
               caut_scale="linear", t_end=32000.0, caut_meaning="steering force multiplier",
               label="Gyro", caut_short="force multiplier", needs_neighbours=True,
               caut_via_neighbours=True),
        Method(name="cbc", avoid=f"{avoid}.cbc:avoid", caut_min=1e-5, caut_max=1e5,
               caut_scale="log", t_end=12000.0,
               caut_meaning="factor slowing the approach to the barrier", label="CBC",
               caut_short="barrier factor", needs_neighbours=True, scratch=cbc_scratch,
               caut_via_neighbours=True,
               counters=(Counter("brakes", "CBC brakes (infeasible QPs), agent-steps"),
                         Counter("fallbacks", "CBC agent-steps finished by the OSQP fallback")),
               stage="tiring.cbc_stage:CBCStage"),
        Method(name="orca", avoid=f"{avoid}.orca:avoid",
               caut_min=0.1, caut_max=10.0, caut_scale="log", t_end=12000.0,
               caut_meaning="time horizon, seconds", label="ORCA", caut_short="time horizon, s",
               needs_neighbours=True, scratch=orca_scratch, caut_via_neighbours=True,
               listed_inputs=f"{avoid}.orca:listed_inputs",
               counters=(Counter("lp3", "ORCA agent-steps that needed linear program 3"),)),
    ]
    rules = [Rule(name=DEFAULT_RULE, desired="tiring.kernels.common:desired_inputs",
                  label="Ring (delayed attraction)", reads_caut=False)]
    return methods, rules


def _register_builtins():
    global BUILTIN
    methods, rules = _builtins()
    for m in methods:
        register_method(m)
    for r in rules:
        register_rule(r)
    BUILTIN = frozenset(m.name for m in methods) | frozenset(r.name for r in rules)


_register_builtins()

__all__ = ["Method", "Rule", "Scratch", "Counter", "WindowMetric", "register_method",
           "register_rule", "get", "get_rule", "METHODS", "RULES"]
