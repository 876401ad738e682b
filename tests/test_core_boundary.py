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
