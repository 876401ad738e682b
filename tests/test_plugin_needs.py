"""Declared dependencies between plugins (``needs=``): a plugin that needs a disabled, broken or
absent one is disabled too, and says so; a disabled plugin's modules are never imported; and
no built-in imports another plugin that its registrations do not declare."""

from __future__ import annotations

import ast
import json
import os
import re
import subprocess
import sys
from importlib import metadata
from pathlib import Path
from typing import Any

import pytest

from gesturebench import plugins
from gesturebench.hookspecs import hookimpl
from gesturebench.plugins import DISABLE_ENV, PluginHost

ROOT = Path(__file__).resolve().parents[1]


def _plugin(kind: str, name: str, **declared: Any) -> Any:
    class Plugin:
        pass

    @hookimpl
    def hook(register: Any) -> None:
        register(name, "gbfix_objects:CentroidHead", summary=name, **declared)

    setattr(Plugin, f"gesturebench_register_{kind}", staticmethod(hook))
    return Plugin()


def _raises(kind: str) -> Any:
    class Raises:
        pass

    @hookimpl
    def hook(register: Any) -> None:
        raise RuntimeError("boom")

    setattr(Raises, f"gesturebench_register_{kind}", staticmethod(hook))
    return Raises()


def _problems(host: PluginHost) -> dict[str, str | None]:
    return {p["name"]: p["problem"] for p in host.describe()["plugins"]}


@pytest.fixture(autouse=True)
def _forget_host():
    yield
    plugins.reset()


def test_a_plugin_that_needs_an_absent_one_is_disabled_and_its_dependants_too() -> None:
    host = PluginHost(load_entry_points=False)
    host.register(_plugin("heads", "base-head"), name="base")
    host.register(_plugin("heads", "uses-ghost", needs=("ghost",)), name="middle")
    host.register(_plugin("tables", "on-top", needs=("middle",)), name="top")
    host.register(_plugin("heads", "uses-base", needs=("base",)), name="fine")
    problems = _problems(host)
    assert problems == {"base": None, "fine": None,
                        "middle": "disabled: needs 'ghost', which is not installed",
                        "top": "disabled: needs 'middle', which is disabled"}
    assert host.registry("heads").names() == ["base-head", "uses-base"]
    assert host.registry("tables").names() == []
    assert {p["name"]: p["needs"] for p in host.describe()["plugins"]}["fine"] == ["base"]
    assert set(host.versions()) == {"base", "fine"}


def test_registering_what_was_missing_enables_the_dependant() -> None:
    host = PluginHost(load_entry_points=False)
    host.register(_plugin("heads", "leans", needs=("late",)), name="early")
    assert _problems(host)["early"] == "disabled: needs 'late', which is not installed"
    host.register(_plugin("heads", "late-head"), name="late")
    assert _problems(host) == {"early": None, "late": None}
    assert host.registry("heads").names() == ["late-head", "leans"]


def test_a_plugin_that_needs_a_broken_one_is_disabled() -> None:
    host = PluginHost(load_entry_points=False)
    host.register(_raises("heads"), name="broken")
    host.register(_plugin("heads", "leans", needs=("broken",)), name="leaning")
    assert _problems(host)["leaning"] == "disabled: needs 'broken', which is broken"
    assert "leans" not in host.registry("heads")


def test_needs_must_be_a_tuple_of_names() -> None:
    host = PluginHost(load_entry_points=False)
    host.register(_plugin("heads", "stringly", needs="clip"), name="stringly")
    (listed,) = host.describe()["plugins"]
    assert listed["error"] == ("plugin 'stringly': head 'stringly': needs='clip' is not a "
                               "tuple of plugin names (entry-point names, e.g. needs=('clip',))")
    assert "stringly" not in host.registry("heads")


# Lists the plugins with every factory imported (`plugins --json`, not lazy), then reports
# which modules of the disabled plugin got imported.
_LIST_DISABLED = """
import contextlib, io, json, sys
from gesturebench.cli import main
out = io.StringIO()
with contextlib.redirect_stdout(out):
    code = main(["plugins", "--json"])
print(json.dumps({"code": code, "doc": json.loads(out.getvalue()),
                  "imported": sorted(m for m in sys.modules if m.startswith(sys.argv[1]))}))
"""


def _list_with_disabled(plugin: str, module: str) -> dict[str, Any]:
    env = dict(os.environ, **{DISABLE_ENV: plugin})
    proc = subprocess.run([sys.executable, "-c", _LIST_DISABLED, module],
                          capture_output=True, text=True, env=env, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    assert report["code"] == 0
    return report


def test_disabling_clip_imports_none_of_it_and_disables_bridge_prompt() -> None:
    report = _list_with_disabled("clip", "gesturebench_clip")
    assert report["imported"] == []
    listed = {p["name"]: p for p in report["doc"]["plugins"]}
    assert "clip" not in listed
    assert listed["bridge_prompt"]["problem"] == "disabled: needs 'clip', which is disabled"
    assert listed["papercode"]["problem"] == (
        "disabled: needs 'bridge_prompt', which is disabled")
    encoders = {e["name"] for e in report["doc"]["encoders"]}
    assert "i3d-r50" in encoders  # the others still work
    assert not {"clip-vit-b16", "bridge-prompt-vit-b16", "i3d-inception"} & encoders


def test_disabling_protocols_imports_none_of_it_and_disables_openvocab() -> None:
    report = _list_with_disabled("protocols", "gesturebench_protocols")
    assert report["imported"] == []
    listed = {p["name"]: p for p in report["doc"]["plugins"]}
    assert "protocols" not in listed
    assert listed["openvocab"]["problem"] == "disabled: needs 'protocols', which is disabled"
    assert listed["mstcn"]["problem"] is None
    # open-vocabulary went too (a third-party protocol, such as the example plugin, stays)
    assert not {e["name"] for e in report["doc"]["protocols"]
                if e["plugin"] in ("protocols", "openvocab")}
    assert "mstcn++" in {e["name"] for e in report["doc"]["heads"]}
    assert "text-match" not in {e["name"] for e in report["doc"]["heads"]}


# --------------------------------------------------------------------------------------------
# Every cross-plugin import is declared
# --------------------------------------------------------------------------------------------

#: ``"gesturebench_clip.encoder:vit_b16_weights_files"``-style references (lazy factories and
#: rules), which import the named module as surely as an import statement
_REF = re.compile(r"^(gesturebench_\w+)(\.\w+)*:")


def _entry_points() -> dict[str, str]:
    """Top-level module → entry-point name, for the built-in plugins."""
    eps = metadata.distribution("gesturebench").entry_points
    return {ep.value: ep.name for ep in eps if ep.group == "gesturebench"}


def referenced_plugins(package: Path, plugin_modules: dict[str, str]) -> dict[str, list[str]]:
    """Entry-point names of the other plugins that ``package``'s code imports (anywhere, also
    inside functions) or names in a ``"module:attr"`` string, each with where."""
    own = package.name
    found: dict[str, list[str]] = {}
    for path in sorted(package.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                modules = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                modules = [node.module]
            elif isinstance(node, ast.Constant) and isinstance(node.value, str) \
                    and _REF.match(node.value):
                modules = [node.value]
            else:
                continue
            for module in modules:
                top = re.split(r"[.:]", module)[0]
                if top != own and top in plugin_modules:
                    where = f"{path.relative_to(ROOT)}:{node.lineno}"
                    found.setdefault(plugin_modules[top], []).append(where)
    return found


def test_the_scan_sees_the_known_cross_plugin_imports() -> None:
    """So that the next test cannot pass by finding nothing."""
    modules = _entry_points()
    found = referenced_plugins(ROOT / "plugins" / "gesturebench_bridge_prompt", modules)
    assert "clip" in found
    assert set(referenced_plugins(ROOT / "plugins" / "gesturebench_papercode", modules)) == {
        "pytorchvideo", "bridge_prompt"}


#: Undeclared uses still to be declared, each with why it waits: declaring one edits the
#: plugin's code, whose fingerprint keys its stages.
PENDING: dict[tuple[str, str], str] = {}


def test_no_plugin_imports_another_that_it_does_not_declare() -> None:
    modules = _entry_points()
    host = PluginHost()
    declared = {p["name"]: set(p["needs"]) for p in host.describe()["plugins"]}
    undeclared = []
    for module, name in sorted(modules.items()):
        for other, where in referenced_plugins(ROOT / "plugins" / module, modules).items():
            if other not in declared[name] and (name, other) not in PENDING:
                undeclared.append(f"{name} uses {other} undeclared ({', '.join(where)}): add "
                                  f"needs=({other!r},) to its registration")
    assert not undeclared, "\n".join(undeclared)
    stale = [pair for pair in PENDING if pair[1] in declared[pair[0]]]
    assert not stale, f"declared now, remove from PENDING: {stale}"
