"""The package's own module graph, read from the source (never by importing it).

Modules are named by their path inside ``sigqd_utils`` ("methods.qd"); a layer is
the first part of that name ("methods"). ``imports`` finds every import of a
sigqd_utils module in a file, those inside functions too; the pipeline's stamps
(``closure``) and the layering test (tests/test_layers.py) both read it.
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = "sigqd_utils"
SOURCE = Path(__file__).resolve().parents[1]  # the package folder

# bottom to top: a module imports only from its own layer or the layers below it
LAYERS = ("plumbing", "engine", "envs", "core", "methods", "evaluation", "analysis",
          "presentation", "workflow")


def name_of(path: Path, source: Path = SOURCE) -> str:
    """sigqd_utils/methods/qd.py -> "methods.qd"; a package's __init__.py -> "methods"."""
    parts = Path(path).relative_to(source).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def path_of(name: str, source: Path = SOURCE) -> Path | None:
    """The file of module ``name`` ("methods.qd"; "" is the package), or None."""
    base = source.joinpath(*name.split(".")) if name else source
    for f in (base.with_suffix(".py"), base / "__init__.py"):
        if f.is_file():
            return f
    return None


def layer_of(name: str) -> str:
    """The layer of a module ("methods.qd" -> "methods"; top-level modules -> "")."""
    first = name.split(".")[0]
    return first if first in LAYERS else ""


def modules(source: Path = SOURCE) -> list[str]:
    """Every module of the package, by name."""
    return sorted(name_of(f, source) for f in source.rglob("*.py")
                  if "__pycache__" not in f.parts)


def _resolve(dotted: str, source: Path) -> str | None:
    """The longest prefix of ``dotted`` (within the package) that is a module."""
    parts = dotted.split(".")[1:]
    for n in range(len(parts), -1, -1):
        if path_of(".".join(parts[:n]), source) is not None:
            return ".".join(parts[:n])
    return None


def imports_of(tree: ast.AST, module: str | None, source: Path = SOURCE,
               is_package: bool = False) -> set[str]:
    """Names of the package's modules that ``tree`` imports (all of them: module level,
    inside functions, relative or absolute). ``module``: the importing module's name."""
    here = (module or "").split(".") if module else []
    package = here if is_package else here[:-1]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            dotted = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = [PACKAGE, *package[:len(package) - node.level + 1]]
                root = ".".join(base + ([node.module] if node.module else []))
            else:
                root = node.module or ""
            dotted = [f"{root}.{a.name}" for a in node.names]  # each resolves to a module
        else:
            continue
        for d in dotted:
            if d == PACKAGE or d.startswith(f"{PACKAGE}."):
                name = _resolve(d, source)
                if name is not None and name != module:
                    found.add(name)
    return found


def imports(name: str, source: Path = SOURCE) -> set[str]:
    """The package's modules that module ``name`` imports."""
    path = path_of(name, source)
    return imports_of(ast.parse(path.read_text()), name, source,
                      is_package=path.name == "__init__.py")


def graph(source: Path = SOURCE) -> dict[str, set[str]]:
    """{module: the modules it imports} over the whole package."""
    return {m: imports(m, source) for m in modules(source)}


def closure(names, source: Path = SOURCE, skip_layers=()) -> list[Path]:
    """The files of modules ``names`` and of every module they import, transitively,
    leaving out the modules of ``skip_layers`` (and not following their imports)."""
    todo, seen = set(names), set()
    while todo:
        name = todo.pop()
        if name in seen or path_of(name, source) is None or layer_of(name) in skip_layers:
            continue
        seen.add(name)
        todo |= imports(name, source)
    return sorted(path_of(n, source) for n in seen)


def cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle of ``graph`` as [a, b, ..., a], or None."""
    state, stack = {}, []

    def visit(node):
        state[node] = "open"
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == "open":
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        stack.pop()
        state[node] = "done"
        return None

    for node in sorted(graph):
        if node not in state:
            found = visit(node)
            if found:
                return found
    return None
