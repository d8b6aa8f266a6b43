"""Plug-ins: methods and rules from outside the package (docs/METHODS.md), and their origins.

Three ways in, all ending in ``tiring.registry.register_method`` / ``register_rule``:
  - an installed package's entry point in group ``tiring.methods`` (``load_entry_point``): the
    entry point names a ``Method``, a ``Rule``, a list of them, or a module with ``PLUGINS``;
  - a Python file (``load_file``): it defines ``PLUGINS = [Method(...), Rule(...), ...]``; a
    grid file names such files in its ``[methods]`` table, a single run on the command line;
  - ``tiring.register_method`` / ``tiring.register_rule`` from Python (in-process runs only).
Each plug-in carries its origin: "package DIST VERSION" or "file NAME sha256 HEX" (the file's
name and the sha256 of its bytes), or "python MODULE" for one registered from Python. Stores
record the origins (``store_record``) and a resume whose plug-in code changed is refused
(``check_recorded``). Dask workers get ``payload`` and call ``ensure`` before a task: files
travel as their source with its hash, packages are imported there and must have the same version.

``check_source`` finds writes to the agents' state in a plug-in's source; ``tiring.engine.
check_plugins`` compiles and probes a plug-in before any run (Taichi's message cut down to the
plug-in's file and line by ``taichi_message``).
"""
from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
import traceback

from . import registry
from .errors import ConfigError

_loaded_files: dict[str, tuple] = {}  # sha256 -> (module name, the bytes): executed once


def load_entry_point(name: str) -> list:
    """Register the installed entry point ``name`` (``tiring.registry.load_entry_point``)."""
    return registry.load_entry_point(name)


def load_entry_points() -> list:
    """Register every installed plug-in (for listings: ``tiring`` commands' help, plots)."""
    out = []
    for name in registry.entry_points():
        if name not in registry.METHODS and name not in registry.RULES:
            out.extend(registry.load_entry_point(name))
    return out


# ---------------------------------------------------------------- files

def _one_line(e) -> str:
    return " ".join(str(e).split()) or type(e).__name__


def file_origin(name: str, data: bytes) -> str:
    return f"file {name} sha256 {hashlib.sha256(data).hexdigest()}"


def load_file(path, *, display_name: str | None = None) -> list:
    """Execute the plug-in file ``path`` and register its ``PLUGINS``; returns them. The origin
    names the file (``display_name``, default its base name) and the sha256 of its bytes; loading
    the same bytes again is a no-op, a changed file replaces the plug-ins it declared before."""
    path = os.fspath(path)
    where = f"plug-in file {path!r}"
    try:
        with open(path, "rb") as f:
            data = f.read()
    except FileNotFoundError:
        raise ConfigError(f"{where}: not found") from None
    except IsADirectoryError:
        raise ConfigError(f"{where}: is a folder, not a Python file") from None
    except OSError as e:
        raise ConfigError(f"{where}: cannot read it: {e.strerror}") from None
    name = display_name or os.path.basename(path)
    origin = file_origin(name, data)
    digest = hashlib.sha256(data).hexdigest()
    if digest not in _loaded_files:
        module_name = f"tiring_plugin_{digest[:16]}"
        module = _exec_file(path, module_name, where)
        _loaded_files[digest] = (module_name, data)
    else:
        module = sys.modules[_loaded_files[digest][0]]
    decls = registry.declarations(module, where)
    return registry.register_declarations(decls, origin, replace_prefix=f"file {name} sha256 ")


def _exec_file(path: str, module_name: str, where: str):
    spec = importlib.util.spec_from_file_location(module_name, path)
    if spec is None or spec.loader is None:
        raise ConfigError(f"{where}: not a Python file")
    module = importlib.util.module_from_spec(spec)
    sys.modules[module_name] = module  # Taichi reads a ti.func's source through its module
    try:
        spec.loader.exec_module(module)
    except Exception as e:  # noqa: BLE001 - the plug-in's own error, reported in one line
        del sys.modules[module_name]
        line = _line_in(e, path)
        raise ConfigError(f"{where}{line}: {type(e).__name__}: {_one_line(e)}") from None
    return module


def _line_in(e: BaseException, path: str) -> str:
    """', line L' of the deepest frame of ``e``'s traceback in ``path`` (or of a SyntaxError)."""
    if isinstance(e, SyntaxError) and e.lineno:
        return f", line {e.lineno}"
    found = ""
    for fr in traceback.extract_tb(e.__traceback__):
        if os.path.abspath(fr.filename) == os.path.abspath(path):
            found = f", line {fr.lineno}"
    return found


def load_files(paths, base_dir: str | None = None) -> list:
    """``load_file`` for each path (relative paths from ``base_dir``, default the current
    folder); returns every plug-in they registered."""
    out = []
    for p in paths:
        p = os.fspath(p)
        full = p if os.path.isabs(p) or base_dir is None else os.path.join(base_dir, p)
        out.extend(load_file(full))
    return out


# ---------------------------------------------------------------- origins in stores

def origin_of(name: str) -> str:
    obj = registry.METHODS.get(name) or registry.RULES.get(name)
    return obj.origin if obj is not None else "unknown"


def used_plugins(algorithms, rules) -> list:
    """The plug-in (non built-in) methods and rules among those named, registered already."""
    out = []
    for a in algorithms:
        if a not in registry.BUILTIN:
            out.append(registry.get(a))
    for r in rules:
        if r not in registry.BUILTIN:
            out.append(registry.get_rule(r))
    return out


def store_record(algorithms, rules) -> dict:
    """{name: what a store records about the plug-in}: its kind, origin and, for methods, the
    contract fields figures need (label, c_r range, scale, meaning, counters)."""
    out = {}
    for obj in used_plugins(algorithms, rules):
        if isinstance(obj, registry.Method):
            out[obj.name] = {
                "kind": "method", "origin": obj.origin, "label": obj.display,
                "caut_short": obj.caut_short, "caut_meaning": obj.caut_meaning,
                "caut_scale": obj.caut_scale, "caut_min": obj.caut_min, "caut_max": obj.caut_max,
                "counters": {c.name: c.meaning for c in obj.counters}}
        else:
            out[obj.name] = {"kind": "rule", "origin": obj.origin, "label": obj.display,
                             "metrics": {w.name: [w.units, w.meaning] for w in obj.metrics}}
    return out


def check_recorded(recorded: dict, algorithms, rules, path: str = "") -> None:
    """ConfigError when a plug-in the store was computed with has another origin now (its code
    changed), naming the plug-in and both origins."""
    now = store_record(algorithms, rules)
    where = f"out: {path!r}: " if path else ""
    for name, info in (recorded or {}).items():
        have = now.get(name, {}).get("origin", "not loaded")
        if info.get("origin") != have:
            raise ConfigError(
                f"{where}{info.get('kind', 'method')} {name!r} changed since the store was "
                f"computed (store: {info.get('origin')}; now: {have}); use --overwrite or "
                f"another --out")
    for name in now:
        if name not in (recorded or {}):
            raise ConfigError(f"{where}plug-in {name!r} is not recorded in the store (made "
                              f"without it); use --overwrite or another --out")


# ---------------------------------------------------------------- Dask workers

def payload(algorithms, rules) -> list:
    """What a worker needs to load the plug-ins among ``algorithms`` and ``rules``: plain data."""
    out = []
    for obj in used_plugins(algorithms, rules):
        origin = obj.origin
        if origin.startswith("package "):
            out.append({"name": obj.name, "kind": "package", "origin": origin})
        elif origin.startswith("file "):
            digest = origin.rsplit(" ", 1)[1]
            data = _loaded_files[digest][1]  # the bytes that were executed (the file may change)
            out.append({"name": obj.name, "kind": "file", "origin": origin,
                        "file_name": origin.split(" ")[1], "source": data.decode("utf-8"),
                        "sha256": digest})
        else:
            out.append({"name": obj.name, "kind": "python", "origin": origin})
    return out


def check_shippable(algorithms, rules) -> None:
    """ConfigError when a plug-in among those named cannot be loaded by a Dask worker (one
    registered from Python): checked before a sweep on Dask creates its store."""
    for obj in used_plugins(algorithms, rules):
        if not obj.origin.startswith(("package ", "file ")):
            raise ConfigError(f"{obj.name}: registered from Python ({obj.origin}); Dask workers "
                              f"cannot load it: put it in a plug-in file (a grid's [methods]) "
                              f"or an installed package")


def ensure(specs) -> None:
    """On a worker: load every plug-in of ``payload``; ConfigError when one has another origin
    here (another version of the package installed, a file whose source does not match its
    hash)."""
    import tempfile

    for spec in specs or ():
        name, origin = spec["name"], spec["origin"]
        if origin_of(name) == origin:
            continue
        if spec["kind"] == "python":
            raise ConfigError(f"plug-in {name!r}: registered from Python in the driver "
                              f"({origin}); this process cannot load it")
        if spec["kind"] == "package":
            load_entry_point(name)
        else:
            data = spec["source"].encode("utf-8")
            if hashlib.sha256(data).hexdigest() != spec["sha256"]:
                raise ConfigError(f"plug-in {name!r}: the shipped source does not match its sha256")
            folder = os.path.join(tempfile.gettempdir(), "tiring-plugins", spec["sha256"][:16])
            os.makedirs(folder, exist_ok=True)
            path = os.path.join(folder, spec["file_name"])
            if not os.path.exists(path):
                tmp = f"{path}.{os.getpid()}.tmp"
                with open(tmp, "wb") as f:
                    f.write(data)
                os.replace(tmp, path)
            load_file(path, display_name=spec["file_name"])
        if origin_of(name) != origin:
            raise ConfigError(f"plug-in {name!r}: this worker has {origin_of(name)}, the driver "
                              f"{origin}")


# ---------------------------------------------------------------- checks before a run

# the agents' state and the engine's per-step inputs: an avoid (or a rule's sample) must not
# write them; a rule's desired writes ustar and nothing else of these
STATE_FIELDS = ("pos", "vel", "u", "ustar", "hist", "nbr", "nbr_count", "nbr_need", "respawned",
                "step", "collisions", "collisions_window", "n_samples", "failed_step", "sum_phi",
                "sum_tau", "sum_radius", "sum_speed", "min_d2", "rec_pos", "rec_vel")


def source_of(func):
    """(file, first line, ast of the function) of a (ti.)func, or None without source."""
    import ast
    import inspect
    import textwrap

    raw = inspect.unwrap(func)
    try:
        lines, first = inspect.getsourcelines(raw)
        path = inspect.getsourcefile(raw)
    except (OSError, TypeError):
        return None
    tree = ast.parse(textwrap.dedent("".join(lines)))
    return path, first, tree


def _writes(tree, allowed=()) -> list:
    """(``<first argument>.<field>``, line) of every write to ``<first argument>.<field>[...]`` in
    the function's source
    (assignments, augmented assignments, ti.atomic_* calls) whose field is in STATE_FIELDS and
    not in ``allowed``."""
    import ast

    fn = next((n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)), None)
    if fn is None or not fn.args.args:
        return []
    first = fn.args.args[0].arg

    def field_of(node):
        while isinstance(node, ast.Subscript):
            node = node.value
        if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                and node.value.id == first and node.attr in STATE_FIELDS and node.attr not in allowed):
            return f"{first}.{node.attr}"
        return None

    found = []
    for node in ast.walk(fn):
        targets = []
        if isinstance(node, ast.Assign):
            targets = node.targets
        elif isinstance(node, (ast.AugAssign, ast.AnnAssign)):
            targets = [node.target]
        elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
              and node.func.attr.startswith("atomic_") and node.args):
            targets = [node.args[0]]
        for t in targets:
            for sub in ast.walk(t) if isinstance(t, ast.Tuple) else [t]:
                name = field_of(sub)
                if name:
                    found.append((name, node.lineno))
    return found


def check_source(obj) -> None:
    """ConfigError when a plug-in's ``avoid`` (or a rule's ``desired`` or ``sample``) writes the
    agents' state in its own source: file and line named."""
    if isinstance(obj, registry.Method):
        if obj.listed_inputs is not None:  # it writes state.u itself: no check covers it
            raise ConfigError(f"method {obj.name!r}: listed_inputs is for the built-in methods; "
                              f"a plug-in gives avoid only")
        funcs = [("avoid", obj.avoid_func(), ())]
    else:
        funcs = [("desired", obj.desired_func(), ("ustar",)), ("sample", obj.sample_func(), ())]
    for role, func, allowed in funcs:
        if func is None:
            continue
        found = source_of(func)
        if found is None:
            continue
        path, first, tree = found
        bad = _writes(tree, allowed)
        if bad:
            name, line = bad[0]
            kind = "method" if isinstance(obj, registry.Method) else "rule"
            raise ConfigError(f"{kind} {obj.name!r}: {role} writes the agents' state, {name} "
                              f"({path}, line {first + line - 1}); it may write only its own "
                              f"scratch fields and counters (docs/METHODS.md)")


def taichi_message(e: BaseException, path: str | None) -> str:
    """Taichi's compile error cut down to the plug-in file's frame and the error itself."""
    import re

    text = str(e)
    where = ""
    if path:
        for m in re.finditer(r'File "([^"]+)", line (\d+), in (\w+)', text):
            if os.path.abspath(m.group(1)) == os.path.abspath(path):
                where = f"{os.path.basename(path)}, line {m.group(2)}, in {m.group(3)}: "
    last = [ln.strip() for ln in text.strip().splitlines() if ln.strip()]
    return where + (last[-1] if last else type(e).__name__)
