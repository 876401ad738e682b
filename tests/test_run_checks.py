"""``run`` applies the kit's output checks to every stage: a plugin that breaks a promise
fails its cells in one line that names that plugin, never "1 of 1 cells ok"."""

from __future__ import annotations

import json
import sys
import types
from pathlib import Path
from typing import Any

import pytest

from gesturebench import plugins
from gesturebench.cache import Cache
from gesturebench.hookspecs import hookimpl
from gesturebench.plugins import PluginHost
from gesturebench.run.runner import plan_suite, run_plan
from gesturebench.testing import make_tiny_jigsaws, write_tiny_suite

FIXTURES = Path(__file__).parent / "plugins_fixtures"
if str(FIXTURES) not in sys.path:
    sys.path.insert(0, str(FIXTURES))

import gbfix_objects as fx  # noqa: E402 - needs FIXTURES on sys.path

from gesturebench_jigsaws.jigsaws import JigsawsDataset  # noqa: E402


class NoStatsHead(fx.CentroidHead):
    def fit(self, *args: Any, **kwargs: Any) -> Any:
        super().fit(*args, **kwargs)
        return None


class ShortLabelsDataset(JigsawsDataset):
    name = "short-labels"

    def labels(self, video: Any) -> Any:
        return super().labels(video)[:-3]


@pytest.fixture(scope="module")
def data_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_tiny_jigsaws(tmp_path_factory.mktemp("checks") / "JIGSAWS")


@pytest.fixture
def broken_plugins():
    hooks = types.SimpleNamespace()

    @hookimpl
    def gesturebench_register_encoders(register: Any) -> None:
        register("good-enc", fx.FixtureEncoder)
        register("batchy-enc", fx.BatchDependentEncoder)
        register("int-enc", fx.IntegerEncoder)
        register("nan-enc", fx.NonFiniteEncoder)
        register("path-config-enc", fx.PathConfigEncoder)

    @hookimpl
    def gesturebench_register_heads(register: Any) -> None:
        register("no-stats", NoStatsHead)

    @hookimpl
    def gesturebench_register_datasets(register: Any) -> None:
        register("short-labels", ShortLabelsDataset)

    for name, fn in dict(locals()).items():
        if name.startswith("gesturebench_"):
            setattr(hooks, name, fn)
    host = PluginHost()
    host.register(hooks, name="broken")
    plugins.reset(host)
    yield
    plugins.reset()


def _errors(tmp_path: Path, data_root: Path, encoder: str, *, head: str | None = None,
            dataset: str = "jigsaws") -> list[str]:
    import yaml

    suite = write_tiny_suite(tmp_path / "suite.yaml", [encoder], head_epochs=1,
                             dataset={"name": dataset, "root": str(data_root),
                                      "tasks": ["Suturing"]})
    if head is not None:
        doc = yaml.safe_load(suite.read_text())
        doc["head"] = {"name": head}
        suite.write_text(yaml.safe_dump(doc))
    _, plan = plan_suite(suite)
    run_plan(plan, run_dir=tmp_path / "run", cache=Cache(tmp_path / "cache"), progress=False)
    docs = [json.loads(p.read_text()) for p in (tmp_path / "run").rglob("result.json")]
    assert docs
    return [d["error"] or "" for d in docs]


@pytest.mark.parametrize(("encoder", "message"), [
    ("batchy-enc", "plugin 'broken': encoder 'batchy-enc': encoding frames one by one differs"),
    ("int-enc", "plugin 'broken': encoder 'int-enc': encode() returned torch.int64 features"),
    ("nan-enc", "plugin 'broken': encoder 'nan-enc': encode() returned non-finite values"),
    ("path-config-enc", "plugin 'broken': encoder 'path-config-enc': config() is not JSON"),
])
def test_a_broken_encoder_fails_its_cells_blaming_its_plugin(broken_plugins, tmp_path,
                                                             data_root, encoder, message):
    errors = _errors(tmp_path, data_root, encoder)
    assert all(message in e for e in errors), errors
    assert not any("try precision" in e for e in errors)


def test_a_fit_without_statistics_blames_the_head(broken_plugins, tmp_path, data_root):
    errors = _errors(tmp_path, data_root, "good-enc", head="no-stats")
    assert all("plugin 'broken': head 'no-stats': fit() returned NoneType, not a dict" in e
               for e in errors), errors


def test_short_labels_blame_the_dataset_not_the_head(broken_plugins, tmp_path, data_root):
    errors = _errors(tmp_path, data_root, "good-enc", dataset="short-labels")
    assert all("plugin 'broken': dataset 'short-labels': labels(" in e for e in errors), errors
    assert not any("mstcn" in e for e in errors)
