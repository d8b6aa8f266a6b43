"""The sweep store: a zarr v3 group laid out as docs/STORE_LAYOUT.md describes.

Only sweep drivers (``tiring.sweep``, one or several cooperating through ``tiring.claims``) write
a store. A driver writes a task's metric chunks first and marks its cells in ``done`` afterwards, so a store interrupted at any moment holds finished cells
(``done`` true, values final) and unfinished ones (``done`` false, values NaN or stale and about to
be rewritten). Every chunk write of zarr's LocalStore is atomic (a temporary file, then a rename),
and a new store is built in a temporary sibling folder and renamed into place, so no reader ever
sees a half-made store.

Nothing here imports Taichi.
"""
from __future__ import annotations

import datetime as _dt
import json
import os
import shutil
import uuid

import numpy as np

from . import signals
from .errors import ConfigError
from .result import METRICS

STORE_FORMAT = 1
KIND = "sweep"
DIMS = ("algorithm", "n_agents", "radius", "sensing", "caut_index", "seed")
CELL_DIMS = DIMS[:4]
COORDS_OF_METRICS = "cautiousness dt delay_steps effective_delay t_end window"


# ---------------------------------------------------------------- checks before touching anything

def _is_zarr_dir(path: str) -> bool:
    return os.path.isfile(os.path.join(path, "zarr.json")) or os.path.isfile(os.path.join(path, ".zgroup"))


def read_attrs(path: str) -> dict | None:
    """The group attributes of a zarr v3 group at ``path``, or None when it is not one."""
    meta = os.path.join(path, "zarr.json")
    try:
        with open(meta, encoding="utf-8") as f:
            doc = json.load(f)
    except (OSError, ValueError):
        return None
    if not isinstance(doc, dict) or doc.get("node_type") != "group":
        return None
    attrs = doc.get("attributes", {})
    return attrs if isinstance(attrs, dict) else {}


def path_kind(path: str, kind: str = KIND) -> str:
    """'missing', 'empty' (an empty folder), 'sweep' (a tiring store of ``kind``: a sweep store
    unless told otherwise), 'tiring-other' (another kind of tiring store), 'zarr' (a foreign zarr
    store) or 'foreign'."""
    if not os.path.lexists(path):
        return "missing"
    if not os.path.isdir(path):
        return "foreign"
    if not os.listdir(path):
        return "empty"
    attrs = read_attrs(path)
    if attrs is None:
        return "zarr" if _is_zarr_dir(path) else "foreign"
    if "tiring_store" not in attrs:
        return "zarr"
    return "sweep" if attrs.get("tiring_kind", KIND) == kind else "tiring-other"


def check_creatable(path: str) -> None:
    """Raise ConfigError (field ``out``) unless ``path`` can be created: its nearest existing
    ancestor is a folder in which a folder can be made (tried, then removed)."""
    parent = os.path.dirname(os.path.abspath(path))
    probe = parent
    while not os.path.lexists(probe):
        nxt = os.path.dirname(probe)
        if nxt == probe:
            break
        probe = nxt
    if not os.path.isdir(probe):
        raise ConfigError(f"out: cannot create {path!r}: {probe!r} is not a folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise ConfigError(f"out: cannot create {path!r}: {probe!r} is not writable")
    trial = os.path.join(probe, f".tiring-probe-{uuid.uuid4().hex[:8]}")
    try:  # permissions alone do not tell (/proc, read-only mounts, quotas)
        os.mkdir(trial)
        os.rmdir(trial)
    except OSError as e:
        raise ConfigError(f"out: cannot create {path!r} in {probe!r}: {e.strerror or e}") from None


def grid_metrics(grid) -> dict:
    """{name: (units, long_name)} of a sweep store's per-simulation arrays for ``grid``: the
    metrics of every store (``tiring.result.METRICS``), the counters of its plug-in methods and
    the window metrics of its rules (``tiring.result.metric_info``)."""
    from .result import metric_info

    return metric_info(grid.algorithms, grid.rules)


def choose_action(path, grid, *, overwrite: bool = False, arch: str | None = None,
                  precision: str | None = None, kind: str = KIND, metrics=None) -> dict:
    """Decide what to do with ``path`` for ``grid`` without touching it.

    Returns {"action": "create" | "resume" | "replace", "arch", "precision"}. Raises ConfigError
    for a foreign path, another grid's store (unless ``overwrite``), an unwritable location, or an
    arch or precision other than the store's when resuming. ``kind`` and ``metrics`` name the kind
    of store and its per-simulation arrays (the sweep's, ``grid_metrics``, unless told
    otherwise). A resume whose plug-ins changed is refused (``tiring.plugins.check_recorded``).
    """
    from . import plugins, runtime

    if metrics is None:
        metrics = tuple(grid_metrics(grid))

    path = os.fspath(path)
    if not path:
        raise ConfigError("out: empty path")
    found = path_kind(path, kind)
    if found in ("foreign", "zarr", "tiring-other"):
        what = {"foreign": f"is not a tiring {kind} store (a file or a non-empty folder)",
                "zarr": "is a zarr store that tiring did not make",
                "tiring-other": f"is another kind of tiring store, not a tiring {kind} store"}[found]
        raise ConfigError(f"out: {path!r} {what}; refusing to touch it")
    if found in ("missing", "empty"):
        check_creatable(path) if found == "missing" else _check_writable_dir(path)
        a, p = runtime.check(arch, precision)
        return {"action": "create", "arch": a, "precision": p}
    attrs = read_attrs(path)
    _check_writable_dir(path)
    if overwrite:
        _check_writable_dir(os.path.dirname(os.path.abspath(path)))
        a, p = runtime.check(arch, precision)
        return {"action": "replace", "arch": a, "precision": p}
    upgrade = same_grid(path, attrs, grid, field="out",
                        advice="use --overwrite to replace it or choose another --out")
    if attrs.get("tiring_store") != STORE_FORMAT:
        raise ConfigError(f"out: {path!r} has store format {attrs.get('tiring_store')!r}; "
                          f"this tiring writes format {STORE_FORMAT}")
    s_arch, s_prec = attrs.get("arch"), attrs.get("precision")
    if precision is not None and precision != s_prec:
        runtime.check(arch, precision)
        raise ConfigError(f"precision: the store was computed in {s_prec}; resuming in {precision} "
                          f"would mix precisions (use --precision {s_prec} or --overwrite)")
    set_arch = None
    if arch is not None and arch != s_arch:
        runtime.check(arch, precision)
        if _any_done(path):
            raise ConfigError(f"arch: the store was computed with --arch {s_arch}; resuming with "
                              f"{arch} could change values (use --arch {s_arch} or --overwrite)")
        set_arch = arch  # nothing computed yet: the store takes the new arch
    a, p = runtime.check(set_arch or s_arch, s_prec)
    plugins.check_recorded(attrs.get("plugins", {}), grid.algorithms, grid.rules, path)
    _check_arrays(path, grid, metrics)
    return {"action": "resume", "arch": a, "precision": p, "upgrade": upgrade, "set_arch": set_arch}


def _any_done(path: str) -> bool:
    """Whether any cell of the store at ``path`` is done (an unreadable ``done`` counts as yes)."""
    import zarr

    try:
        return bool(np.asarray(zarr.open_group(path, mode="r")["done"][...]).any())
    except Exception:  # noqa: BLE001 - damaged or missing: do not allow a switch
        return True


def record_resume(path, grid, plan: dict) -> None:
    """What resuming changes in the store's attributes (``plan`` from ``choose_action``): this
    scheme's fingerprint (``upgrade_fingerprint``) and an arch taken by a store with no done
    cell."""
    upgrade_fingerprint(path, grid, plan.get("upgrade"))
    if plan.get("set_arch"):
        with _lock(path), signals.protected():
            _group(path).attrs.update(arch=plan["set_arch"])


def _lock(path):
    from .claims import StoreLock

    return StoreLock(os.fspath(path))


def _group(path):
    import zarr

    return zarr.open_group(os.fspath(path), mode="r+")


def same_grid(path, attrs: dict, grid, *, field: str, advice: str):
    """Check that the store at ``path`` (its attributes ``attrs``) holds ``grid``. Returns None
    when its fingerprint is this grid's, or the upgrade to apply (``upgrade_fingerprint``) when
    it was made by an earlier scheme of the grid's values that agrees within
    ``tiring.grid.MAX_UPGRADE_ULPS`` (docs/GRID.md, "Values"). Raises ConfigError naming the
    first field, index and both values that differ."""
    from . import grid as grid_mod

    fp = grid.fingerprint()
    if attrs.get("fingerprint") == fp:
        return None
    where = (f"{os.fspath(path)!r} holds another grid ({str(attrs.get('grid_name', '?'))!r}, "
             f"fingerprint {str(attrs.get('fingerprint'))[:12]}), not this grid ({fp[:12]})")
    try:
        stored = grid_mod.parse(attrs.get("grid"))
    except (ConfigError, TypeError, KeyError, AttributeError):
        raise ConfigError(f"{field}: {where}; {advice}") from None
    diff, ulps = grid_mod.compare(stored, grid)
    if diff is not None:
        raise ConfigError(f"{field}: {where}: {diff}; {advice}")
    return {"from_fingerprint": attrs.get("fingerprint"), "to_fingerprint": fp, "max_ulps": ulps}


def upgrade_fingerprint(path, grid, upgrade: dict | None) -> None:
    """Record this scheme's fingerprint and grid in the store at ``path`` whose values agree
    with it within a few ulps (``upgrade`` from ``same_grid``; None: nothing to do). The
    coordinates keep the values the finished cells were computed with."""
    if not upgrade:
        return
    import zarr

    from .claims import StoreLock

    with StoreLock(os.fspath(path)), signals.protected():
        g = zarr.open_group(os.fspath(path), mode="r+")
        history = list(g.attrs.get("fingerprint_upgrades", []))
        g.attrs.update(fingerprint=grid.fingerprint(), grid=grid.spec(),
                       fingerprint_upgrades=history + [{**upgrade, "when": _now()}])


def _check_writable_dir(path: str) -> None:
    if not os.access(path, os.W_OK | os.X_OK):
        raise ConfigError(f"out: {path!r} is not writable")


def _check_arrays(path: str, grid, metrics=METRICS) -> None:
    """A store with the right fingerprint must also have every array in the right shape."""
    import zarr

    try:
        g = zarr.open_group(path, mode="r")
        shape = grid.shape
        for name in metrics:
            if tuple(g[name].shape) != shape:
                raise ConfigError(f"out: {path!r}: array {name!r} has shape {g[name].shape}, "
                                  f"expected {shape}")
        if tuple(g["done"].shape) != shape[:4]:
            raise ConfigError(f"out: {path!r}: array 'done' has the wrong shape")
    except KeyError as e:
        raise ConfigError(f"out: {path!r} is a damaged tiring store (missing {e}); use --overwrite") from None


# ---------------------------------------------------------------- creation

def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def chunk_codecs() -> list:
    """Every array's bytes-to-bytes codecs: zstd, then a crc32c checksum of the compressed chunk,
    so that a damaged chunk file raises on read instead of decoding to garbage."""
    from zarr.codecs import Crc32cCodec, ZstdCodec

    return [ZstdCodec(level=0), Crc32cCodec()]


def _attributes(grid, arch: str, precision: str, kind: str) -> dict:
    """The group attributes of a new store (docs/STORE_LAYOUT.md); ``plugins``: what
    ``tiring.plugins.store_record`` says of each plug-in the grid uses (origin, labels, c_r
    scale, counters)."""
    from . import __version__
    from . import plugins, registry

    steps = grid.time_steps()
    return {
        "tiring_store": STORE_FORMAT,
        "tiring_kind": kind,
        "grid": grid.spec(),
        "grid_name": grid.name,
        "grid_source": grid.source,
        "fingerprint": grid.fingerprint(),
        "tiring_version": __version__,
        "precision": precision,
        "arch": arch,
        "backend": None,
        "dt": {a: steps[a]["dt"] for a in grid.algorithms},
        "delay_steps": {a: steps[a]["delay_steps"] for a in grid.algorithms},
        "effective_delay": {a: steps[a]["effective_delay"] for a in grid.algorithms},
        "params": {a: grid.resolved_params(a) for a in grid.algorithms},
        "cautiousness_scale": {a: registry.get(a).caut_scale for a in grid.algorithms},
        "cautiousness_meaning": {a: registry.get(a).caut_meaning for a in grid.algorithms},
        "simulations": grid.total_simulations,
        "plugins": plugins.store_record(grid.algorithms, grid.rules),
        "created": _now(),
        "sessions": [],
    }


def coordinates(grid) -> dict:
    """{name: (values, dims, attrs, fill)} of every coordinate array: pure functions of the grid
    (so a damaged one can be rewritten)."""
    steps = grid.time_steps()
    algs = grid.algorithms

    def per_alg(key, dtype=np.float64):
        return np.array([steps[a][key] for a in algs], dtype=dtype)

    return {
        "algorithm": (np.array(algs, dtype=str), ["algorithm"],
                      {"long_name": "collision-avoidance method F"}, None),
        "n_agents": (grid.n_agents.astype(np.int64), ["n_agents"],
                     {"long_name": "agents per swarm N", "units": "1"}, None),
        "radius": (grid.radius, ["radius"], {"long_name": "agent radius r", "units": "length"}, None),
        "sensing": (grid.sensing, ["sensing"],
                    {"long_name": "sensing (neighbour) radius l_r", "units": "length"}, None),
        "caut_index": (np.arange(grid.n_caut, dtype=np.int64), ["caut_index"],
                       {"long_name": "index of the cautiousness value within its algorithm's range",
                        "units": "1"}, None),
        "seed": (grid.seeds.astype(np.int64), ["seed"],
                 {"long_name": "random seed of the initial headings", "units": "1"}, None),
        "cautiousness": (grid.cautiousness, ["algorithm", "caut_index"],
                         {"long_name": "cautiousness c_r (meaning and units per algorithm; NaN for none)",
                          "units": "per algorithm (orca: s; others: 1)"}, np.nan),
        "dt": (per_alg("dt"), ["algorithm", "radius"], {"long_name": "Euler step dt", "units": "s"},
               np.nan),
        "delay_steps": (per_alg("delay_steps", np.int64), ["algorithm", "radius"],
                        {"long_name": "communication delay in steps D", "units": "1"}, None),
        "effective_delay": (per_alg("effective_delay"), ["algorithm", "radius"],
                            {"long_name": "effective delay D*dt", "units": "s"}, np.nan),
        "t_end": (per_alg("t_end"), ["algorithm"], {"long_name": "simulated time t_end", "units": "s"},
                  np.nan),
        "window": (per_alg("window"), ["algorithm"], {"long_name": "metric window T", "units": "s"},
                   np.nan),
    }


# the per-cell arrays [algorithm, n_agents, radius, sensing]: dtype, fill, attributes
CELL_ARRAYS = {
    "selected": ("bool", False, {"long_name": "cell is part of the grid ([[select]])"}),
    "done": ("bool", False, {"long_name": "cell finished (all its cautiousness values and seeds)"}),
    "task_seconds": ("float64", np.nan, {
        "long_name": "engine wall time spent on the cell (its share of its task)", "units": "s"}),
    "finished_at": ("float64", np.nan, {
        "long_name": "when the cell was marked done (Unix time)",
        "units": "seconds since 1970-01-01 00:00:00 UTC"}),
}


def _create_arrays(g, grid, metrics: dict, cell_arrays: dict) -> None:
    """Every array of a new store in the (empty) group ``g``: the coordinates, ``metrics``
    {name: (units, long_name)} per simulation, and ``cell_arrays`` {name: (dtype, fill, attrs)}
    per cell after the standard ones."""
    A, M, R, L, C, Z = grid.shape
    codecs = chunk_codecs()
    for name, (data, dims, attrs, fill) in coordinates(grid).items():
        data = np.asarray(data)
        g.create_array(name, shape=data.shape, dtype=data.dtype if data.dtype.kind != "U" else str,
                       dimension_names=list(dims), attributes=attrs, compressors=codecs,
                       fill_value=fill)[...] = data
    for name, (units, long_name) in metrics.items():
        g.create_array(name, shape=(A, M, R, L, C, Z), chunks=(1, 1, 1, 1, C, Z),
                       dtype="float64", fill_value=np.nan, dimension_names=list(DIMS), compressors=codecs,
                       attributes={"units": units, "long_name": long_name,
                                   "coordinates": COORDS_OF_METRICS})
    for name, (dtype, fill, attrs) in {**CELL_ARRAYS, **cell_arrays}.items():
        g.create_array(name, shape=(A, M, R, L), chunks=(1, M, R, L), dtype=dtype, fill_value=fill,
                       dimension_names=list(CELL_DIMS), compressors=codecs, attributes=attrs)
    g["selected"][...] = grid.selected


def create(path, grid, *, arch: str, precision: str, replace: bool = False, kind: str = KIND,
           metrics: dict | None = None, cell_arrays: dict | None = None,
           attributes: dict | None = None) -> str:
    """Make the store for ``grid`` at ``path``: built beside it, then renamed into place.

    A store of another ``kind`` (the tuner's) names its own per-simulation arrays
    [algorithm, n_agents, radius, sensing, caut_index, seed] in ``metrics`` {name: (units,
    long_name)} (default: the sweep's metrics), adds per-cell arrays in ``cell_arrays`` {name:
    (dtype, fill, attrs)} and group attributes in ``attributes``.

    Returns "created", or "exists" when another process created the same grid's store at
    ``path`` meanwhile (then this one simply resumes it). Raises ConfigError when the path cannot
    be created or another grid's store appeared there.
    """
    import warnings

    import zarr

    path = os.path.abspath(os.fspath(path))
    parent = os.path.dirname(path)
    tmp = os.path.join(parent, f".{os.path.basename(path)}.creating-{uuid.uuid4().hex[:8]}")
    try:
        metrics = metrics if metrics is not None else grid_metrics(grid)
        attrs = {**_attributes(grid, arch, precision, kind), **(attributes or {})}
        if kind == KIND:
            attrs["metrics"] = list(metrics)  # the per-simulation arrays (Store writes them)
        try:
            os.makedirs(parent, exist_ok=True)
            g = zarr.open_group(tmp, mode="w-", zarr_format=3, attributes=attrs)
        except OSError as e:
            raise ConfigError(f"out: cannot create {path!r}: {e.strerror or e}") from None
        _create_arrays(g, grid, metrics, cell_arrays or {})
        with warnings.catch_warnings():  # "not part of the v3 specification": we know
            warnings.simplefilter("ignore")
            zarr.consolidate_metadata(tmp)  # array metadata never changes after this
        return _move_into_place(tmp, path, grid, replace, kind)
    finally:
        if os.path.lexists(tmp):
            shutil.rmtree(tmp, ignore_errors=True)


def _move_into_place(tmp: str, path: str, grid, replace: bool, kind: str) -> str:
    parent, base = os.path.dirname(path), os.path.basename(path)
    if replace and os.path.lexists(path):
        trash = os.path.join(parent, f".{base}.old-{uuid.uuid4().hex[:8]}")
        os.rename(path, trash)
        os.rename(tmp, path)
        shutil.rmtree(trash, ignore_errors=True)
        return "created"
    try:
        os.replace(tmp, path)  # onto a missing path or an empty folder
        return "created"
    except OSError:
        # another writer renamed its store into place first (two runs started together)
        if path_kind(path, kind) == "sweep" and (read_attrs(path) or {}).get("fingerprint") == grid.fingerprint():
            return "exists"
        raise ConfigError(f"out: {path!r} appeared while this store was being made, and it is "
                          f"not this grid's store; refusing to touch it") from None


# ---------------------------------------------------------------- the driver's writes

class Store:
    """An open sweep store for a writer: reads ``done``, writes results and marks cells done.

    Several writers may share one store (``tiring.claims``): each writes only the metric chunks of
    the tasks it claimed, and the updates that touch chunks or attributes shared by all writers
    (``done`` and the timings of an algorithm are one chunk each; the group attributes) are
    read-modify-writes under the store's lock.
    """

    def __init__(self, path):
        import zarr

        from .claims import StoreLock

        self.path = os.fspath(path)
        self.group = zarr.open_group(self.path, mode="r+")
        from .integrity import metric_names

        self._arrays = {name: self.group[name] for name in metric_names(self.group)}
        self.lock = StoreLock(self.path)

    @property
    def attrs(self) -> dict:
        return dict(self._fresh().attrs)

    def _fresh(self):
        """The group with its attributes as they are on disk now (another writer may have
        changed them since this one opened it)."""
        import zarr

        return zarr.open_group(self.path, mode="r+")

    def done(self) -> np.ndarray:
        return np.asarray(self.group["done"][...], dtype=bool)

    def write_results(self, a: int, m: int, cells, values: dict) -> None:
        """values[name]: [len(cells), C, Z] for each metric; cells [(r, l), ...] of one task."""
        runs = []  # runs of cells with the same r and consecutive l: one zarr call each
        for k, (r, l) in enumerate(cells):
            if runs and runs[-1][0] == r and runs[-1][2] == l and runs[-1][4] == k:
                runs[-1][2] = l + 1
                runs[-1][4] = k + 1
            else:
                runs.append([r, l, l + 1, k, k + 1])
        for name, arr in self._arrays.items():
            v = np.asarray(values[name], dtype=np.float64)
            for r, l0, l1, k0, k1 in runs:
                arr[a, m, r, l0:l1] = v[k0:k1]

    def mark_done(self, a: int, m: int, cells, seconds, finished_at: float, *,
                  provenance: dict | None = None, task: int | None = None) -> None:
        """Mark cells done (after their results are written), with their share of wall time,
        and add task ``task`` to the ``provenance`` record of what computed it (attribute
        ``provenance``: one entry per distinct machine and versions, with its task indices)."""
        rs = np.array([c[0] for c in cells])
        ls = np.array([c[1] for c in cells])
        with self.lock, signals.protected():
            # timings first: a cell is done only once everything about it is in the store
            for name, value in (("task_seconds", seconds), ("finished_at", finished_at),
                                ("done", True)):
                arr = self.group[name]
                blk = np.asarray(arr[a, m])
                blk[rs, ls] = value
                arr[a, m] = blk
            if provenance is not None:
                self._add_provenance(provenance, task)

    def _add_provenance(self, provenance: dict, task) -> None:
        g = self._fresh()
        records = [dict(r) for r in g.attrs.get("provenance", [])]
        for r in records:
            if {k: v for k, v in r.items() if k != "tasks"} == provenance:
                r["tasks"] = list(r.get("tasks", [])) + [task]
                break
        else:
            records.append({**provenance, "tasks": [task]})
        g.attrs["provenance"] = records

    def update_attrs(self, **kw) -> None:
        with self.lock, signals.protected():
            self._fresh().attrs.update(kw)

    def add_session(self, info: dict) -> None:
        """Append this writer's session record (``info`` has a unique "id")."""
        with self.lock, signals.protected():
            g = self._fresh()
            g.attrs["sessions"] = list(g.attrs.get("sessions", [])) + [info]

    def update_session(self, session_id: str, **kw) -> None:
        with self.lock, signals.protected():
            g = self._fresh()
            sessions = list(g.attrs.get("sessions", []))
            for k, s in enumerate(sessions):
                if s.get("id") == session_id:
                    sessions[k] = {**s, **kw}
            g.attrs["sessions"] = sessions


# ---------------------------------------------------------------- readers

def check_store(path) -> dict:
    """The attributes of the tiring store at ``path``; ConfigError when it is not one."""
    path = os.fspath(path)
    kind = path_kind(path)
    if kind == "missing":
        raise ConfigError(f"store: {path!r} does not exist")
    if kind not in ("sweep", "tiring-other"):
        raise ConfigError(f"store: {path!r} is not a tiring store")
    return read_attrs(path)


def open_results(path):
    """Open a sweep store as an ``xarray.Dataset`` (lazy; see docs/STORE_LAYOUT.md).

    Dimensions algorithm, n_agents, radius, sensing, caut_index, seed; the 2-D coordinate
    ``cautiousness`` [algorithm, caut_index]; every metric NaN where not yet computed; ``done``
    [algorithm, n_agents, radius, sensing] marks finished cells. Reading a damaged chunk (at open
    for a coordinate, on load for a variable) raises ``DamagedStoreError`` naming the array and
    the cell.
    """
    import warnings

    import xarray as xr
    import zarr

    from . import integrity

    check_store(path)
    group = zarr.open_group(os.fspath(path), mode="r")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", category=RuntimeWarning)
        try:
            ds = xr.open_zarr(os.fspath(path), chunks=None)
        except Exception as e:  # noqa: BLE001 - which array is unreadable? (opening reads the
            # coordinates and the first and last finished_at, to decode its times)
            for name in integrity.COORDINATE_NAMES + integrity.CELL_ARRAY_NAMES:
                if name in group and not integrity._reads(group[name]):
                    integrity.raise_damaged(path, group, name, e)
            raise
    for name in ds.data_vars:
        _guard(ds[name].variable, lambda e, name=name: integrity.raise_damaged(path, group, name, e))
    if "algorithm" in ds.coords:
        names = [str(a) for a in ds["algorithm"].values]
        ds = ds.assign_coords(algorithm=np.array(names, dtype=f"<U{max(map(len, names))}"))
        ds["algorithm"].attrs["long_name"] = "collision-avoidance method F"
    return ds


def _guard(variable, on_error) -> None:
    """Make reading ``variable``'s zarr array call ``on_error(exception)`` when it fails: the
    innermost backend array of xarray's lazy wrappers is wrapped in one that catches."""
    from xarray.backends import BackendArray
    from xarray.backends.zarr import ZarrArrayWrapper

    class Guarded(BackendArray):
        def __init__(self, inner):
            self.inner, self.shape, self.dtype = inner, inner.shape, inner.dtype

        def __getitem__(self, key):
            try:
                return self.inner[key]
            except ConfigError:
                raise
            except Exception as e:  # noqa: BLE001 - a checksum or decoding failure
                on_error(e)
                raise

    holder = variable._data
    for _ in range(16):  # MemoryCachedArray -> CopyOnWriteArray -> (decoders) -> Lazily... -> Zarr
        inner = getattr(holder, "array", None)
        if inner is None:
            return
        if isinstance(inner, ZarrArrayWrapper):
            holder.array = Guarded(inner)
            return
        holder = inner
