"""The house's floors (issue 24): the import graph of ``rover_pin``, read from the source with ast (every import,
at module level or inside a function), has no cycle; the service does not import the command line; argparse is
imported only under ``cli``."""

from __future__ import annotations

import ast
from pathlib import Path

import rover_pin

PACKAGE = Path(rover_pin.__file__).resolve().parent


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path) -> set[str]:
    """The modules (absolute names) ``path`` imports."""
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - node.level + 1]
                stem = ".".join(base + ([node.module] if node.module else []))
            else:
                stem = node.module or ""
            out.add(stem)
            out |= {f"{stem}.{alias.name}" for alias in node.names}  # "from . import x" names a module
    return out


def graph() -> dict[str, set[str]]:
    """{module: the rover_pin modules it imports} (a package stands for its __init__)."""
    paths = sorted(PACKAGE.rglob("*.py"))
    modules = {_module_name(p): p for p in paths}
    out = {}
    for module, path in modules.items():
        out[module] = {m for m in _imports(path) if m in modules and m != module}
    return out


def _cycle(edges: dict[str, set[str]]) -> list[str] | None:
    colour, stack = {}, []

    def visit(node):
        colour[node] = "grey"
        stack.append(node)
        for nxt in sorted(edges.get(node, ())):
            if colour.get(nxt) == "grey":
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in colour:
                found = visit(nxt)
                if found:
                    return found
        colour[node] = "black"
        stack.pop()
        return None

    for node in sorted(edges):
        if node not in colour:
            found = visit(node)
            if found:
                return found
    return None


def _without_package_inits(edges):
    """A module importing its own package's __init__ (``from . import __version__``) is not a cycle of floors."""
    return {m: {n for n in targets if not m.startswith(n + ".")} for m, targets in edges.items()}


def test_the_cycle_finder_finds_one():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None


def test_no_import_cycle():
    cycle = _cycle(_without_package_inits(graph()))
    assert cycle is None, " -> ".join(cycle)


def test_the_service_does_not_import_the_command_line():
    bad = {m: sorted(t for t in targets if t.startswith("rover_pin.cli")) for m, targets in graph().items()
           if m.startswith("rover_pin.service")}
    assert not any(bad.values()), bad


def test_argparse_lives_only_under_cli():
    users = [_module_name(p) for p in sorted(PACKAGE.rglob("*.py")) if "argparse" in _imports(p)]
    assert users and all(m.startswith("rover_pin.cli") for m in users), users


def _private_imports(path: Path) -> list[tuple[str, str]]:
    """(module, name) of every private name (one leading underscore) ``path`` imports from a rover_pin module."""
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                stem = ".".join(base[:len(base) - node.level + 1] + ([node.module] if node.module else []))
            else:
                stem = node.module or ""
            if stem.startswith("rover_pin"):
                out += [(stem, a.name) for a in node.names if a.name.startswith("_") and not a.name.startswith("__")]
    return out


def test_no_private_name_crosses_a_package():
    """A helper shared beyond its own package is public (issue 24: _figure, _save, _drive_knots and _make_run were
    imported across the layers). Within a package (the command line's _common, the kernels of terramechanics)
    private helpers stay private."""
    crossing = []
    for path in sorted(PACKAGE.rglob("*.py")):
        here = _module_name(path)
        home = here if path.name == "__init__.py" else here.rsplit(".", 1)[0]
        for module, name in _private_imports(path):
            if module.rsplit(".", 1)[0] != home and module != home:
                crossing.append(f"{here} imports {module}.{name}")
    assert not crossing, crossing
