"""Sweep grids: a TOML file (or a built-in preset) -> a validated ``Grid``.

The schema is documented in docs/GRID.md. Everything is checked here, before any store exists:
unknown keys, malformed axes, empty or non-increasing axes, values outside SPEC ranges and fixed
parameters that ``Params`` rejects all raise ``ConfigError`` with one line naming the problem.

A grid is the Cartesian product algorithm x n_agents x radius x sensing x cautiousness x seed,
optionally restricted by ``[[select]]`` blocks to a union of sub-products of its
(algorithm, n_agents, radius, sensing) cells. A *cell* (one algorithm, N, r and l_r with all its
cautiousness values and seeds) is the unit of storage (one zarr chunk per metric) and of
completion (one entry of the store's ``done`` mask). A *task* is a run of consecutive cells of one
algorithm and N that the engine simulates in one batch.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import tomllib
from dataclasses import dataclass, field
from importlib import resources

import numpy as np

from . import registry
from .errors import ConfigError

GRID_FORMAT = 1  # bump when the meaning of a grid changes (it is part of the fingerprint)
DEFAULT_TASK_SWARMS = 1024
MAX_AXIS_VALUES = 100_000  # values of one axis
MAX_CELLS = 10_000_000  # algorithm x n_agents x radius x sensing
MAX_CELL_SIMULATIONS = 1_000_000  # cautiousness values x seeds: one chunk of each metric
MAX_INT = 2**63 - 1  # integer axes are stored as int64
AXES = ("algorithms", "n_agents", "radius", "sensing", "seeds")
TOP_KEYS = ("name", "description", "algorithms", "n_agents", "radius", "sensing", "seeds",
            "cautiousness", "params", "select", "task_swarms", "methods")
SELECT_KEYS = ("algorithms", "n_agents", "radius", "sensing")
# Params fields a grid may fix ([params] and [params.<algorithm>]); the others are axes
FIXED_PARAMS = ("alpha", "delay", "beta", "v0", "a_max", "t_end", "window", "dt", "sample_every",
                "collisions", "neighbours", "cbc_solver", "rule")
AXIS_PARAMS = ("algorithm", "n_agents", "radius", "sensing", "cautiousness")


def presets() -> list[str]:
    """Names of the built-in grids (tiring/presets/*.toml)."""
    folder = resources.files("tiring").joinpath("presets")
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def preset_text(name: str) -> str:
    path = resources.files("tiring").joinpath("presets", f"{name}.toml")
    if not path.is_file():
        raise ConfigError(f"grid: unknown preset {name!r}; presets: {', '.join(presets())}")
    return path.read_text(encoding="utf-8")


# ---------------------------------------------------------------- axis parsing

def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _check_unknown(where: str, table: dict, allowed) -> None:
    for key in table:
        if key not in allowed:
            raise ConfigError(f"{where}: unknown key {key!r} (allowed: {', '.join(allowed)})")


def geomspace(start: float, stop: float, num: int) -> np.ndarray:
    """``num`` values from ``start`` to ``stop`` (both > 0) in geometric progression, the same bits
    on every machine (docs/GRID.md, "Values"): numpy.geomspace's recipe, 10 ** linspace(log10
    start, log10 stop), with the two logarithms and every power correctly rounded through
    ``decimal`` (50 digits) instead of the vector unit's ``pow``, whose last bit differs between
    instruction sets; linspace is IEEE multiplication and addition, exact-rounded everywhere.
    The ends are exactly ``start`` and ``stop``."""
    from decimal import Decimal, localcontext

    with localcontext() as ctx:
        ctx.prec = 50
        exponents = np.linspace(float(Decimal(start).log10()), float(Decimal(stop).log10()), num)
        values = np.array([float(Decimal(10) ** Decimal(float(e))) for e in exponents])
    values[0], values[-1] = start, stop
    return values


def _float_axis(name: str, spec) -> np.ndarray:
    """A list of numbers, {linspace = [start, stop, num]} or {logspace = [start, stop, num]}."""
    if isinstance(spec, dict):
        if len(spec) != 1 or next(iter(spec)) not in ("linspace", "logspace"):
            raise ConfigError(f"{name}: expected a list, {{linspace = [start, stop, num]}} or "
                              f"{{logspace = [start, stop, num]}}, got {spec!r}")
        kind, args = next(iter(spec.items()))
        if (not isinstance(args, list) or len(args) != 3 or not all(_is_number(a) for a in args)):
            raise ConfigError(f"{name}: {kind} takes [start, stop, num], got {args!r}")
        start, stop, num = args
        start, stop = _as_float(name, start), _as_float(name, stop)
        if not (isinstance(num, int) and 1 <= num <= MAX_AXIS_VALUES):
            raise ConfigError(f"{name}: {kind} needs an integer num in [1, {MAX_AXIS_VALUES}], got {num!r}")
        if not (math.isfinite(start) and math.isfinite(stop)):
            raise ConfigError(f"{name}: {kind} bounds must be finite, got {args!r}")
        if kind == "linspace":
            values = np.linspace(float(start), float(stop), num)
        else:
            if start <= 0 or stop <= 0:
                raise ConfigError(f"{name}: logspace takes positive start and stop values "
                                  f"(not exponents), got {args!r}")
            values = geomspace(float(start), float(stop), num)
    elif isinstance(spec, list):
        if not all(_is_number(v) for v in spec):
            raise ConfigError(f"{name}: expected numbers, got {spec!r}")
        values = np.asarray([_as_float(name, v) for v in spec], dtype=np.float64)
    else:
        raise ConfigError(f"{name}: expected a list, {{linspace = [...]}} or {{logspace = [...]}}, "
                          f"got {spec!r}")
    _check_increasing(name, values)
    return values.astype(np.float64)


def _int_axis(name: str, spec) -> np.ndarray:
    """A list of integers or {range = [start, stop]} / {range = [start, stop, step]} (half-open)."""
    if isinstance(spec, dict):
        if list(spec) != ["range"]:
            raise ConfigError(f"{name}: expected a list of integers or {{range = [start, stop]}}, "
                              f"got {spec!r}")
        args = spec["range"]
        if (not isinstance(args, list) or len(args) not in (2, 3)
                or not all(isinstance(a, int) and not isinstance(a, bool) for a in args)):
            raise ConfigError(f"{name}: range takes integers [start, stop] or [start, stop, step], "
                              f"got {args!r}")
        if len(args) == 3 and args[2] <= 0:
            raise ConfigError(f"{name}: range step must be > 0, got {args[2]!r}")
        _check_ints(name, args)
        n = len(range(*args))
        if n > MAX_AXIS_VALUES:
            raise ConfigError(f"{name}: range {args!r} has {n:,} values, over the limit of {MAX_AXIS_VALUES:,}")
        values = np.arange(*args, dtype=np.int64)
    elif isinstance(spec, list):
        if not all(isinstance(v, int) and not isinstance(v, bool) for v in spec):
            raise ConfigError(f"{name}: expected integers, got {spec!r}")
        _check_ints(name, spec)
        values = np.asarray(spec, dtype=np.int64)
    else:
        raise ConfigError(f"{name}: expected a list of integers or {{range = [start, stop]}}, "
                          f"got {spec!r}")
    _check_increasing(name, values)
    return values


def _as_float(name: str, v) -> float:
    try:
        return float(v)
    except OverflowError:
        raise ConfigError(f"{name}: {v} is too large for a float") from None


def _check_ints(name: str, values) -> None:
    for v in values:
        if not -MAX_INT <= v <= MAX_INT:
            raise ConfigError(f"{name}: {v} is outside the limits +-{MAX_INT} (int64)")


def _check_increasing(name: str, values: np.ndarray) -> None:
    if values.size == 0:
        raise ConfigError(f"{name}: the axis is empty")
    if values.size > MAX_AXIS_VALUES:
        raise ConfigError(f"{name}: {values.size:,} values, over the limit of {MAX_AXIS_VALUES:,}")
    if not np.all(np.isfinite(values)):
        raise ConfigError(f"{name}: values must be finite, got {values.tolist()!r}")
    if values.size > 1 and not np.all(np.diff(values) > 0):
        bad = int(np.argmin(np.diff(values) > 0))
        raise ConfigError(f"{name}: values must be strictly increasing, got {values[bad]!r} "
                          f"then {values[bad + 1]!r}")


def _default_cautiousness(alg: str, count: int) -> np.ndarray:
    m = registry.get(alg)
    if not (math.isfinite(m.caut_min) and math.isfinite(m.caut_max)):
        raise ConfigError(f"cautiousness.{alg}: {alg}'s c_r range [{m.caut_min:g}, "
                          f"{m.caut_max:g}] is unbounded; list its values")
    if m.caut_scale == "log":
        v = geomspace(m.caut_min, m.caut_max, count)
    else:
        v = np.linspace(m.caut_min, m.caut_max, count)
    if count >= 1:
        v[0] = m.caut_min
    if count >= 2:
        v[-1] = m.caut_max
    return v


def _on_axis(name: str, values, axis: np.ndarray, is_int: bool) -> list[int]:
    """Indices into ``axis`` of the listed values (floats matched to 1e-9 of the axis span)."""
    if not isinstance(values, list) or not values:
        raise ConfigError(f"{name}: expected a non-empty list of values on the grid's axis")
    axis = axis.astype(np.float64)
    span = float(axis[-1] - axis[0]) if axis.size > 1 else 1.0
    tol = 1e-9 * max(span, abs(float(axis[-1])), 1e-12)
    out = []
    for v in values:
        ok = (isinstance(v, int) and not isinstance(v, bool)) if is_int else _is_number(v)
        if not ok:
            raise ConfigError(f"{name}: {v!r} is not a {'integer' if is_int else 'number'}")
        hits = np.flatnonzero(np.abs(axis - _as_float(name, v)) <= tol)
        if hits.size == 0:
            raise ConfigError(f"{name}: {v!r} is not on the axis {axis.tolist()!r}")
        out.append(int(hits[0]))
    return sorted(set(out))


# ---------------------------------------------------------------- the grid

@dataclass
class Task:
    """Consecutive cells of one algorithm and N, simulated in one engine batch."""

    index: int
    algorithm: str
    a: int  # algorithm index
    m: int  # n_agents index
    cells: list  # [(r_index, l_index), ...] in store order
    simulations: int


@dataclass
class Grid:
    name: str
    description: str
    algorithms: tuple
    n_agents: np.ndarray
    radius: np.ndarray
    sensing: np.ndarray
    seeds: np.ndarray
    cautiousness: np.ndarray  # [A, C], NaN for algorithm "none"
    params: dict  # algorithm -> {fixed Params field: value} as given (merged with [params])
    selected: np.ndarray  # [A, M, R, L] bool
    task_swarms: int = DEFAULT_TASK_SWARMS
    source: str = ""
    _spec: dict = field(default_factory=dict, repr=False)

    # ---- shape
    @property
    def shape(self) -> tuple:
        return (len(self.algorithms), len(self.n_agents), len(self.radius), len(self.sensing),
                self.cautiousness.shape[1], len(self.seeds))

    @property
    def n_caut(self) -> int:
        return self.cautiousness.shape[1]

    def cell_simulations(self, a: int) -> int:
        """Simulations run for one cell of algorithm index ``a`` ('none' ignores c_r: seeds only)."""
        z = len(self.seeds)
        return z if self.algorithms[a] == "none" else z * self.n_caut

    def cells(self) -> list[tuple]:
        """Selected cells (a, m, r, l) in store order."""
        return [tuple(int(i) for i in idx) for idx in np.argwhere(self.selected)]

    @property
    def total_simulations(self) -> int:
        counts = self.selected.sum(axis=(1, 2, 3))
        return int(sum(int(counts[a]) * self.cell_simulations(a) for a in range(len(self.algorithms))))

    def tasks(self) -> list[Task]:
        """The partition of the selected cells into tasks: a pure function of the grid."""
        out: list[Task] = []
        cur = None
        for a, m, r, l in self.cells():
            per = self.cell_simulations(a)
            if cur is None or (cur.a, cur.m) != (a, m) or cur.simulations >= self.task_swarms:
                cur = Task(len(out), self.algorithms[a], a, m, [], 0)
                out.append(cur)
            cur.cells.append((r, l))
            cur.simulations += per
        return out

    # ---- parameters
    def base_params(self, algorithm: str, n_agents: int, radius: float, sensing: float,
                    cautiousness: float | None = None):
        from .params import Params

        kw = dict(self.params[algorithm])
        if algorithm != "none" and cautiousness is not None:
            kw["cautiousness"] = float(cautiousness)
        return Params(algorithm=algorithm, n_agents=int(n_agents), radius=float(radius),
                      sensing=float(sensing), **kw)

    def resolved_params(self, algorithm: str) -> dict:
        """Every fixed Params field for ``algorithm`` (defaults filled in), JSON-able."""
        p = self.base_params(algorithm, int(self.n_agents[0]), float(self.radius[0]),
                             float(self.sensing[0]))
        return {k: v for k, v in p.to_dict().items() if k not in AXIS_PARAMS}

    def time_steps(self) -> dict:
        """Per algorithm, per radius: dt, delay_steps, effective_delay, and t_end, window."""
        out = {}
        for alg in self.algorithms:
            ps = [self.base_params(alg, int(self.n_agents[0]), float(r), float(self.sensing[0]))
                  for r in self.radius]
            out[alg] = {
                "dt": [p.time_step for p in ps],
                "delay_steps": [p.delay_steps for p in ps],
                "effective_delay": [p.effective_delay for p in ps],
                "t_end": ps[0].t_end,
                "window": ps[0].window,
            }
        return out

    @property
    def metric_names(self) -> tuple:
        """The per-simulation arrays of the grid's sweep store (``tiring.store.grid_metrics``)."""
        from .result import metric_info

        return tuple(metric_info(self.algorithms, self.rules))

    @property
    def rules(self) -> tuple:
        """The swarming rules the grid's simulations use (``Params.rule``), each once."""
        out = []
        for alg in self.algorithms:
            rule = self.params[alg].get("rule", registry.DEFAULT_RULE)
            if rule not in out:
                out.append(rule)
        return tuple(out)

    # ---- identity
    def spec(self) -> dict:
        """The grid as a JSON-able dict in the TOML schema, every axis an explicit list."""
        return json.loads(json.dumps(self._spec))

    def fingerprint(self) -> str:
        """sha256 of what determines the values: axes, selection and resolved parameters."""
        caut = {alg: [None if not math.isfinite(v) else float(v) for v in self.cautiousness[a]]
                for a, alg in enumerate(self.algorithms)}
        material = {
            "format": GRID_FORMAT,
            "algorithms": list(self.algorithms),
            "n_agents": self.n_agents.tolist(),
            "radius": self.radius.tolist(),
            "sensing": self.sensing.tolist(),
            "seeds": self.seeds.tolist(),
            "cautiousness": caut,
            "params": {alg: _without_default_rule(self.resolved_params(alg))
                       for alg in self.algorithms},
            "selected": np.flatnonzero(self.selected.ravel()).tolist(),
        }
        text = json.dumps(material, sort_keys=True, separators=(",", ":"), allow_nan=False)
        return hashlib.sha256(text.encode()).hexdigest()


MAX_UPGRADE_ULPS = 4  # an earlier scheme's float values this close to this one's are the same grid


def ulps_apart(a, b) -> np.ndarray:
    """Distance in units in the last place between float64 arrays ``a`` and ``b`` (same shape),
    as int64 (0 where both are NaN; huge where only one is)."""
    def ordered(x):
        bits = np.asarray(x, dtype=np.float64).view(np.int64)
        return np.where(bits < 0, np.int64(-2**63) - bits, bits)  # monotone in the float's value

    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    both_nan = np.isnan(a) & np.isnan(b)
    with np.errstate(over="ignore"):
        d = np.abs(ordered(a).astype(object) - ordered(b).astype(object))
    return np.where(both_nan, 0, np.minimum(d, 2**62)).astype(np.int64)


def compare(stored: "Grid", grid: "Grid") -> tuple:
    """How grid ``stored`` (as a store recorded it) differs from ``grid``: (the first difference
    as text naming the field, the index and both values, or None; the largest distance in ulps
    between their float axes). Float values count as equal within MAX_UPGRADE_ULPS (an earlier
    scheme's log-spaced values differ in the last bit on some CPUs); everything else must be
    equal exactly."""
    exact = (("algorithms", list(stored.algorithms), list(grid.algorithms)),
             ("n_agents", stored.n_agents.tolist(), grid.n_agents.tolist()),
             ("seeds", stored.seeds.tolist(), grid.seeds.tolist()))
    for name, a, b in exact:
        if a != b:
            return f"{name}: the store has {a!r}, this grid {b!r}", 0
    worst = 0
    floats = [("radius", stored.radius, grid.radius), ("sensing", stored.sensing, grid.sensing)]
    floats += [(f"cautiousness.{alg}", stored.cautiousness[k], grid.cautiousness[k])
               for k, alg in enumerate(grid.algorithms)]
    for name, a, b in floats:
        if a.shape != b.shape:
            return f"{name}: the store has {a.size} values, this grid {b.size}", worst
        d = ulps_apart(a, b)
        if d.size and int(d.max()) > MAX_UPGRADE_ULPS:
            i = int(np.argmax(d > MAX_UPGRADE_ULPS))
            return (f"{name}[{i}]: the store has {float(a[i])!r}, this grid {float(b[i])!r}"), worst
        worst = max(worst, int(d.max()) if d.size else 0)
    for alg in grid.algorithms:
        a, b = stored.resolved_params(alg), grid.resolved_params(alg)
        for key in sorted(set(a) | set(b)):
            if a.get(key) != b.get(key):
                return f"params.{alg}.{key}: the store has {a.get(key)!r}, this grid {b.get(key)!r}", worst
    if not np.array_equal(stored.selected, grid.selected):
        cell = tuple(int(i) for i in np.argwhere(stored.selected != grid.selected)[0])
        return (f"select: cell {cell} is {'in' if stored.selected[cell] else 'not in'} the store's "
                f"grid and {'in' if grid.selected[cell] else 'not in'} this one"), worst
    return None, worst


def _without_default_rule(params: dict) -> dict:
    """The fingerprint leaves out ``rule`` when it is the default (grids made before rules were
    a parameter keep their fingerprint)."""
    if params.get("rule") == registry.DEFAULT_RULE:
        params = {k: v for k, v in params.items() if k != "rule"}
    return params


def _load_methods(table, base_dir: str | None) -> dict:
    """The ``[methods]`` table {name: plug-in file}: loads each file (``tiring.plugins``; paths
    relative to ``base_dir``, the grid file's folder) and checks it declares ``name``. Returns
    {name: absolute path}."""
    from . import plugins

    if table is None:
        return {}
    if not isinstance(table, dict):
        raise ConfigError(f"methods: expected a table of name = \"file.py\", got {table!r}")
    out = {}
    for name, path in table.items():
        if not isinstance(path, str) or not path:
            raise ConfigError(f"methods.{name}: expected the path of a plug-in file, got {path!r}")
        full = path if os.path.isabs(path) or base_dir is None else os.path.join(base_dir, path)
        full = os.path.abspath(full)
        declared = [d.name for d in plugins.load_file(full)]
        if name not in declared:
            raise ConfigError(f"methods.{name}: {path!r} declares {', '.join(declared)}, not {name!r}")
        out[name] = full
    return out


def parse(spec: dict, *, source: str = "", default_name: str = "grid",
          base_dir: str | None = None) -> Grid:
    """Validate a grid given as a dict (a parsed TOML file) and build the ``Grid``.

    ``base_dir``: the folder that the ``[methods]`` table's relative paths start from (the grid
    file's; default the current folder).
    """
    name, description = _parse_header(spec, default_name)
    methods = _load_methods(spec.get("methods"), base_dir)
    algs = _parse_algorithms(spec["algorithms"])
    n_agents, radius, sensing, seeds = _parse_axes(spec)
    count, caut = _parse_cautiousness(spec.get("cautiousness", {}), algs)
    base, overrides = _parse_params(spec.get("params", {}), algs)
    params = {alg: {**base, **overrides.get(alg, {})} for alg in algs}
    blocks = spec.get("select")
    selected = _parse_select(blocks, algs, n_agents, radius, sensing)
    task_swarms = spec.get("task_swarms", DEFAULT_TASK_SWARMS)
    if not isinstance(task_swarms, int) or isinstance(task_swarms, bool) or task_swarms < 1:
        raise ConfigError(f"task_swarms: expected an integer >= 1, got {task_swarms!r}")

    resolved = {
        "name": name,
        "description": description,
        "algorithms": list(algs),
        "n_agents": n_agents.tolist(),
        "radius": radius.tolist(),
        "sensing": sensing.tolist(),
        "seeds": seeds.tolist(),
        "cautiousness": {"count": int(count),
                         **{alg: caut[i].tolist() for i, alg in enumerate(algs) if alg != "none"}},
        "params": {**base, **{alg: o for alg, o in overrides.items()}},
        "task_swarms": task_swarms,
    }
    if methods:
        resolved["methods"] = methods
    if blocks is not None:
        resolved["select"] = [
            {k: (list(v) if isinstance(v, list) else v) for k, v in b.items()} for b in blocks]
    grid = Grid(name=name, description=description, algorithms=tuple(algs), n_agents=n_agents,
                radius=radius, sensing=sensing, seeds=seeds, cautiousness=caut, params=params,
                selected=selected, task_swarms=task_swarms, source=source, _spec=resolved)
    if not selected.any():
        raise ConfigError("select: selects no cells")
    _check_params(grid)
    _check_batches(grid)
    return grid


def _parse_header(spec, default_name: str) -> tuple[str, str]:
    if not isinstance(spec, dict):
        raise ConfigError(f"grid: expected a table, got {type(spec).__name__}")
    _check_unknown("grid", spec, TOP_KEYS)
    for key in ("algorithms", "radius", "sensing", "seeds"):
        if key not in spec:
            raise ConfigError(f"grid: missing required key {key!r}")
    name = spec.get("name", default_name)
    description = spec.get("description", "")
    if not isinstance(name, str) or not isinstance(description, str):
        raise ConfigError("grid: name and description must be strings")
    return name, description


def _parse_algorithms(algs) -> list[str]:
    if not isinstance(algs, list) or not algs:
        raise ConfigError(f"algorithms: expected a non-empty list of names, got {algs!r}")
    for a in algs:
        if not isinstance(a, str):
            raise ConfigError(f"algorithms: expected names, got {a!r}")
        registry.get(a)  # raises ConfigError for unknown names
    if len(set(algs)) != len(algs):
        raise ConfigError(f"algorithms: listed twice in {algs!r}")
    return list(algs)


def _parse_axes(spec) -> tuple:
    """n_agents, radius, sensing and seeds, each checked against its SPEC range."""
    n_agents = _int_axis("n_agents", spec.get("n_agents", [20]))
    if n_agents[0] < 2:
        raise ConfigError(f"n_agents: must be >= 2, got {int(n_agents[0])}")
    radius = _float_axis("radius", spec["radius"])
    if radius[0] < 0:
        raise ConfigError(f"radius: must be >= 0, got {float(radius[0])!r}")
    sensing = _float_axis("sensing", spec["sensing"])
    if sensing[0] < 0:
        raise ConfigError(f"sensing: must be >= 0, got {float(sensing[0])!r}")
    seeds = _int_axis("seeds", spec["seeds"])
    if seeds[0] < 0:
        raise ConfigError(f"seeds: must be >= 0, got {int(seeds[0])}")
    return n_agents, radius, sensing, seeds


def _parse_cautiousness(ctab, algs) -> tuple[int, np.ndarray]:
    """(count, cautiousness [A, count]): each algorithm's listed values or its registry range."""
    if not isinstance(ctab, dict):
        raise ConfigError(f"cautiousness: expected a table, got {ctab!r}")
    _check_unknown("cautiousness", ctab, ("count",) + tuple(registry.METHODS))
    count = ctab.get("count")
    if count is not None and (not isinstance(count, int) or isinstance(count, bool)
                              or not 1 <= count <= MAX_AXIS_VALUES):
        raise ConfigError(f"cautiousness.count: expected an integer in [1, {MAX_AXIS_VALUES}], "
                          f"got {count!r}")
    explicit = {}
    for alg, axis in ctab.items():
        if alg == "count":
            continue
        if alg not in algs:
            raise ConfigError(f"cautiousness.{alg}: {alg!r} is not in algorithms")
        if alg == "none":
            raise ConfigError("cautiousness.none: algorithm 'none' ignores cautiousness")
        explicit[alg] = _float_axis(f"cautiousness.{alg}", axis)
    lengths = {len(v) for v in explicit.values()}
    if count is None:
        if len(lengths) == 1:
            count = lengths.pop()
        elif not lengths and all(a == "none" for a in algs):
            count = 1
        elif not lengths:
            raise ConfigError("cautiousness.count: required (how many c_r values per algorithm)")
        else:
            raise ConfigError(f"cautiousness: every algorithm needs the same number of values, "
                              f"got {sorted(lengths)}")
    caut = np.full((len(algs), count), np.nan)
    for i, alg in enumerate(algs):
        if alg == "none":
            continue
        v = explicit.get(alg)
        if v is None:
            v = _default_cautiousness(alg, count)
        elif len(v) != count:
            raise ConfigError(f"cautiousness.{alg}: {len(v)} values, but count is {count}")
        m = registry.get(alg)
        if v[0] < m.caut_min or v[-1] > m.caut_max:
            bad = v[0] if v[0] < m.caut_min else v[-1]
            raise ConfigError(f"cautiousness.{alg}: {float(bad)!r} is outside {alg}'s range "
                              f"[{m.caut_min:g}, {m.caut_max:g}]")
        caut[i] = v
    return count, caut


def _parse_params(ptab, algs) -> tuple[dict, dict]:
    """([params] for every algorithm, {algorithm: its [params.<algorithm>] overrides})."""
    if not isinstance(ptab, dict):
        raise ConfigError(f"params: expected a table, got {ptab!r}")
    base = {}
    overrides = {}
    for key, value in ptab.items():
        if key in registry.METHODS:
            if key not in algs:
                raise ConfigError(f"params.{key}: {key!r} is not in algorithms")
            if not isinstance(value, dict):
                raise ConfigError(f"params.{key}: expected a table of parameters, got {value!r}")
            for k in value:
                if k in AXIS_PARAMS:
                    raise ConfigError(f"params.{key}.{k}: {k!r} is an axis of the grid, not a fixed parameter")
            _check_unknown(f"params.{key}", value, FIXED_PARAMS)
            overrides[key] = dict(value)
        elif key in AXIS_PARAMS:
            raise ConfigError(f"params.{key}: {key!r} is an axis of the grid, not a fixed parameter")
        elif key in FIXED_PARAMS:
            base[key] = value
        else:
            raise ConfigError(f"params: unknown key {key!r} (allowed: {', '.join(FIXED_PARAMS)} "
                              f"or a table per algorithm)")
    return base, overrides


def _parse_select(blocks, algs, n_agents, radius, sensing) -> np.ndarray:
    """selected [A, M, R, L]: every cell, or the union of the [[select]] blocks."""
    A, M, R, L = len(algs), len(n_agents), len(radius), len(sensing)
    if A * M * R * L > MAX_CELLS:
        raise ConfigError(f"grid: {A} x {M} x {R} x {L} = {A * M * R * L:,} cells, over the limit of "
                          f"{MAX_CELLS:,}")
    if blocks is None:
        return np.ones((A, M, R, L), dtype=bool)
    if not isinstance(blocks, list) or not blocks or not all(isinstance(b, dict) for b in blocks):
        raise ConfigError("select: expected one or more [[select]] tables")
    selected = np.zeros((A, M, R, L), dtype=bool)
    for k, b in enumerate(blocks):
        where = f"select[{k}]"
        _check_unknown(where, b, SELECT_KEYS)
        ia = list(range(A))
        if "algorithms" in b:
            if not isinstance(b["algorithms"], list) or not b["algorithms"]:
                raise ConfigError(f"{where}.algorithms: expected a non-empty list")
            for x in b["algorithms"]:
                if x not in algs:
                    raise ConfigError(f"{where}.algorithms: {x!r} is not in algorithms")
            ia = sorted({algs.index(x) for x in b["algorithms"]})
        im = _on_axis(f"{where}.n_agents", b["n_agents"], n_agents, True) if "n_agents" in b else range(M)
        ir = _on_axis(f"{where}.radius", b["radius"], radius, False) if "radius" in b else range(R)
        il = _on_axis(f"{where}.sensing", b["sensing"], sensing, False) if "sensing" in b else range(L)
        selected[np.ix_(list(ia), list(im), list(ir), list(il))] = True
    return selected


def _check_batches(grid: Grid) -> None:
    """Every cell's chunk and every task's batch must fit: ConfigError naming the limit."""
    per_cell = grid.n_caut * len(grid.seeds)
    if per_cell > MAX_CELL_SIMULATIONS:
        raise ConfigError(f"grid: {grid.n_caut} cautiousness values x {len(grid.seeds)} seeds = "
                          f"{per_cell:,} simulations per cell, over the limit of "
                          f"{MAX_CELL_SIMULATIONS:,} (one chunk per cell)")
    from .memory import check_batch

    for a, alg in enumerate(grid.algorithms):
        per = grid.cell_simulations(a)
        for m in range(len(grid.n_agents)):
            cells = int(grid.selected[a, m].sum())
            if not cells:
                continue
            largest = min(cells, -(-grid.task_swarms // per)) * per  # a task takes whole cells
            p = grid.base_params(alg, int(grid.n_agents[m]), float(grid.radius[0]),
                                 float(grid.sensing[0]))  # the smallest r has the longest delay buffer
            try:
                check_batch(p, largest, field="task_swarms")
            except ConfigError as e:
                raise ConfigError(f"{e}; lower task_swarms ({grid.task_swarms}) or the seeds per "
                                  f"cell") from None


def _check_params(grid: Grid) -> None:
    """Let ``Params`` judge the fixed parameters at every axis value (one axis at a time)."""
    for a, alg in enumerate(grid.algorithms):
        n0, r0, l0 = grid.n_agents[0], grid.radius[0], grid.sensing[0]
        c = grid.cautiousness[a]
        c0 = None if alg == "none" else c[0]
        try:
            for n in grid.n_agents:
                grid.base_params(alg, n, r0, l0, c0)
            for r in grid.radius:
                p = grid.base_params(alg, n0, r, l0, c0)
                if p.time_step > p.t_end:
                    raise ConfigError(f"dt: {p.time_step!r} is longer than t_end = {p.t_end!r}")
            for l in grid.sensing:
                grid.base_params(alg, n0, r0, l, c0)
            if alg != "none":
                for cv in c:
                    grid.base_params(alg, n0, r0, l0, cv)
        except ConfigError as e:
            raise ConfigError(f"params ({alg}): {e}") from None
        except TypeError as e:
            raise ConfigError(f"params ({alg}): {e}") from None


def loads(text: str, *, default_name: str = "grid", base_dir: str | None = None) -> Grid:
    try:
        spec = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"grid: malformed TOML: {e}") from None
    return parse(spec, source=text, default_name=default_name, base_dir=base_dir)


def load(grid) -> Grid:
    """A ``Grid``, a dict, a preset name (``demo``, ``quick``, ``fig3``, ``fig7``) or a TOML path."""
    if isinstance(grid, Grid):
        return grid
    if isinstance(grid, dict):
        return parse(grid)
    if not isinstance(grid, (str, os.PathLike)):
        raise ConfigError(f"grid: expected a preset name or a TOML file, got {grid!r}")
    text_path = os.fspath(grid)
    if os.path.isfile(text_path):
        try:
            with open(text_path, "rb") as f:
                raw = f.read()
        except OSError as e:
            raise ConfigError(f"grid: cannot read {text_path!r}: {e.strerror}") from None
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError:
            raise ConfigError(f"grid: {text_path!r} is not UTF-8 text") from None
        stem = os.path.splitext(os.path.basename(text_path))[0]
        return loads(text, default_name=stem, base_dir=os.path.dirname(os.path.abspath(text_path)))
    if os.path.exists(text_path):
        raise ConfigError(f"grid: {text_path!r} is not a file")
    if text_path in presets():
        return loads(preset_text(text_path), default_name=text_path)
    raise ConfigError(f"grid: {text_path!r} is neither a preset ({', '.join(presets())}) nor a TOML file")
