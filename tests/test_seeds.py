"""``seeds:``: a cell per seed, the stages a seed does not change shared, and tables that
average seeds within a fold before the statistics over folds."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gesturebench.report import build_tables, load_report_results, render
from gesturebench.runner import plan_suite

SUITE = """\
name: seeds
dataset: {name: synthetic, root: auto, users: 3, trials: 1, min_seconds: 6, max_seconds: 8}
folds: [B, C]
seeds: [0]
head: {name: mstcn++, epochs: 1}
experiments:
  - name: untuned
    protocol: within-task
    tasks: [Suturing]
    seeds: [0, 1, 2]
    encoders: [{name: clip-vit-b16, weights: random, preset: tiny}]
  - name: tuned
    protocol: zero-shot
    tasks: [Suturing]
    seeds: [0, 1]
    encoders: [{name: bridge-prompt-vit-b16, weights: random, preset: tiny, epochs: 1}]
    grid: {gestures: [G1-G3]}
"""


def test_cells_per_seed_and_shared_stages(tmp_path):
    path = tmp_path / "seeds.yaml"
    path.write_text(SUITE)
    _, plan = plan_suite(path, dry_run=True)
    untuned = [c for c in plan.cells if c.doc["experiment"] == "untuned"]
    tuned = [c for c in plan.cells if c.doc["experiment"] == "tuned"]
    assert len(untuned) == 2 * 3 and len(tuned) == 2 * 2
    for fold in ("B", "C"):
        same_fold = [c for c in untuned if c.doc["fold"] == fold]
        assert {c.doc["seed"] for c in same_fold} == {0, 1, 2}
        # a seed changes the head's fit (and so its score), not the untuned features
        assert len({c.upstream.extract for c in same_fold}) == 1
        assert len({c.upstream.fit for c in same_fold}) == 3
        assert len({c.score for c in same_fold}) == 3
        # tuning is seeded: one tuned encoder (and its features) per seed
        tuned_fold = [c for c in tuned if c.doc["fold"] == fold]
        assert len({c.upstream.tune for c in tuned_fold}) == 2
    # the features of one video are the same stage whatever the seed and fold
    assert len({c.upstream.extract for c in untuned}) == 1


def _result(fold: str, seed: int, acc: float) -> dict:
    cell = {"experiment": "e", "table": None, "protocol": "within-task", "encoder": "x",
            "encoder_label": None, "head": "mstcn++", "dataset": "synthetic", "task": "T",
            "fold": fold, "seed": seed, "axes": {}, "condition": "within-task/x"}
    return {"schema_version": 2, "cell": cell, "cell_key": f"{fold}{seed}",
            "metrics": {"pooled": {"acc": acc}}}


def test_tables_average_seeds_within_a_fold_then_over_folds(tmp_path):
    values = {("B", 0): 10.0, ("B", 1): 20.0, ("B", 2): 30.0, ("C", 0): 50.0, ("C", 1): 70.0,
              ("C", 2): 60.0}
    for (fold, seed), acc in values.items():
        out = tmp_path / "results" / fold / str(seed)
        out.mkdir(parents=True)
        (out / "result.json").write_text(json.dumps(_result(fold, seed, acc)))
    (table,) = build_tables(load_report_results(tmp_path))
    cell = table.rows[0].cells["T/acc"]
    assert cell.values == (20.0, 60.0) and cell.n_seeds == (3, 3)
    assert cell.mean == pytest.approx(40.0)
    assert cell.std == pytest.approx(np.std([20.0, 60.0], ddof=1))  # not over 6 values
    assert "over n=2 folds; seeds averaged within each fold (3 seeds)" in render([table],
                                                                                 "markdown")


def test_the_demo_runs_one_experiment_with_two_seeds():
    from pathlib import Path

    from gesturebench.suite import load_suite

    suite = load_suite(Path(__file__).resolve().parents[1] / "suites" / "demo.yaml")
    seeded = {e.name: e.seeds for e in suite.config.experiments if e.seeds is not None}
    assert seeded.get("table3-no-gestures") == [0, 1]
