"""Tune stages keyed by what they compute (issue 23): the encoder, its seed and the tuning set,
never the task or fold of the cell that asks. Knot Tying and Suturing of one fold tune on the
same pooled videos under ``tuning_tasks: all``, so they share one stage, and no shared tuned
encoder is ever served to a cell whose test videos (or, with ``tuning_users: fold``, test
users) it was tuned on.

The fixture is a JIGSAWS-layout tree with three tasks (Needle Passing pooled only).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from gesturebench.cache import Cache
from gesturebench.data.clips import make_tuning_data, tuning_set_hash
from gesturebench.errors import GestureBenchError
from gesturebench.runner import plan_suite
from gesturebench.stages.plan import check_tuning_leak
from gesturebench.stages.rekey import legacy_tunings, rekey_tunings
from gesturebench.stages.specs import Stage
from gesturebench.stages.work import StageWorker

TASKS = ["Knot_Tying", "Suturing"]

SUITE = """\
name: keys
dataset: {{name: jigsaws, root: "{root}", tasks: [Knot_Tying, Suturing],
          cache_root: "{cache}"}}
folds: all
head: {{name: mstcn++, epochs: 1, num_f_maps: 8, num_layers_pg: 3, num_layers_r: 2, num_r: 1}}
experiments:
  - name: within
    protocol: within-task
    options: {{tuning_tasks: all, tuning_users: fold}}
    encoders: [{{name: bridge-prompt-vit-b16, weights: random, preset: tiny, epochs: 1,
                label: BP}}]
  - name: subsets
    protocol: zero-shot
    options: {{tuning_tasks: all, tuning_users: fold}}
    encoders: [{{name: bridge-prompt-vit-b16, weights: random, preset: tiny, epochs: 1,
                label: BP}}]
    grid: {{gestures: [all, G1-G5]}}
"""


@pytest.fixture(scope="module")
def root(pooled_jigsaws_root: Path) -> Path:
    return pooled_jigsaws_root


@pytest.fixture(scope="module")
def ds(pooled_jigsaws):
    return pooled_jigsaws


def planned(tmp_path: Path, root: Path, only: str | None = None):
    suite = tmp_path / "keys.yaml"
    suite.write_text(SUITE.format(root=root, cache=root.parent / "cache"))
    return plan_suite(suite, dry_run=True, only=only)[1]


def tunes(plan) -> list[Stage]:
    return [s for s in plan.stages.values() if s.kind == "tune"]


def test_knot_tying_and_suturing_of_a_fold_share_one_tune_stage(tmp_path, root):
    plan = planned(tmp_path, root)
    folds = "BCDE"
    # within: one per fold; subsets: all gestures (the within-task tuning set) and G1-G5
    assert len(tunes(plan)) == len(folds) * 2
    by_fold: dict[str, set[str]] = {}
    for cell in plan.cells:
        by_fold.setdefault(cell.doc["fold"], set()).add(cell.upstream.tune)
    assert {f: len(t) for f, t in by_fold.items()} == dict.fromkeys(folds, 2)
    for stage in tunes(plan):
        served = {c.doc["task"] for c in plan.cells if c.upstream.tune == stage.id}
        assert served == set(TASKS)
        assert stage.spec.plan.task == "Knot_Tying+Needle_Passing+Suturing"
        assert stage.spec.plan.held_out == ()


def test_no_two_tune_stages_train_on_the_same_data(tmp_path, root, ds):
    """What each stage would train on, hashed from its clips and texts: all distinct (with the
    same encoder and seed), so no stage computes what another does."""
    seen = {}
    for stage in tunes(planned(tmp_path, root)):
        tp = stage.spec.plan
        data = make_tuning_data(ds, tp, size=8, seed=stage.spec.seed)
        ident = (stage.inputs["encoder"], stage.spec.seed, tuning_set_hash(data))
        assert ident not in seen, (stage.label, seen.get(ident))
        seen[ident] = stage.label
        assert data.task == tp.task  # the tuning set's tasks, never a cell's


def test_the_target_task_does_not_reach_the_key(tmp_path, root):
    """Planned for Knot Tying alone or for Suturing alone: the same tune stages, the same
    specs (what the tuning is given)."""
    kt, su = planned(tmp_path, root, "/Knot_Tying/"), planned(tmp_path, root, "/Suturing/")
    assert {s.id for s in tunes(kt)} == {s.id for s in tunes(su)}
    for stage in tunes(kt):
        other = su.stages[stage.id]
        assert stage.spec.plan == other.spec.plan
        assert "Knot_Tying/" not in json.dumps(stage.inputs)  # no fold name ("Task/B")


def test_a_shared_tuned_encoder_never_saw_its_cells_test_users(tmp_path, root, ds):
    plan = planned(tmp_path, root)
    for cell in plan.cells:
        tuned_on = plan.stages[cell.upstream.tune].spec.plan.video_ids
        test_users = {ds.video(v).user for v in cell.fold_plan.fold.test}
        assert test_users and not test_users & {ds.video(v).user for v in tuned_on}
        assert not set(tuned_on) & set(cell.fold_plan.fold.test)


def test_the_leak_check_refuses_test_videos():
    check_tuning_leak(["a", "b"], ["c"], "x")
    with pytest.raises(GestureBenchError, match="tuned on 1 of its test videos"):
        check_tuning_leak(["a", "b"], ["b", "c"], "x")


def test_the_score_stage_refuses_an_encoder_tuned_on_its_test_videos(tmp_path, root):
    """What the cache entry says it was tuned on is checked again where a cell is scored:
    an entry that does not match its key (a bug, a hand-copied cache) is refused."""
    plan = planned(tmp_path, root)
    cell = plan.cells[0]
    score = plan.stages[cell.score]
    assert score.spec.tunes == (cell.upstream.tune,)
    cache = Cache(tmp_path / "cache")
    with cache.writer("tuned", cell.upstream.tune,
                      {"video_ids": list(cell.fold_plan.fold.test)}) as d:
        (d / "weights.pt").write_bytes(b"x")
    with pytest.raises(GestureBenchError, match="refusing to use it"):
        StageWorker(str(cache.root))._score(score, score.spec, cache)


def test_tunings_cached_before_the_tuning_changed_are_never_re_keyed(tmp_path, root):
    """Old keys are looked for only while the tuning computes what it did then: at a later
    tune version, an entry under an old key is tuned again, never served under a new key."""
    from gesturebench.keys import LEGACY_TUNE_VERSION, STAGE_VERSIONS

    assert STAGE_VERSIONS["tune"] != LEGACY_TUNE_VERSION  # the tuning has changed since
    plan = planned(tmp_path, root)
    assert all(s.spec.rekey_from == () for s in tunes(plan))


def test_a_tuning_cached_under_its_old_key_is_re_keyed_not_rerun(tmp_path, root,
                                                                 monkeypatch):
    from gesturebench import keys

    # the code as it was when old keys were still computing the same tuning
    monkeypatch.setitem(keys.STAGE_VERSIONS, "tune", keys.LEGACY_TUNE_VERSION)
    plan = planned(tmp_path, root)
    stage = tunes(plan)[0]
    old = stage.spec.rekey_from
    assert len(old) == 2  # the Knot Tying cell's and the Suturing cell's old keys
    cache = Cache(tmp_path / "cache")
    p = stage.spec.plan
    with cache.writer("tuned", old[1], {"video_ids": list(p.video_ids), "held_out": ["x"],
                                        "label_text": p.label_text}) as d:
        (d / "weights.pt").write_bytes(b"tuned weights")
    wrong = tunes(plan)[1]  # an old entry that says it saw other videos is left alone
    with cache.writer("tuned", wrong.spec.rekey_from[0],
                      {"video_ids": ["other"], "label_text": p.label_text}) as d:
        (d / "weights.pt").write_bytes(b"other")
    assert [(s.id, k) for s, k in legacy_tunings(plan, cache)] == [(stage.id, old[1])]
    lines = rekey_tunings(plan, cache)
    assert len(lines) == 1 and "re-keyed tuned encoder" in lines[0]
    entry = cache.get("tuned", stage.id)
    assert entry is not None and (entry / "weights.pt").read_bytes() == b"tuned weights"
    meta = cache.meta("tuned", stage.id)
    assert meta["rekeyed_from"] == old[1] and "held_out" not in meta
    assert legacy_tunings(plan, cache) == [] and not cache.exists("tuned", wrong.id)
