"""Tuning pools and gesture subsets as the paper's code built them (issue: Knot Tying's 5- and
10-gesture encoders must not collapse onto one tuning set).

The fixture is a JIGSAWS-layout tree with three tasks; suites evaluate Knot Tying and Suturing
only, so Needle Passing is on disk for the tuning pool alone, as in the paper's setting.
"""

from __future__ import annotations

import contextlib
import io
import json
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gesturebench import create_protocol
from gesturebench.cli import main
from gesturebench.data.clips import compact_timeline, make_tuning_data, tuning_set_hash
from gesturebench.errors import GestureBenchError
from gesturebench.interfaces import UNLABELED
from gesturebench_jigsaws.catalogue import jigsaws_catalogue, rarp45_catalogue

ROOT = Path(__file__).resolve().parents[1]
TASKS = ["Knot_Tying", "Suturing"]
G1_5 = tuple(f"G{i}" for i in range(1, 6))
G1_10 = tuple(f"G{i}" for i in range(1, 11))


@pytest.fixture(scope="module")
def root(pooled_jigsaws_root: Path) -> Path:
    return pooled_jigsaws_root


@pytest.fixture(scope="module")
def ds(pooled_jigsaws):
    return pooled_jigsaws


def plans(ds, protocol, task, **options):
    return create_protocol(protocol).plan(ds, tasks=[task], folds=None, tunes=True,
                                          options=options)


def test_needle_passing_is_pooled_but_not_served(ds):
    assert set(ds.tasks) == set(TASKS)
    assert {v.task for v in ds.videos()} == set(TASKS)
    assert {v.task for v in ds.pool_videos()} == {*TASKS, "Needle_Passing"}
    (p,) = plans(ds, "within-task", "Knot_Tying", tuning_tasks="all")[:1]
    assert any(v.startswith("Needle_Passing_") for v in p.tuning.video_ids)
    (q,) = plans(ds, "within-task", "Knot_Tying")[:1]  # target: today's behaviour
    assert {ds.video(v).task for v in q.tuning.video_ids} == {"Knot_Tying"}


def test_keep_labels_map_onto_each_datasets_numbering(ds):
    assert ds.keep_labels(6) == G1_5 and ds.keep_labels(11) == G1_10
    assert jigsaws_catalogue().keep_labels(16) == tuple(f"G{i}" for i in range(1, 16))
    assert rarp45_catalogue().keep_labels(3) == ("G1", "G2")  # 0 is "Other": unlabeled
    assert rarp45_catalogue().keep_labels(6) == ("G1", "G2", "G3", "G4", "G5")
    with pytest.raises(GestureBenchError, match="keeps no gesture"):
        ds.keep_labels(1)
    # past the last label number keeps everything: a typo (111 for 11), refused on data and
    # catalogues alike, with the largest useful number
    for dataset, k, last in ((ds, 111, 16), (jigsaws_catalogue(), 17, 16),
                             (rarp45_catalogue(), 9, 8)):
        assert len(dataset.keep_labels(last)) == len(dataset.full_vocabulary().ids)
        with pytest.raises(GestureBenchError, match=f"keep_labels {k} is past every label "
                                                    f"number .*keep_labels {last} keeps every"):
            dataset.keep_labels(k)


def test_a_subset_is_never_cut_down_to_one_tasks_vocabulary(ds):
    for p in plans(ds, "zero-shot", "Knot_Tying", keep_labels=6, tuning_tasks="all"):
        assert p.tuning.gestures == G1_5  # every pooled task has G1-G5 frames
        assert p.unseen == ("G11", "G12", "G13", "G14", "G15")  # vocabulary minus subset
        assert p.axes["gestures"] == list(G1_5) and p.axes["keep_labels"] == 6
    (su,) = plans(ds, "zero-shot", "Suturing", gestures="G1-G10", tuning_tasks="all")[:1]
    assert su.unseen == ("G11",)
    # the old collapse, kept on purpose for tuning_tasks: target
    for p in plans(ds, "zero-shot", "Knot_Tying", gestures="G1-G10"):
        assert p.tuning.gestures == ("G1",)


def tuning_hashes(ds, task, tuning_tasks):
    """fold → {(subset, label_text): hash of the tuning set it would train on}."""
    out: dict[str, dict[tuple[int, str], str]] = {}
    for keep in (6, 11):
        for text in ("description", "index"):
            for p in plans(ds, "zero-shot", task, keep_labels=keep, label_text=text,
                           tuning_tasks=tuning_tasks):
                data = make_tuning_data(ds, p.tuning, size=8, strides=(4,))
                out.setdefault(p.fold.name, {})[(keep, text)] = tuning_set_hash(data)
    return out


def test_knot_tying_5_and_10_gestures_tune_on_four_different_sets_per_fold(ds):
    hashes = tuning_hashes(ds, "Knot_Tying", "all")
    assert sorted(hashes) == ["B", "C", "D", "E"]
    for fold, by_condition in hashes.items():
        assert len(by_condition) == 4 and len(set(by_condition.values())) == 4, fold
    # with only Knot Tying pooled, 5 and 10 gestures select the same frames (G1)
    collapsed = tuning_hashes(ds, "Knot_Tying", "target")
    for by_condition in collapsed.values():
        assert by_condition[(6, "index")] == by_condition[(11, "index")]


def test_subset_frames_come_from_every_pooled_task_and_the_timeline_is_compacted(ds):
    (p,) = plans(ds, "zero-shot", "Knot_Tying", gestures="G1-G5", tuning_tasks="all")[:1]
    data = make_tuning_data(ds, p.tuning, frames=4, strides=(4,), size=8)
    full = data.full_vocabulary
    seen_by_task: dict[str, set[str]] = {}
    for clip in data.clips:
        task = ds.video(clip.video_id).task
        ids = {full.gestures[v].id for v in clip.labels if v != UNLABELED}
        assert ids <= set(G1_5), clip
        seen_by_task.setdefault(task, set()).update(ids)
    assert seen_by_task["Suturing"] >= {"G2", "G3", "G5"}
    assert seen_by_task["Needle_Passing"] >= {"G2", "G3"}
    # windows run over the kept frames as if contiguous: sampled positions, mapped back
    vid = next(v for v in p.tuning.video_ids if v.startswith("Suturing_"))
    labels = ds.labels(ds.video(vid))
    local = ds.vocabulary("Suturing")
    keep = {local.index(g) for g in G1_5}
    kept = compact_timeline(labels, keep)
    assert set(labels[kept].tolist()) <= keep | {UNLABELED}
    assert np.isin(labels, list(keep) + [UNLABELED]).sum() == kept.size
    starts = [c.frames[0] for c in data.clips if c.video_id == vid]
    assert starts == [int(kept[i]) for i in range(0, kept.size, 4 * 4)]


def test_fold_users_never_tune_on_a_test_users_video(ds):
    for task in TASKS:
        for protocol, options in (("within-task", {}), ("zero-shot", {"keep_labels": 6})):
            for p in plans(ds, protocol, task, tuning_tasks="all", **options):
                test_users = {ds.video(v).user for v in p.fold.test}
                users = {ds.video(v).user for v in p.tuning.video_ids}
                assert not users & test_users, (task, p.fold.name)
                assert {ds.video(v).task for v in p.tuning.video_ids} == {
                    *TASKS, "Needle_Passing"}
        for p in plans(ds, "cross-task", task):  # the source task's videos, same rule
            test_users = {ds.video(v).user for v in p.fold.test}
            assert not {ds.video(v).user for v in p.tuning.video_ids} & test_users


def codes_tuning_set(root: Path, task: str, test_user: str) -> set[str]:
    """The paper code's rule, recomputed from the files: every transcription under the
    root (a recursive glob), minus the clips whose user is the test user and whose task
    is the evaluated one (``list_for_val``)."""
    out = set()
    for path in root.glob("**/transcriptions/*.txt"):
        m = re.fullmatch(r"(?P<task>[A-Za-z_]+?)_(?P<user>[A-Z])\d{3}", path.stem)
        assert m is not None, path
        if not (m["user"] == test_user and m["task"] == task):
            out.add(path.stem)
    return out


def test_paper_users_use_exactly_the_codes_set(ds, root):
    for task in TASKS:
        folds = plans(ds, "zero-shot", task, keep_labels=11, tuning_users="paper",
                      tuning_tasks="all")
        assert len(folds) == 4
        for p in folds:
            assert set(p.tuning.video_ids) == codes_tuning_set(root, task, p.fold.name)
            assert not set(p.tuning.video_ids) & set(p.fold.test)


def test_cross_task_tunes_on_the_source_task_only(ds):
    for p in plans(ds, "cross-task", "Suturing", source_task="Knot_Tying"):
        assert {ds.video(v).task for v in p.tuning.video_ids} == {"Knot_Tying"}
    with pytest.raises(GestureBenchError, match="source task"):
        plans(ds, "cross-task", "Suturing", source_task="Knot_Tying", tuning_tasks="all")


SUITE = """\
name: pools
dataset: {{name: jigsaws, root: "{root}", tasks: [Knot_Tying, Suturing],
          cache_root: "{cache}"}}
folds: all
head: {{name: mstcn++, epochs: 1, num_f_maps: 8, num_layers_pg: 3, num_layers_r: 2, num_r: 1}}
experiments:
  - name: zs
    protocol: zero-shot
    tasks: [Knot_Tying]
    encoders: [{{name: bridge-prompt-vit-b16, weights: random, preset: tiny, epochs: 1}}]
    options: {{tuning_tasks: {tuning_tasks}}}
    grid: {{keep_labels: [6, 11], label_text: [description, index]}}
"""


def dry_run(tmp_path: Path, root: Path, tuning_tasks: str, *, json_out: bool = True) -> Any:
    suite = tmp_path / f"suite-{tuning_tasks}.yaml"
    suite.write_text(SUITE.format(root=root, cache=root.parent / "cache",
                                  tuning_tasks=tuning_tasks))
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["run", str(suite), "--dry-run", "--cache", str(tmp_path / "c"),
                     *(["--json"] if json_out else [])]) == 0
    return json.loads(buf.getvalue()) if json_out else buf.getvalue()


def test_dry_run_lists_each_cells_stage_keys_and_shared_tuning(tmp_path, root):
    doc = dry_run(tmp_path, root, "all")
    cells = doc["cells"]
    assert len(cells) == 4 * 4  # 2 subsets x 2 label texts x 4 folds
    for cell in cells:
        assert set(cell) == {"cell", "stages"}
        assert set(cell["stages"]) == {"tune", "extract", "fit", "score"}
        assert all(isinstance(cell["stages"][k], str) for k in ("tune", "extract", "fit",
                                                                 "score"))
    by_fold: dict[str, set[str]] = {}
    for cell in cells:
        by_fold.setdefault(cell["cell"].split("/")[-2], set()).add(cell["stages"]["tune"])
    assert {fold: len(keys) for fold, keys in by_fold.items()} == dict.fromkeys("BCDE", 4)
    assert doc["warnings"] == [] and doc["shared_tune"] == []
    # with Knot Tying alone pooled, 5 and 10 gestures share one tune stage: shown, and warned
    target = dry_run(tmp_path, root, "target")
    shared = target["shared_tune"]
    assert len(shared) == 2 * 4  # per label text and fold
    assert all(len(s["conditions"]) == 2 for s in shared)
    assert any("gestures=G1-G5/keep_labels=6" in c for s in shared for c in s["conditions"])
    assert len(target["warnings"]) == 2 and "tune on the same data for Knot_Tying" in \
        target["warnings"][0]
    text = dry_run(tmp_path, root, "target", json_out=False)
    assert "shared tune stages" in text and "tune on the same data" in text


def test_paper_suite_tunes_knot_tying_subsets_on_four_data_sets_per_fold(tmp_path, root, ds,
                                                                        monkeypatch, capsys):
    """suites/paper.yaml itself, on the three-task fixture: its Table 3 subsets (keep_labels 6
    and 11, descriptions and indices) plan four tune stages per Knot Tying fold, and the four
    tuning sets those stages would train on hash differently."""
    from gesturebench.suite.model import grid_points, load_suite

    monkeypatch.setenv("JIGSAWS_ROOT", str(root))
    monkeypatch.setenv("GESTUREBENCH_OFFLINE", "1")
    paper = ROOT / "suites" / "paper.yaml"
    assert main(["run", str(paper), "--dry-run", "--json", "--only", "table3-gesture-subsets",
                 "--cache", str(tmp_path / "c")]) == 0
    cells = json.loads(capsys.readouterr().out)["cells"]
    tunes: dict[str, set[str]] = {}
    for cell in cells:
        if "/Knot_Tying/" in cell["cell"]:
            tunes.setdefault(cell["cell"].split("/")[-2], set()).add(cell["stages"]["tune"])
    assert {fold: len(keys) for fold, keys in tunes.items()} == dict.fromkeys("BCDE", 4)
    exp = next(e for _, e in load_suite(paper, strict_env=False).experiments()
               if e.name == "table3-gesture-subsets")
    hashes: dict[str, set[str]] = {}
    for point in grid_points(exp):
        for p in plans(ds, exp.protocol, "Knot_Tying", **point):
            data = make_tuning_data(ds, p.tuning, size=8, strides=(4,))
            hashes.setdefault(p.fold.name, set()).add(tuning_set_hash(data))
    assert {fold: len(h) for fold, h in hashes.items()} == dict.fromkeys("BCDE", 4)
