"""The core never imports a plugin and never names a built-in one: built-ins are plugins like
any other, reached through the registry only."""

from __future__ import annotations

import ast
from importlib import metadata
from pathlib import Path

import pytest

from gesturebench.plugins import KINDS, PluginHost

ROOT = Path(__file__).resolve().parents[1]
CORE = sorted((ROOT / "gesturebench").rglob("*.py"))


#: Words that are both a built-in's name and the core's own vocabulary: the plugin kinds,
#: the result flag ``synthetic``, the ``mstcn`` export format of ``gesturebench extract`` and
#: the pytorchvideo library, whose import the test kit's laziness check watches for.
CORE_WORDS = set(KINDS) | {"synthetic", "mstcn", "pytorchvideo"}


def _builtin_names() -> set[str]:
    plugins = {ep.name for ep in metadata.distribution("gesturebench").entry_points
               if ep.group == "gesturebench"}
    host = PluginHost()
    names = set(plugins)
    for kind in KINDS:
        names |= {e.name for e in host.registry(kind) if e.plugin in plugins}
    return names - CORE_WORDS


def _literals(tree: ast.AST) -> list[tuple[int, str]]:
    """String constants that are not docstrings."""
    docstrings = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = getattr(node, "body", [])
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                docstrings.add(id(body[0].value))
    return [(n.lineno, n.value) for n in ast.walk(tree)
            if isinstance(n, ast.Constant) and isinstance(n.value, str)
            and id(n) not in docstrings]


@pytest.mark.parametrize("path", CORE, ids=lambda p: str(p.relative_to(ROOT)))
def test_core_module_imports_no_plugin(path: Path) -> None:
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module:
            names = [node.module]
        for name in names:
            assert not name.startswith("gesturebench_"), f"{path}:{node.lineno} imports {name}"


def test_core_names_no_builtin_plugin() -> None:
    builtins = _builtin_names()
    assert {"clip-vit-b16", "mstcn++", "jigsaws", "zero-shot", "local"} <= builtins
    found = [f"{path.relative_to(ROOT)}:{line}: {value!r}" for path in CORE
             for line, value in _literals(ast.parse(path.read_text())) if value in builtins]
    assert not found, "built-in plugin names in the core:\n" + "\n".join(found)


def _core_modules() -> dict[str, Path]:
    out = {}
    for path in CORE:
        parts = list(path.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _imports(module: str, path: Path, modules: dict[str, Path]) -> dict[str, int]:
    """The core modules that ``module`` imports (at module level or inside functions; not
    under ``if TYPE_CHECKING:``), each with the line of its first import. ``from pkg import
    sub`` imports the module ``pkg.sub``; the package ``pkg`` itself is not counted, as every
    import runs it."""
    tree = ast.parse(path.read_text())
    typing_only = {id(n) for node in ast.walk(tree)
                   if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)
                   for n in ast.walk(node)}
    package = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
    found: dict[str, int] = {}
    for node in ast.walk(tree):
        if id(node) in typing_only:
            continue
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(package[:len(package) - node.level + 1] + ([base] if base else []))
            subs = [f"{base}.{a.name}" for a in node.names if f"{base}.{a.name}" in modules]
            targets = subs + ([base] if len(subs) < len(node.names) else [])
        else:
            continue
        for target in targets:
            while target and target not in modules:
                target = target.rpartition(".")[0]
            if target and target != module:
                found.setdefault(target, node.lineno)
    return found


def _cycle(graph: dict[str, dict[str, int]]) -> list[str] | None:
    """One import circle of ``graph`` (its modules in order, the first repeated), or None."""
    state: dict[str, int] = {}  # 1: on the current path, 2: finished
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            if nxt not in state and (found := visit(nxt)):
                return found
        path.pop()
        state[node] = 2
        return None

    for start in sorted(graph):
        if start not in state and (found := visit(start)):
            return found
    return None


def test_the_cycle_finder_finds_a_circle() -> None:
    assert _cycle({"a": {"b": 1}, "b": {"c": 1}, "c": {"a": 1}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b": 1}, "b": {}, "c": {"a": 1, "b": 1}}) is None


def test_the_core_has_no_import_circle() -> None:
    """No core module imports, at module level or inside a function, a module that imports
    it back (directly or through others): a circle dodged by a function-level import still
    ties two modules into one."""
    modules = _core_modules()
    graph = {m: _imports(m, p, modules) for m, p in modules.items()}
    assert "gesturebench.stages.work" in graph["gesturebench.runner"]  # the graph is read
    circle = _cycle(graph)
    assert circle is None, "import circle: " + " -> ".join(
        f"{a} ({modules[a].relative_to(ROOT)}:{graph[a][b]})"
        for a, b in zip(circle, circle[1:], strict=False)) + f" -> {circle[-1]}"
