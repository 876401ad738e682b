"""The plugin authors' kit (``gesturebench.testing``): its checks pass on good plugins (the
tutorial's example and the built-ins) and fail on plugins that break one promise each."""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

import gesturebench
from gesturebench import plugins
from gesturebench.testing import (
    check_dataset_contract,
    check_encoder_contract,
    check_head_contract,
    check_plugin_is_lazy,
    check_protocol_contract,
)

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "gesturebench-example-encoder"
FIXTURES = Path(__file__).parent / "plugins_fixtures"
for _path in (FIXTURES, EXAMPLE):  # the example need not be pip-installed for these tests
    if str(_path) not in sys.path:
        sys.path.insert(0, str(_path))

import gbfix_objects as fx  # noqa: E402 - needs FIXTURES on sys.path

BUILT_IN_ENCODERS = ["clip-vit-b16", "clip-rn50", "i3d-r50", "resnet3d", "bridge-prompt-vit-b16",
                     "bridge-prompt-rn50"]


@pytest.fixture(autouse=True)
def _global_host() -> Any:
    yield
    plugins.reset()


def test_importing_the_kit_imports_nothing_heavy() -> None:
    """pytest imports the kit (a ``pytest11`` plugin) in every session, so it must be cheap."""
    import json
    import subprocess

    code = ("import json, sys, gesturebench.testing as kit; "
            "print(json.dumps([m for m in kit.HEAVY_MODULES if m in sys.modules]))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=60).stdout
    assert json.loads(out) == []


# --------------------------------------------------------------------------------------------
# Encoders
# --------------------------------------------------------------------------------------------


def test_example_encoder_passes() -> None:
    from gesturebench_example_encoder.encoder import ColourHistogramEncoder

    encoder = check_encoder_contract(ColourHistogramEncoder)
    assert encoder.spec.name == "colour-histogram"
    check_encoder_contract(ColourHistogramEncoder(bins=3, grid=3, input_size=30), n_frames=2)


def _two_weights(tmp_path: Path) -> tuple[Path, Path]:
    import numpy as np

    files = (tmp_path / "a.npy", tmp_path / "b.npy")
    for i, f in enumerate(files):
        np.save(f, np.full((6, 12), float(i + 1), dtype=np.float32))
    return files


def test_default_weights_sha256_hashes_the_file_and_passes(tmp_path: Path) -> None:
    a, b = _two_weights(tmp_path)
    encoder = check_encoder_contract(functools.partial(fx.FileWeightsEncoder, weights=str(a)),
                                     weights_files=(a, b))
    from gesturebench.cache import file_sha256

    assert encoder.weights_sha256() == file_sha256(a)


@pytest.mark.parametrize(("broken", "message", "with_files"), [
    (fx.PathDigestEncoder, "hashes the path .*, not the file", False),
    (fx.BuildOnceDigestEncoder, "did not change when the weights file at the same path", True),
], ids=["path-string", "fixed"])
def test_an_encoder_blind_to_its_weights_file_fails(tmp_path: Path, broken: Any, message: str,
                                                     with_files: bool) -> None:
    a, b = _two_weights(tmp_path)
    with pytest.raises(AssertionError, match=message):
        check_encoder_contract(functools.partial(broken, weights=str(a)),
                               weights_files=(a, b) if with_files else ())


def test_example_plugin_is_lazy() -> None:
    assert check_plugin_is_lazy("gesturebench_example_encoder") == {
        "encoders": ["colour-histogram"]}


def test_fixture_encoders_pass_as_instances_and_factories() -> None:
    check_encoder_contract(fx.FixtureEncoder())
    check_encoder_contract(functools.partial(fx.FixtureEncoder, dim=3, frames_per_clip=4))


@pytest.mark.parametrize(("broken", "message"), [
    (fx.WrongDimEncoder, r"returned shape \(4, 5\), expected \(4, 6\)"),
    (fx.BatchDependentEncoder, "one by one differs from encoding them in one batch"),
    (fx.NoisyEncoder, "two encode\\(\\) calls on the same batch differ"),
    (fx.UnseededEncoder, "two encoders built with seed 0 give different features"),
    (fx.NonFiniteEncoder, "non-finite"),
    (fx.InPlaceEncoder, "modified its input batch in place"),
    (fx.IntegerEncoder, "floating-point features"),
    (fx.PathConfigEncoder, "config\\(\\) is not JSON-serialisable"),
    (fx.CountingConfigEncoder, "config\\(\\) changed after encode\\(\\)"),
    (fx.NoModuleEncoder, "module property is not implemented"),
    (fx.NameDigestEncoder, "weights_sha256\\(\\) must return a sha256 hex digest"),
    (fx.with_spec(fx.FixtureEncoder, tuning=""), "spec.tuning must name the tuning phase"),
    (fx.with_spec(fx.FixtureEncoder, feature_dim=0), "spec.feature_dim must be a positive int"),
    (fx.with_spec(fx.FixtureEncoder, mean=(0.5, 0.5)), "spec.mean must be a tuple of 3"),
    (fx.with_spec(fx.FixtureEncoder, std=(1.0, 0.0, 1.0)), "spec.std must be positive"),
    (fx.with_spec(fx.FixtureEncoder, weights=""), "spec.weights must say"),
    (lambda: object(), "not a gesturebench.interfaces.Encoder"),
], ids=lambda v: getattr(v, "__name__", None) if callable(v) else "")
def test_broken_encoder_fails(broken: Callable[..., Any], message: str) -> None:
    with pytest.raises(AssertionError, match=message):
        check_encoder_contract(broken)


def test_heavy_import_at_list_time_fails() -> None:
    with pytest.raises(AssertionError, match="imported torch"):
        check_plugin_is_lazy("gbfix_heavy")


def test_module_without_hooks_or_that_cannot_import_fails(monkeypatch: pytest.MonkeyPatch) -> None:
    with pytest.raises(AssertionError, match="defines no gesturebench_register"):
        check_plugin_is_lazy("json")
    monkeypatch.syspath_prepend(str(FIXTURES / "site"))
    with pytest.raises(AssertionError, match="RuntimeError: fixture plugin exploded on import"):
        check_plugin_is_lazy("gb_fixture_broken")


@pytest.mark.parametrize("name", BUILT_IN_ENCODERS)
def test_built_in_encoder_passes(name: str) -> None:
    check_encoder_contract(functools.partial(gesturebench.create_encoder, name,
                                             weights="random", preset="tiny"), n_frames=3)


@pytest.mark.slow
@pytest.mark.parametrize("name", BUILT_IN_ENCODERS)
def test_built_in_full_size_encoder_passes(name: str) -> None:
    check_encoder_contract(functools.partial(gesturebench.create_encoder, name,
                                             weights="random"), n_frames=2)


@pytest.mark.parametrize("module", ["gesturebench_clip", "gesturebench_pytorchvideo",
                                    "gesturebench_bridge_prompt"])
def test_built_in_encoder_plugins_are_lazy(module: str) -> None:
    assert check_plugin_is_lazy(module).get("encoders")


# --------------------------------------------------------------------------------------------
# Heads
# --------------------------------------------------------------------------------------------


def test_fixture_head_passes() -> None:
    check_head_contract(fx.CentroidHead, in_dim=5, num_classes=3)


@pytest.mark.parametrize(("broken", "message"), [
    (fx.ShortPredictionHead, "prediction 0 has 36 frames, its features 37"),
    (fx.FloatPredictionHead, "expected an integer dtype"),
    (fx.UnseededHead, "two fits with seed 0 predict differently"),
    (fx.ForgetfulHead, "after load\\(\\) predicts differently"),
], ids=lambda v: getattr(v, "__name__", ""))
def test_broken_head_fails(broken: Callable[..., Any], message: str) -> None:
    with pytest.raises(AssertionError, match=message):
        check_head_contract(broken, in_dim=8, num_classes=4)


@pytest.mark.parametrize(("name", "options"), [
    ("mstcn++", {"num_f_maps": 8, "num_layers_pg": 4, "num_layers_r": 4}),
    ("mstcn", {"num_f_maps": 8, "num_stages": 2, "num_layers": 4}),
    ("linear", {}),
])
def test_built_in_head_passes(name: str, options: dict[str, Any]) -> None:
    check_head_contract(functools.partial(gesturebench.create_head, name, epochs=2, **options),
                        in_dim=8, num_classes=4)


# --------------------------------------------------------------------------------------------
# Datasets
# --------------------------------------------------------------------------------------------


def test_fixture_dataset_passes() -> None:
    check_dataset_contract(fx.FixtureDataset())


@pytest.mark.parametrize(("broken", "message"), [
    (fx.UnsortedDataset, "must be sorted by id"),
    (fx.ShortLabelsDataset, "has 19 values for 20 frames"),
    (fx.OutOfRangeLabelsDataset, r"values \[3\] outside 0..2"),
    (fx.LeakyFoldsDataset, "tests on training videos"),
    (fx.EmptyTestFoldDataset, "fold 'C' of 'Knot_Tying' has an empty train or test side"),
    (fx.EmptyVocabularyDataset, "vocabulary\\('Knot_Tying'\\) is empty"),
], ids=lambda v: getattr(v, "__name__", ""))
def test_broken_dataset_fails(broken: Callable[..., Any], message: str) -> None:
    with pytest.raises(AssertionError, match=message):
        check_dataset_contract(broken())


def test_tiny_jigsaws_root_passes_with_the_jigsaws_loader(tiny_jigsaws_root: Path) -> None:
    dataset = check_dataset_contract(gesturebench.create_dataset("jigsaws",
                                                                 root=str(tiny_jigsaws_root)))
    assert set(dataset.tasks) == {"Suturing", "Knot_Tying"}
    assert {v.user for v in dataset.videos()} == {"B", "C", "D"}


# --------------------------------------------------------------------------------------------
# The tiny suite
# --------------------------------------------------------------------------------------------


def test_tiny_suite_is_a_valid_suite(tiny_suite: Callable[..., Path]) -> None:
    from gesturebench.suite.model import load_suite

    path = tiny_suite("clip-vit-b16", {"name": "clip-rn50", "weights": "random",
                                       "preset": "tiny"})
    suite = load_suite(path)
    (experiment,) = suite.config.experiments
    assert experiment.protocol == "within-task"
    assert [e if isinstance(e, str) else e.name for e in experiment.encoders] == [
        "clip-vit-b16", "clip-rn50"]
    assert Path(suite.config.dataset.root).is_dir()


# --------------------------------------------------------------------------------------------
# Protocols
# --------------------------------------------------------------------------------------------


def test_fixture_protocols_pass() -> None:
    check_protocol_contract(fx.FixtureProtocol, fx.FixtureDataset())
    check_protocol_contract(fx.OwnFoldsProtocol(), fx.FixtureDataset())


@pytest.mark.parametrize(("broken", "message"), [
    (fx.LeakyProtocol, "tunes on held-out test videos"),
    (fx.DeafProtocol, r"must plan that fold only"),
    (fx.UndeclaredFoldsProtocol, "is not one of fold_names"),
    (lambda: object(), "not a gesturebench.interfaces.Protocol"),
], ids=["leaky", "deaf", "undeclared-folds", "not-a-protocol"])
def test_broken_protocol_fails(broken: Callable[..., Any], message: str) -> None:
    with pytest.raises(AssertionError, match=message):
        check_protocol_contract(broken, fx.FixtureDataset())


@pytest.mark.parametrize(("name", "cells"), [
    ("within-task", [{}, {"label_text": "index"}]),
    ("zero-shot", [{"gestures": "G1-G5"}, {"gestures": None}, {"keep_labels": 6}]),
    ("cross-task", [{}]),
])
def test_built_in_protocol_passes(tiny_jigsaws_root: Path, name: str,
                                  cells: list[dict[str, Any]]) -> None:
    entry = plugins.registry("protocols").get(name)
    dataset = gesturebench.create_dataset("jigsaws", root=str(tiny_jigsaws_root))
    check_protocol_contract(lambda: gesturebench.create_protocol(name), dataset, options=cells,
                            options_model=entry.options_model())
