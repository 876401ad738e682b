"""The example head's tests: the kit's contract check, laziness, and what is special here."""

import functools

import numpy as np
import pytest
import yaml

import gesturebench
from gesturebench.cli import main
from gesturebench.errors import GestureBenchError
from gesturebench.testing import check_head_contract, check_plugin_is_lazy
from gesturebench_example_head.head import GRUHead


def test_head_keeps_the_contract() -> None:
    # The kit fits the head three times on random features: keep the training short.
    check_head_contract(functools.partial(GRUHead, hidden=8, epochs=2))


def test_listing_the_plugin_imports_nothing_heavy() -> None:
    assert check_plugin_is_lazy("gesturebench_example_head") == {"heads": ["gru"]}


def test_installed_head_is_found_by_name() -> None:
    head = gesturebench.create_head("gru", in_dim=4, num_classes=3, hidden=8)
    assert head.config() == {"in_dim": 4, "num_classes": 3, "hidden": 8, "layers": 1,
                             "epochs": 20, "lr": 1e-3}


def test_context_tells_apart_frames_that_look_the_same() -> None:
    # Frames 10-19 look like frames 0-9 but carry another label: a per-frame classifier
    # cannot tell them apart; a GRU can, from what came before them.
    features = [np.zeros((20, 1), dtype=np.float32)]
    features[0][0] = 1.0  # a cue at the start of the video only
    labels = [np.repeat(np.array([0, 1]), 10)]
    head = GRUHead(in_dim=1, num_classes=2, hidden=8, epochs=200, lr=0.05)
    head.fit(features, labels, seed=0)
    assert head.predict(features)[0].tolist() == labels[0].tolist()


def test_bad_options_are_one_line_errors() -> None:
    with pytest.raises(GestureBenchError, match="epochs=0"):
        GRUHead(in_dim=4, num_classes=3, epochs=0)


def test_runs_in_a_suite_as_its_head(tiny_suite, tmp_path) -> None:
    # tiny_suite writes a suite with a built-in head; make the example head the suite's head.
    suite = tiny_suite({"name": "clip-vit-b16", "weights": "random", "preset": "tiny"})
    doc = yaml.safe_load(suite.read_text())
    doc["head"] = {"name": "gru", "hidden": 8, "epochs": 2}
    suite.write_text(yaml.safe_dump(doc))
    run_dir = tmp_path / "run"
    assert main(["run", str(suite), "--out", str(run_dir), "--cache", str(tmp_path / "cache"),
                 "--no-progress"]) == 0
    results = [yaml.safe_load(p.read_text()) for p in run_dir.rglob("result.json")]
    assert [r["cell"]["head"] for r in results] == ["gru"]
