"""The package's structure rules, checked over every module of tiring/ (cheap: source text only).

- no import cycle between modules of tiring/ (imports inside functions count too; importing
  ``__version__`` from the package is the one import of ``tiring/__init__.py`` allowed back);
- no function longer than MAX_FUNCTION_LINES lines (its ``def`` line to its last line);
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
