"""Plugin discovery: the ``plugins`` listing, broken and disabled plugins, lazy loading, the
registry's errors, and one ``test_hook_<name>`` per hook (``tests/test_docs.py`` requires them)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest

import gesturebench
from gesturebench import plugins
from gesturebench.errors import UnknownNameError
from gesturebench.hookspecs import hookimpl
from gesturebench.plugins import DISABLE_ENV, KINDS, PluginHost
from gesturebench.testing import HEAVY_MODULES, check_dataset_contract, check_encoder_contract

FIXTURES = Path(__file__).parent / "plugins_fixtures"
SITE = FIXTURES / "site"  # dist-info dirs: only ever on a child's PYTHONPATH or monkeypatched
if str(FIXTURES) not in sys.path:
    sys.path.insert(0, str(FIXTURES))

import gbfix_plugin  # noqa: E402 - needs FIXTURES on sys.path

# Lists the plugins as `python -m gesturebench plugins --json` does, then reports which heavy
# modules that imported, so one child process serves the shape, broken-plugin and laziness tests.
_LIST_AND_REPORT = """
import contextlib, io, json, sys
from gesturebench.cli import main
out = io.StringIO()
with contextlib.redirect_stdout(out):
    code = main(["plugins", "--json", *sys.argv[1].split()])
print(json.dumps({"code": code, "doc": json.loads(out.getvalue()),
                  "heavy": [m for m in sys.argv[2:] if m in sys.modules]}))
"""


def _child_env(**extra: str) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(SITE), env.get("PYTHONPATH")]))
    env.pop(DISABLE_ENV, None)
    env.update(extra)
    return env


@pytest.fixture(scope="module")
def listing() -> dict[str, Any]:
    proc = subprocess.run([sys.executable, "-c", _LIST_AND_REPORT, "--lazy", *HEAVY_MODULES],
                          capture_output=True, text=True, env=_child_env(), timeout=120,
                          check=False)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


@pytest.fixture
def fresh_host() -> Iterator[PluginHost]:
    """A host with no entry points; installed as the global host for the test, then dropped."""
    host = PluginHost(load_entry_points=False)
    plugins.reset(host)
    yield host
    plugins.reset()


# --------------------------------------------------------------------------------------------
# gesturebench plugins --json
# --------------------------------------------------------------------------------------------


def test_plugins_json_from_the_command_line() -> None:
    proc = subprocess.run([sys.executable, "-m", "gesturebench", "plugins", "--json"],
                          capture_output=True, text=True, env=_child_env(), timeout=120,
                          check=False)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert set(doc) == {"plugins", *KINDS}
    names = {p["name"] for p in doc["plugins"]}
    assert {"fixture_good", "fixture_broken", "clip", "jigsaws", "mstcn"} <= names


def test_plugins_json_shape(listing: dict[str, Any]) -> None:
    assert listing["code"] == 0
    doc = listing["doc"]
    assert set(doc) == {"plugins", *KINDS}
    for p in doc["plugins"]:
        assert set(p) == {"name", "version", "error", "problem", "needs"}
        assert all(isinstance(n, str) for n in p["needs"])
        assert isinstance(p["name"], str) and p["name"]
        assert p["version"] is None or isinstance(p["version"], str)
        assert p["error"] is None or isinstance(p["error"], str)
    for kind in KINDS:
        assert isinstance(doc[kind], list)
        for e in doc[kind]:
            assert {"name", "plugin", "summary", "label", "family", "tuning", "capabilities",
                    "options"} <= set(e)
            assert all(isinstance(e[k], str) for k in ("name", "plugin", "summary"))
    assert [e["name"] for e in doc["encoders"]] == sorted(e["name"] for e in doc["encoders"])


def test_broken_plugin_is_listed_with_its_error_and_the_others_load(
        listing: dict[str, Any]) -> None:
    plugins_by_name = {p["name"]: p for p in listing["doc"]["plugins"]}
    broken = plugins_by_name["fixture_broken"]
    assert broken["version"] == "0.1.0"
    assert broken["error"] == ("cannot import entry point fixture_broken = 'gb_fixture_broken': "
                               "RuntimeError: fixture plugin exploded on import")
    good = plugins_by_name["fixture_good"]
    assert good == {"name": "fixture_good", "version": "0.2.0", "error": None, "problem": None,
                    "needs": []}
    assert {"name": "fixture-encoder", "plugin": "fixture_good",
            "summary": "fixture encoder"} in [
        {k: e[k] for k in ("name", "plugin", "summary")} for e in listing["doc"]["encoders"]]
    assert plugins_by_name["clip"]["error"] is None  # a built-in, next to the broken one


def test_listing_plugins_imports_nothing_heavy(listing: dict[str, Any]) -> None:
    assert listing["doc"]["encoders"], "no encoders registered: the check would be vacuous"
    assert listing["heavy"] == []


def test_checked_listing_reports_a_factory_that_does_not_resolve() -> None:
    """Without --lazy, ``plugins`` imports every factory: one that cannot be imported marks
    its plugin broken, in one line naming the plugin, the entry and the cause."""
    def listing_with(path: str) -> dict[str, Any]:
        env = _child_env(PYTHONPATH=path)
        proc = subprocess.run([sys.executable, "-c", _LIST_AND_REPORT, ""], capture_output=True,
                              text=True, env=env, timeout=300, check=False)
        assert proc.returncode == 0, proc.stderr
        doc = json.loads(proc.stdout.strip().splitlines()[-1])["doc"]
        return {p["name"]: p for p in doc["plugins"]}

    broken = listing_with(str(SITE))["fixture_good"]  # its factory module is not importable
    assert broken["error"] == ("plugin 'fixture_good': encoder 'fixture-encoder': cannot load "
                               "factory 'gbfix_objects:FixtureEncoder': ModuleNotFoundError: "
                               "No module named 'gbfix_objects'")
    fine = listing_with(os.pathsep.join([str(SITE), str(FIXTURES)]))["fixture_good"]
    assert fine["error"] is None


def test_disable_plugins_by_name(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.syspath_prepend(str(SITE))
    monkeypatch.delenv(DISABLE_ENV, raising=False)
    names = {p.name for p in PluginHost().plugins}
    assert {"fixture_good", "fixture_broken"} <= names

    monkeypatch.setenv(DISABLE_ENV, " fixture_broken , fixture_good")
    host = PluginHost()
    names = {p.name for p in host.plugins}
    assert not names & {"fixture_good", "fixture_broken"}
    assert "clip" in names
    assert "fixture-encoder" not in host.registry("encoders")


# --------------------------------------------------------------------------------------------
# The registry
# --------------------------------------------------------------------------------------------


def test_unknown_encoder_lists_known_names_and_suggests_the_closest() -> None:
    plugins.reset()
    with pytest.raises(KeyError) as info:
        gesturebench.create_encoder("clip-vit-b61")
    assert isinstance(info.value, UnknownNameError)
    message = str(info.value)
    assert "did you mean 'clip-vit-b16'?" in message
    known = message.split("known: ", 1)[1].split(", ")
    assert {"clip-vit-b16", "clip-rn50", "i3d-r50", "resnet3d"} <= set(known)


def test_factories_are_resolved_only_when_an_object_is_created(
        fresh_host: PluginHost) -> None:
    class Lazy:
        @staticmethod
        @hookimpl
        def gesturebench_register_tables(register: Any) -> None:  # no base class to check
            register("lazy-head", "gbfix_lazy:make")
            register("eager-head", lambda **options: ("eager", options))

    sys.modules.pop("gbfix_lazy", None)
    fresh_host.register(Lazy(), name="lazy")
    assert fresh_host.registry("tables").names() == ["eager-head", "lazy-head"]
    assert "gbfix_lazy" not in sys.modules
    tables = fresh_host.registry("tables")
    assert tables.create("eager-head", in_dim=3) == ("eager", {"in_dim": 3})
    assert "gbfix_lazy" not in sys.modules
    assert tables.create("lazy-head", in_dim=3) == {"in_dim": 3}
    assert "gbfix_lazy" in sys.modules


def test_a_hook_that_raises_marks_its_plugin_broken(fresh_host: PluginHost) -> None:
    class Twice:
        @staticmethod
        @hookimpl
        def gesturebench_register_encoders(register: Any) -> None:
            register("other-encoder", "gbfix_objects:FixtureEncoder", colour="red")

    fresh_host.register(gbfix_plugin, name="fixture")
    fresh_host.register(Twice(), name="twice")
    doc = fresh_host.describe()
    errors = {p["name"]: p["error"] for p in doc["plugins"]}
    assert errors["fixture"] is None
    assert "unknown field 'colour'" in errors["twice"]
    assert [e["plugin"] for e in doc["encoders"]] == ["fixture"]


# --------------------------------------------------------------------------------------------
# One test per hook, through an in-process plugin
# --------------------------------------------------------------------------------------------


def _registered(host: PluginHost, kind: str, name: str) -> dict[str, str]:
    entry = next(e for e in host.describe()[kind] if e["name"] == name)
    return {k: entry[k] for k in ("name", "plugin", "summary")}


def test_hook_gesturebench_register_encoders(fresh_host: PluginHost) -> None:
    fresh_host.register(gbfix_plugin, name="fixture", version="1.0")
    assert _registered(fresh_host, "encoders", "fixture-encoder") == {
        "name": "fixture-encoder", "plugin": "fixture", "summary": "a random projection"}
    encoder = gesturebench.create_encoder("fixture-encoder", dim=5)
    assert encoder.spec.feature_dim == 5
    check_encoder_contract(encoder)


def test_hook_gesturebench_register_heads(fresh_host: PluginHost) -> None:
    import numpy as np

    fresh_host.register(gbfix_plugin, name="fixture")
    assert _registered(fresh_host, "heads", "fixture-head")["plugin"] == "fixture"
    head = gesturebench.create_head("fixture-head", in_dim=2, num_classes=2, jitter=0.0)
    features = [np.array([[0, 0], [0, 1], [5, 5], [5, 6]], dtype=np.float32)]
    head.fit(features, [np.array([0, 0, 1, 1])])
    assert head.predict(features)[0].tolist() == [0, 0, 1, 1]


def test_hook_gesturebench_register_datasets(fresh_host: PluginHost) -> None:
    fresh_host.register(gbfix_plugin, name="fixture")
    assert _registered(fresh_host, "datasets", "fixture-dataset")["summary"] == "in memory"
    dataset = gesturebench.create_dataset("fixture-dataset", root="/nowhere", tasks=["Suturing"])
    assert dataset.tasks == ("Suturing",)
    check_dataset_contract(dataset)


def test_hook_gesturebench_register_protocols(fresh_host: PluginHost) -> None:
    fresh_host.register(gbfix_plugin, name="fixture")
    protocol = gesturebench.create_protocol("fixture-protocol")
    dataset = gesturebench.create_dataset("fixture-dataset")
    plans = protocol.plan(dataset, tasks=["Suturing"], folds=["B", "D"], tunes=False,
                          options={"label_text": "index"})
    assert [p.name for p in plans] == ["Suturing/B", "Suturing/D"]
    assert all(p.tuning is None and p.axes == {"label_text": "index"} for p in plans)


def test_hook_gesturebench_register_executors(fresh_host: PluginHost) -> None:
    fresh_host.register(gbfix_plugin, name="fixture")
    executor = gesturebench.create_executor("fixture-serial", folder="/tmp/unused")
    # what an executor reads of a stage (gesturebench.interfaces.StageRef)
    stages = [SimpleNamespace(id=i, kind=k, deps=d, label=i, gpu=True)
              for i, k, d in [("a", "extract", ()), ("b", "fit", ("a",)), ("c", "extract", ()),
                              ("d", "fit", ("c",))]]
    ran: list[str] = []

    def work(stage: SimpleNamespace) -> None:
        ran.append(stage.id)
        if stage.id == "c":
            raise ValueError("no frames")

    done: list[tuple[str, str | None]] = []
    failed = executor.run(stages, work, on_done=lambda s, error: done.append((s.id, error)))
    assert failed == {"c": "ValueError: no frames", "d": "dependency c failed"}
    assert ran == ["a", "b", "c"]
    assert done == [("a", None), ("b", None), ("c", "ValueError: no frames"),
                    ("d", "dependency c failed")]
