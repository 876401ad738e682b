"""Clip sampling: windows, logical removal of gesture subsets, fold users, decoding."""

from __future__ import annotations

import numpy as np
import pytest
from data_fixtures import decoded_index, write_jigsaws, write_rarp

from gesturebench.data.clips import make_tuning_data, sample_clips
from gesturebench.data.video import read_frames
from gesturebench.errors import GestureBenchError
from gesturebench.interfaces import UNLABELED, TuningPlan
from gesturebench_jigsaws.jigsaws import JigsawsDataset
from gesturebench_jigsaws.rarp45 import Rarp45Dataset

U = UNLABELED


def test_windows_are_non_overlapping_and_clamped():
    labels = {"v": np.array([U] * 2 + [0] * 10 + [1] * 8)}  # 20 frames
    clips = sample_clips(labels, frames=4, strides=(2, 3))
    by_stride = {ds: [c.frames for c in clips if c.stride == ds] for ds in (2, 3)}
    assert by_stride[2] == [(0, 2, 4, 6), (8, 10, 12, 14), (16, 18, 19, 19)]  # start every 8
    assert by_stride[3] == [(0, 3, 6, 9), (12, 15, 18, 19)]  # start every 12, clamped at 19
    first = clips[0]
    assert first.video_id == "v" and first.labels == (U, 0, 0, 0)


def test_subset_is_removed_logically():
    # frames 0-9 gesture 0, 10-19 gesture 1 (excluded), 20-29 gesture 0, 30-31 unlabeled
    labels = np.array([0] * 10 + [1] * 10 + [0] * 10 + [U] * 2)
    clips = sample_clips({"v": labels}, frames=4, strides=(2,), keep={0})
    assert [c.frames for c in clips] == [(0, 2, 4, 6), (8, 20, 22, 24), (26, 28, 30, 31)]
    for c in clips:  # original frame indices, never an excluded frame
        assert all(labels[f] != 1 for f in c.frames)
        assert c.labels == tuple(int(labels[f]) for f in c.frames)
    assert clips[-1].labels == (0, 0, U, U)  # unlabeled frames are always kept


def test_all_kept_or_nothing_kept():
    labels = {"a": np.array([1, 1, 1]), "b": np.array([2, 2])}
    assert [c.video_id for c in sample_clips(labels, frames=2, strides=(1,))] == ["a", "a", "b"]
    assert [c.video_id for c in sample_clips(labels, frames=2, strides=(1,), keep={2})] == ["b"]
    with pytest.raises(ValueError):
        sample_clips(labels, frames=0)
    with pytest.raises(ValueError):
        sample_clips(labels, strides=(0,))


# ---- make_tuning_data on a JIGSAWS fixture ------------------------------------------------

TEXT = "1 8 G1\n9 16 G2\n17 24 G3\n25 30 G5\n"


@pytest.fixture(scope="module")
def ds(tmp_path_factory):
    root = tmp_path_factory.mktemp("clips")
    write_jigsaws(root, [("Suturing", u, "001", 34, TEXT) for u in "BCD"]
                  + [("Knot_Tying", "B", "001", 30, "1 30 G12\n")])
    return JigsawsDataset(root, cache_root=tmp_path_factory.mktemp("cache"))


def test_tuning_data_honours_fold_users_and_subset(ds):
    fold = {f.name: f for f in ds.folds("Suturing")}["C"]
    plan = TuningPlan("Suturing", fold.train, ("G1", "G3"), "index", held_out=fold.test)
    data = make_tuning_data(ds, plan, frames=4, strides=(2,), size=16, seed=5)
    assert data.video_ids == ("Suturing_B001", "Suturing_D001")
    assert {c.video_id for c in data.clips} == {"Suturing_B001", "Suturing_D001"}
    assert data.vocabulary.ids == ("G1", "G3")
    assert data.full_vocabulary.ids == ("G1", "G2", "G3", "G5")
    allowed = {data.full_vocabulary.index("G1"), data.full_vocabulary.index("G3"), U}
    assert all(set(c.labels) <= allowed for c in data.clips)
    assert {U, 0, 2} <= {label for c in data.clips for label in c.labels}
    assert data.split_hash == plan.split_hash and data.label_text == "index"
    assert data.seed == 5 and data.dataset == "jigsaws" and data.task == "Suturing"
    # frames of G2 (8-15) and G5 (24-29) are skipped: kept = 0-7, 16-23, 30-33
    assert data.clips[0].frames == (0, 2, 4, 6) and data.clips[1].frames == (16, 18, 20, 22)
    clip = data.clips[1]
    frames = data.read_clip(clip)
    assert frames.shape == (4, 16, 16, 3) and frames.dtype == np.uint8
    assert [decoded_index(f) for f in frames] == list(clip.frames)
    assert np.array_equal(data.read_clip(clip, 8),
                          read_frames(ds.video(clip.video_id).path, clip.frames, 8))


def test_all_gestures_and_default_strides(ds):
    plan = TuningPlan("Suturing", ("Suturing_B001",), None)
    data = make_tuning_data(ds, plan, size=8)
    assert data.vocabulary == data.full_vocabulary == ds.vocabulary("Suturing")
    assert sorted({c.stride for c in data.clips}) == [4, 8, 16]
    assert data.meta["strides"] == [4, 8, 16] and data.meta["frames"] == 16
    assert all(len(c.frames) == 16 for c in data.clips)
    assert sum(data.meta["clips_per_stride"].values()) == len(data.clips)


def test_held_out_videos_are_refused(ds):
    plan = TuningPlan("Suturing", ("Suturing_B001", "Suturing_C001"), None,
                      held_out=("Suturing_C001",))
    with pytest.raises(GestureBenchError, match="uses held-out videos: Suturing_C001"):
        make_tuning_data(ds, plan, size=8)


def test_absent_gestures(ds):
    """A subset gesture that no pooled task has selects nothing: it is recorded, and a subset
    that selects nothing at all is an error."""
    data = make_tuning_data(ds, TuningPlan("Suturing", ("Suturing_B001",), ("G1", "G99")),
                            size=8)
    assert data.meta["absent_gestures"] == ["G99"]
    with pytest.raises(GestureBenchError, match="none of the tuning gestures"):
        make_tuning_data(ds, TuningPlan("Suturing", ("Suturing_B001",), ("G12",)), size=8)
    data = make_tuning_data(ds, TuningPlan("Suturing", ("Suturing_B001",), ("G1", "G9")),
                            size=8)
    assert data.vocabulary.ids == ("G1",) and data.meta["absent_gestures"] == ["G9"]


def test_videos_of_several_tasks_use_the_union_vocabulary(ds):
    plan = TuningPlan("Suturing", ("Suturing_B001", "Knot_Tying_B001"), None)
    data = make_tuning_data(ds, plan, frames=4, strides=(8,), size=8)
    assert data.full_vocabulary.ids == ("G1", "G2", "G3", "G5", "G12")
    knot = [c for c in data.clips if c.video_id == "Knot_Tying_B001"]
    assert knot and all(set(c.labels) == {data.full_vocabulary.index("G12")} for c in knot)


def test_rarp_default_strides(tmp_path):
    write_rarp(tmp_path, [("train", "Log_A", 40, "0 20 1\n20 40 3\n"),
                          ("test", "Log_B", 40, "0 40 2\n")])
    rarp = Rarp45Dataset(tmp_path, cache_root=tmp_path / "c")
    (fold,) = rarp.folds("RARP")
    data = make_tuning_data(rarp, TuningPlan("RARP", fold.train, ("G1",), held_out=fold.test),
                            frames=2, size=8)
    assert sorted({c.stride for c in data.clips}) == [6, 15, 30]
    assert all(set(c.frames) <= set(range(20)) for c in data.clips)  # G3 frames dropped
