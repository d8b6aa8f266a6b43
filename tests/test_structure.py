"""The package's structure rules, checked over every module of tiring/ (cheap: source text only).

- no import cycle between modules of tiring/ (imports inside functions count too; importing
  ``__version__`` from the package is the one import of ``tiring/__init__.py`` allowed back);
- no function longer than MAX_FUNCTION_LINES lines (its ``def`` line to its last line), none with
  more than MAX_POSITIONAL positional parameters;
- no ticket numbers ("issue 4", "#4") in code or comments: comments say what a thing is;
- the README's "Layout" section names every module, and only modules that exist.
"""
import ast
import pathlib
import re

import tiring

ROOT = pathlib.Path(tiring.__file__).parent
MAX_FUNCTION_LINES = 80
TICKET = re.compile(r"\bissues?\s*#?\d+|(?<![\w&#])#\d+\b", re.IGNORECASE)


def modules() -> dict[str, pathlib.Path]:
    """Dotted module name -> file, for every .py under tiring/."""
    out = {}
    for path in sorted(ROOT.rglob("*.py")):
        parts = ["tiring", *path.relative_to(ROOT).with_suffix("").parts]
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def imports(name: str, source: str, is_package: bool, known) -> set[str]:
    """The modules in ``known`` that module ``name`` (its source text) imports; ``from x import
    y`` counts as x.y when that is a module, else as x."""
    out = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module
            if node.level:
                parts = name.split(".")
                parts = parts[: len(parts) - node.level + (1 if is_package else 0)]
                base = ".".join(parts + ([node.module] if node.module else []))
            for alias in node.names:
                if alias.name == "__version__" and base == "tiring":
                    continue
                sub = f"{base}.{alias.name}"
                out.add(sub if sub in known else base)
    return {m for m in out if m in known and m != name}


def import_graph() -> dict[str, set[str]]:
    mods = modules()
    return {name: imports(name, path.read_text(), path.name == "__init__.py", mods)
            for name, path in mods.items()}


def cycles(graph) -> list[list[str]]:
    """Import cycles found by a depth-first walk (each as a path that returns to its start)."""
    state, found = {}, []  # state: 1 on the current path, 2 done

    def visit(name, path):
        state[name] = 1
        for dep in sorted(graph[name]):
            if state.get(dep) == 1:
                found.append(path[path.index(dep):] + [dep])
            elif dep not in state:
                visit(dep, path + [dep])
        state[name] = 2

    for name in sorted(graph):
        if name not in state:
            visit(name, [name])
    return found


def test_no_import_cycle():
    graph = import_graph()
    assert graph["tiring.kernels.step"] and graph["tiring.engine"]  # the parse found imports
    found = cycles(graph)
    assert not found, "import cycles: " + "; ".join(" -> ".join(c) for c in found)


def test_no_long_function():
    long = []
    for name, path in modules().items():
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                lines = node.end_lineno - node.lineno + 1
                if lines > MAX_FUNCTION_LINES:
                    long.append(f"{name}.{node.name} ({lines} lines)")
    assert not long, f"functions longer than {MAX_FUNCTION_LINES} lines: " + ", ".join(long)


def test_no_ticket_numbers():
    found = []
    for name, path in modules().items():
        for number, line in enumerate(path.read_text().splitlines(), 1):
            if TICKET.search(line):
                found.append(f"{path.relative_to(ROOT.parent)}:{number}: {line.strip()}")
    assert not found, "ticket numbers in tiring/:\n" + "\n".join(found)


def test_readme_layout_names_every_module():
    text = (ROOT.parent / "README.md").read_text()
    section = text[text.index("## Layout"):]
    section = section[: section.find("\n## ", 1)] if "\n## " in section[1:] else section
    named = re.findall(r"`(tiring/[\w/]+\.py)`", section)
    missing_files = [n for n in named if not (ROOT.parent / n).exists()]
    assert not missing_files, f"README Layout names files that do not exist: {missing_files}"
    unnamed = []
    for path in sorted(ROOT.rglob("*.py")):
        rel = path.relative_to(ROOT.parent)
        if path.name == "__init__.py":  # a package: named as a folder
            words = [f"{rel.parent}/", f"{path.parent.name}/"] if path.parent != ROOT else [str(rel)]
        elif path.parent.name == "avoid":  # a method: named by its registry name
            words = [path.stem]
        else:
            words = [str(rel), path.name]
        if not any(f"`{w}`" in section for w in words):
            unnamed.append(str(rel))
    assert not unnamed, f"README Layout does not name: {unnamed}"


def test_the_checks_catch_what_they_should():
    assert TICKET.search("# ORCA (issue 4)") and TICKET.search("see #12 for")
    assert TICKET.search("once every Issue 3 lands")
    assert not TICKET.search('AGENT = "#1f77b4"') and not TICKET.search("SPEC 2.5, section 4")
    known = {"tiring", "tiring.a", "tiring.kernels", "tiring.kernels.b"}
    src = "from .. import a\nfrom . import b\nfrom tiring import __version__\nimport tiring.a\n"
    assert imports("tiring.kernels.b", src, False, known) == {"tiring.a"}
    assert imports("tiring.kernels", "from . import b\nfrom .. import c\n", True, known) == \
        {"tiring.kernels.b", "tiring"}
    assert cycles({"x": {"y"}, "y": {"z"}, "z": {"x"}, "w": {"x"}}) == [["x", "y", "z", "x"]]
    assert cycles({"x": {"y"}, "y": set()}) == []
    formulas = {what: pattern for what, (pattern, _) in FORMULAS.items()}
    assert formulas["the delay buffer's rounding to 64 slots"].search("H = ((D + 1 + 63) // 64) * 64")
    assert formulas["numpy fatness 1 - r_min^2 / r_max^2"].search("phi = 1.0 - rmin ** 2 / rmax ** 2")
    assert formulas["opening a zarr store with xarray"].search("xr.open_zarr(path, chunks=None)")
    assert formulas["the spatial hash's first list capacity"].search("return n if a else min(n, 32)")
    assert not formulas["the delay buffer's rounding to 64 slots"].search("-(-(d + 1) // ROUND) * ROUND")


# ---------------------------------------------------------------- one rule, one place

ONE_DEFINITION = {  # a rule's function -> the one module of tiring/ that defines it
    "history_slots": "tiring.memory", "neighbour_mode": "tiring.memory",
    "neighbour_list_start": "tiring.memory", "neighbour_list_bytes": "tiring.memory",
    "state_bytes": "tiring.memory", "swarm_bytes": "tiring.memory", "memory_limit": "tiring.memory",
    "check_batch": "tiring.memory", "fits": "tiring.memory",
    "ring_metrics": "tiring.reference",  # SPEC 3's fatness and tangentness in numpy
    "open_results": "tiring.store",  # the one store opener (it names damaged chunks)
    "open_store": "tiring.storeview",  # figures' and analysis's way in (through open_results)
    "cell_state": "tiring.storeview", "lam_sweep": "tiring.storeview",
    "best_over_cautiousness": "tiring.storeview", "method_info": "tiring.storeview",
    "status_text": "tiring.status",
    # the validation passes: run_batch's, simulate's (and tiring run's), the seeds' rule
    "check_run": "tiring.engine", "check_simulation": "tiring.engine",
    "check_seeds": "tiring.engine", "validate_batch": "tiring.engine",
    "params_options": "tiring.cli",
}
# a rule's formula written out again (source text), outside the module that owns it
FORMULAS = {
    "the delay buffer's rounding to 64 slots": (re.compile(r"\+\s*63\)\s*//\s*64|//\s*64\)\s*\*\s*64"),
                                                {"tiring.memory"}),
    "numpy fatness 1 - r_min^2 / r_max^2": (re.compile(r"r_?min\s*\*\*\s*2\s*/"), {"tiring.reference"}),
    "opening a zarr store with xarray": (re.compile(r"open_zarr\("), {"tiring.store"}),
    "the spatial hash's first list capacity": (re.compile(r"min\(\s*n\s*,\s*32\s*\)"), set()),
}


def definitions() -> dict[str, set[str]]:
    """Function name -> the modules of tiring/ that define a function of that name (any depth)."""
    out = {}
    for name, path in modules().items():
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                out.setdefault(node.name, set()).add(name)
    return out


def test_each_rule_is_defined_once():
    defs = definitions()
    wrong = {rule: sorted(defs.get(rule, set())) for rule, home in ONE_DEFINITION.items()
             if defs.get(rule, set()) != {home}}
    assert not wrong, f"rules defined elsewhere or more than once (want {ONE_DEFINITION}): {wrong}"


def test_no_rule_formula_written_twice():
    found = []
    for what, (pattern, homes) in FORMULAS.items():
        for name, path in modules().items():
            if name not in homes and pattern.search(path.read_text()):
                found.append(f"{what}: {name}")
    assert not found, "a rule's formula outside its module: " + "; ".join(found)


def test_cli_options_come_from_params():
    """``tiring run`` and ``tiring animate`` declare no Params field as an option of their own
    (with its own default): they take every one from ``with_params_options``."""
    from tiring.params import Params

    fields = set(Params.field_names())
    tree = ast.parse((ROOT / "cli.py").read_text())
    own = [f"{node.name}({a.arg})" for node in ast.walk(tree)
           if isinstance(node, ast.FunctionDef) and node.name in ("run", "animate")
           for a in node.args.args + node.args.kwonlyargs if a.arg in fields]
    assert {"run", "animate"} <= {node.name for node in ast.walk(tree) if isinstance(node, ast.FunctionDef)}
    assert not own, f"Params fields declared again in cli.py: {own}"


# ---------------------------------------------------------------- the package holds the product

def _imported_by_scripts(known) -> set[str]:
    """Modules of tiring/ imported by the project's scripts outside the package and its tests
    (results/*.py, benchmarks/*.py)."""
    out = set()
    for folder in ("results", "benchmarks"):
        for path in sorted((ROOT.parent / folder).glob("*.py")):
            out |= imports(f"{folder}.{path.stem}", path.read_text(), False, known)
    return out


def product_modules() -> set[str]:
    """Modules reached from the product's front doors: the package (the Python API), the command
    line, the stages and kernels the registry names, and the project's scripts."""
    from tiring import registry

    graph = import_graph()
    start = {"tiring", "tiring.cli"} | _imported_by_scripts(set(graph))
    for m in registry.METHODS.values():
        start |= {f"tiring.kernels.avoid.{m.name}", m.stage.split(":")[0]}
    seen, stack = set(), sorted(start & set(graph))
    while stack:
        name = stack.pop()
        if name not in seen:
            seen.add(name)
            stack.extend(graph[name])
            parent = name.rpartition(".")[0]  # importing a submodule imports its package
            if parent in graph:
                stack.append(parent)
    return seen


def test_no_module_only_for_tests():
    unused = sorted(set(modules()) - product_modules())
    assert not unused, f"modules of tiring/ that nothing but the tests imports: {unused}"


MAX_POSITIONAL = 6


def positional_counts() -> dict[str, int]:
    """Qualified function name -> its positional parameters (self and cls not counted), for every
    function of tiring/ over MAX_POSITIONAL."""
    out = {}
    for name, path in modules().items():
        tree = ast.parse(path.read_text(), str(path))

        def visit(node, prefix):
            for child in ast.iter_child_nodes(node):
                if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    args = [a.arg for a in child.args.posonlyargs + child.args.args]
                    if args and args[0] in ("self", "cls"):
                        args = args[1:]
                    if len(args) > MAX_POSITIONAL:
                        out[f"{prefix}.{child.name}"] = len(args)
                    visit(child, f"{prefix}.{child.name}")
                elif isinstance(child, ast.ClassDef):
                    visit(child, f"{prefix}.{child.name}")

        visit(tree, name)
    return out


def test_no_long_positional_parameter_list():
    """No function of tiring/ (Taichi functions included) takes more than MAX_POSITIONAL
    positional parameters: group them into the small objects they are, or make them keywords."""
    over = positional_counts()
    assert not over, f"functions with more than {MAX_POSITIONAL} positional parameters: {over}"
