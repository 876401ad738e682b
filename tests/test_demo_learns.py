"""The demo's numbers show learning, not only code paths: on a smaller run of the demo's
encoders, head and tuning settings, every encoder beats the majority-class baseline of its fold
by 10 points on each task, and each Bridge-Prompt encoder differs from its untuned CLIP."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from gesturebench import create_dataset
from gesturebench.cache import Cache
from gesturebench.results import load_results
from gesturebench.run.runner import plan_suite, run_plan

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]


def small_demo(tmp_path):
    """suites/demo.yaml with its encoders, head and tuning as they are, on less data: four
    users, shorter videos, one fold."""
    suite = yaml.safe_load((ROOT / "suites" / "demo.yaml").read_text())
    suite["name"] = "small-demo"
    suite["dataset"].update(users=4, trials=2, min_seconds=14, max_seconds=20,
                            cache_root=str(tmp_path / "cache"))
    suite["folds"] = ["B"]
    suite["experiments"] = [e for e in suite["experiments"]
                            if e["name"] == "table1-jigsaws-encoders"]
    path = tmp_path / "small-demo.yaml"
    path.write_text(yaml.safe_dump(suite, sort_keys=False))
    return path, suite


def majority_accuracy(ds, fold, stride):
    """Frame accuracy on the fold's test frames of always predicting its training frames'
    most frequent gesture (the frames the head is scored on: labelled, at the stride)."""
    train = np.concatenate([ds.labels(ds.video(v))[::stride] for v in fold.train])
    test = np.concatenate([ds.labels(ds.video(v))[::stride] for v in fold.test])
    train, test = train[train >= 0], test[test >= 0]
    return 100.0 * float(np.mean(test == np.bincount(train).argmax()))


@pytest.mark.slow
def test_every_encoder_learns_and_tuning_changes_the_encoder(tmp_path, monkeypatch):
    monkeypatch.setenv("GESTUREBENCH_CACHE", str(tmp_path / "cache"))
    path, suite = small_demo(tmp_path)
    _, plan = plan_suite(path, device="cpu")
    run_dir = tmp_path / "run"
    assert run_plan(plan, run_dir=run_dir, cache=Cache(), device="cpu", progress=False) == 0
    options = {k: v for k, v in suite["dataset"].items() if k != "name"}
    ds = create_dataset("synthetic", **options)
    stride = suite["extract"]["stride"]
    acc: dict[tuple[str, str], dict[str, float]] = {}
    for doc in load_results(run_dir):
        cell = doc["cell"]
        (fold,) = [f for f in ds.folds(cell["task"]) if f.name == cell["fold"]]
        majority = majority_accuracy(ds, fold, stride)
        label = cell["encoder_label"]
        pooled = doc["metrics"]["pooled"]
        assert pooled["acc"] >= majority + 10, (label, cell["task"], pooled["acc"], majority)
        acc[(label, cell["task"])] = pooled
    assert len(acc) == 6 * 2
    for tuned, untuned in (("BP-ViT", "CLIP-ViT"), ("BP-ResNet50", "CLIP-ResNet50")):
        for task in ("Knot_Tying", "Suturing"):
            assert acc[(tuned, task)] != acc[(untuned, task)], (tuned, task)
