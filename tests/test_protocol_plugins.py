"""Protocols as easy as encoders: a protocol's options arrive validated, defaults filled in,
and a protocol's own fold names are what a suite's ``folds:`` selects and is checked against."""

from __future__ import annotations

import sys
import types
from pathlib import Path
from typing import Any

import pytest
from pydantic import Field

from gesturebench import plugins
from gesturebench.errors import GestureBenchError
from gesturebench.hookspecs import hookimpl
from gesturebench.options import PluginOptions
from gesturebench.plugins import PluginHost
from gesturebench.run.runner import plan_suite
from gesturebench.testing import write_tiny_suite

FIXTURES = Path(__file__).parent / "plugins_fixtures"
if str(FIXTURES) not in sys.path:
    sys.path.insert(0, str(FIXTURES))

import gbfix_objects as fx  # noqa: E402 - needs FIXTURES on sys.path


class DepthOptions(PluginOptions):
    depth: int = Field(3, ge=1, description="how deep")
    label_text: str = Field("description", description="tuning texts")


class RecordingProtocol(fx.OwnFoldsProtocol):
    seen: list[Any] = []

    def plan(self, dataset, *, tasks, folds, tunes, options):
        RecordingProtocol.seen.append(options)
        return super().plan(dataset, tasks=tasks, folds=folds, tunes=tunes, options=options)


@pytest.fixture
def own_folds_host():
    hooks = types.SimpleNamespace()

    @hookimpl
    def gesturebench_register_protocols(register: Any) -> None:
        register("own-folds", RecordingProtocol, options=DepthOptions, summary="test")

    hooks.gesturebench_register_protocols = gesturebench_register_protocols
    host = PluginHost()
    host.register(hooks, name="own_folds_test")
    plugins.reset(host)
    RecordingProtocol.seen = []
    yield
    plugins.reset()


def _suite(tmp_path: Path, root: Path, folds: list[str], grid: dict[str, Any]) -> Path:
    import yaml

    path = write_tiny_suite(tmp_path / "suite.yaml",
                            [{"name": "clip-vit-b16", "weights": "random", "preset": "tiny"}],
                            dataset={"name": "jigsaws", "root": str(root),
                                     "tasks": ["Suturing"]}, protocol="own-folds", folds=folds)
    doc = yaml.safe_load(path.read_text())
    doc["experiments"][0]["grid"] = grid
    path.write_text(yaml.safe_dump(doc))
    return path


def test_options_arrive_validated_with_defaults(own_folds_host, tmp_path, tiny_jigsaws_root):
    _, plan = plan_suite(_suite(tmp_path, tiny_jigsaws_root, ["all-but-B"], {"depth": [5]}),
                         dry_run=True)
    assert [c.doc["fold"] for c in plan.cells] == ["all-but-B"]
    (options,) = RecordingProtocol.seen
    assert dict(options) == {"depth": 5}  # the axes the suite set: they name the cell
    assert options.model == DepthOptions(depth=5)  # validated, defaults filled in
    assert options["label_text"] == options.get("label_text") == "description"


def test_a_suite_is_checked_against_the_protocols_own_folds(own_folds_host, tmp_path,
                                                            tiny_jigsaws_root):
    with pytest.raises(GestureBenchError, match="unknown fold 'B'.*known: all-but-B"):
        plan_suite(_suite(tmp_path, tiny_jigsaws_root, ["B"], {}), dry_run=True)
