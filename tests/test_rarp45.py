"""The RARP-45 loader on fixture trees in the public release layout."""

from __future__ import annotations

import json

import pytest
from data_fixtures import rarp_video_dir, write_rarp, write_video

import gesturebench
from gesturebench.cli import main
from gesturebench.errors import DataError, GestureBenchError
from gesturebench.interfaces import UNLABELED, split_hash
from gesturebench_jigsaws.layouts import find_rarp45_videos
from gesturebench_jigsaws.rarp45 import Rarp45Dataset

SEGS = "0 10 1\n10 20 0\n20 30 3 \n\n"


@pytest.fixture(scope="module")
def tree(tmp_path_factory):
    root = tmp_path_factory.mktemp("rarp")
    write_rarp(root, [("train", "Log_A", 30, SEGS), ("train", "Log_B", 30, "0 30 7\n"),
                      ("test", "Log_C", 30, "5 30 2\n"), ("train", "Log_X", 30, None)])
    write_rarp(root, [("test", "Log_D", 30, "0 32 4\n")], fps=30.0, inner=False)  # no inner dir
    return root


@pytest.fixture(scope="module")
def ds(tree, tmp_path_factory):
    return Rarp45Dataset(tree, cache_root=tmp_path_factory.mktemp("cache"))


def test_layout_search(tree):
    found = {f.id: f.split for f in find_rarp45_videos(tree)}
    assert found == {"Log_A": "train", "Log_B": "train", "Log_X": "train", "Log_C": "test",
                     "Log_D": "test"}


def test_videos_and_labels(ds):
    assert [v.id for v in ds.videos()] == ["Log_A", "Log_B", "Log_C", "Log_D"]
    assert ds.tasks == ("RARP",)
    a = ds.video("Log_A")
    assert (a.task, a.fps, a.n_frames) == ("RARP", 60.0, 30)
    labels = ds.labels(a)
    assert labels[:10].tolist() == [0] * 10  # id 1 -> G1 -> label value 0
    assert (labels[10:20] == UNLABELED).all()  # id 0, "Other"
    assert labels[20:].tolist() == [2] * 10  # id 3 -> G3
    assert [(s.start, s.end, s.label) for s in ds.segments(a)] == [(0, 10, "G1"), (20, 30, "G3")]
    assert (ds.labels(ds.video("Log_C"))[:5] == UNLABELED).all()


def test_warnings(ds, tree):
    w = "\n".join(ds.warnings)
    assert "Log_X" in w and "no segments file" in w
    assert "container says 30 fps, RARP-45 is 60" in w
    seg = rarp_video_dir(tree, "test", "Log_D", inner=False) / \
        "EndoscopeImageMemory_0_sync.segments.txt"
    assert f"{seg}:1" in w and "clamped" in w
    assert ds.video("Log_D").fps == 30.0


def test_vocabulary(ds):
    vocab = ds.vocabulary("RARP")
    assert vocab.ids == tuple(f"G{i}" for i in range(1, 8))
    assert vocab.gestures[2].description == "pushing the needle through the tissue"
    assert vocab.gestures[6].description == "returning/dropping the needle"
    assert vocab.gestures[2].index_text == "Gesture 3"
    assert ds.full_vocabulary() == vocab
    assert ds.default_strides == (6, 15, 30)
    with pytest.raises(GestureBenchError):
        ds.vocabulary("Suturing")


def test_official_fold(ds):
    (fold,) = ds.folds("RARP")
    assert fold.name == "official" and fold.scheme == "official"
    assert fold.train == ("Log_A", "Log_B") and fold.test == ("Log_C", "Log_D")
    assert fold.split_hash == split_hash("RARP", ["Log_B", "Log_A"], ["Log_D", "Log_C"])
    assert fold.to_json()["split_hash"] == fold.split_hash


def test_explicit_fold(tree, tmp_path):
    ds = Rarp45Dataset(tree, test_videos=["Log_B"], cache_root=tmp_path)
    (fold,) = ds.folds("RARP")
    assert fold.name == "explicit" and fold.test == ("Log_B",)
    assert fold.train == ("Log_A", "Log_C", "Log_D")
    assert ds.folds("RARP", scheme="official")[0].test == ("Log_C", "Log_D")
    assert ds.config()["test_videos"] == ["Log_B"]
    with pytest.raises(GestureBenchError, match="test_videos not found: Log_Z"):
        Rarp45Dataset(tree, test_videos="Log_Z", cache_root=tmp_path).videos()
    with pytest.raises(GestureBenchError, match="needs test_videos"):
        Rarp45Dataset(tree, cache_root=tmp_path).folds("RARP", scheme="explicit")


def test_root_may_be_a_split_folder(tree, tmp_path):
    ds = Rarp45Dataset(tree / "RARP-45_train", cache_root=tmp_path)
    assert [v.id for v in ds.videos()] == ["Log_A", "Log_B"]
    assert ds.folds("RARP") == []  # no test folder: no fold, with a warning
    assert any("no test video" in w for w in ds.warnings)


def test_registered_contract_and_inspect(tree, tmp_path, capsys):
    ds = gesturebench.create_dataset("rarp45", root=tree, cache_root=tmp_path)
    from gesturebench.testing import check_dataset_contract

    check_dataset_contract(ds)
    assert main(["data", "inspect", "--dataset", "rarp45", "--root", str(tree), "--set",
                 f"cache_root={tmp_path}", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    a = {v["id"]: v for v in doc["videos"]}["Log_A"]
    assert a["segments"] == [[0, 10, "G1"], [20, 30, "G3"]] and a["fps"] == 60.0
    assert doc["folds"][0]["name"] == "official" and doc["folds"][0]["test"] == ["Log_C", "Log_D"]
    assert len(doc["vocabulary"]) == 7


@pytest.mark.parametrize(("options", "match"), [
    ({"test_video": ["Log_A"]}, "unknown option 'test_video' \\(did you mean 'test_videos'"),
    ({"unlabeled": "other"}, "unlabeled must be one of"),
    ({"test_videos": []}, "test_videos is empty"),
])
def test_bad_options(tree, options, match):
    with pytest.raises(GestureBenchError, match=match):
        Rarp45Dataset(tree, **options)


def test_missing_layout(tmp_path):
    with pytest.raises(DataError, match="no RARP-45_train or RARP-45_test folder"):
        Rarp45Dataset(tmp_path)


@pytest.mark.parametrize(("text", "line", "match"), [
    ("0 10 8\n", 1, "unknown gesture id 8"),
    ("0 10 G1\n", 1, "gesture id 'G1' is not an integer"),
    ("0 10\n", 1, "expected 'start end id'"),
    ("0 10 1\n10 10 2\n", 2, "end frame 10 is not after start frame 10"),
    ("-1 10 1\n", 1, "start frame -1 < 0"),
    ("0 10 1\n5 15 0\n", 2, "overlaps the segment on line 1"),
    ("0 10 1\n10 40 2\n", 2, "ends at frame 40 but the video has only 20 decodable frames"),
])
def test_segment_errors(tmp_path, text, line, match):
    write_rarp(tmp_path, [("train", "Log_A", 20, text)])
    seg = rarp_video_dir(tmp_path, "train", "Log_A") / "EndoscopeImageMemory_0_sync.segments.txt"
    with pytest.raises(DataError, match=match) as err:
        Rarp45Dataset(tmp_path, cache_root=tmp_path / "c").videos()
    assert str(err.value).startswith(f"{seg}:{line}: ")


def test_a_one_frame_boundary_overlap_is_mended(tmp_path):
    write_rarp(tmp_path, [("train", "Log_A", 20, "0 10 1\n9 20 2\n")])
    ds = Rarp45Dataset(tmp_path, cache_root=tmp_path / "c")
    ids = ds.vocabulary(ds.tasks[0]).ids
    assert [ids[k] for k in ds.labels(ds.videos()[0])] == ["G1"] * 9 + ["G2"] * 11
    assert any("overlaps the segment on line 1 (G1) by 1 frame(s)" in w for w in ds.warnings)


def test_a_one_frame_overlap_with_other_keeps_the_gesture_around_it(tmp_path):
    """Id 0 (Other) written later over one frame of G1: that frame is unlabeled, G1 keeps
    the rest, and the warning names Other's frames as unlabeled, not as an empty label."""
    write_rarp(tmp_path, [("train", "Log_A", 20, "0 20 1\n0 1 0\n")])
    ds = Rarp45Dataset(tmp_path, cache_root=tmp_path / "c")
    ids = ds.vocabulary(ds.tasks[0]).ids
    labels = ds.labels(ds.videos()[0])
    assert labels[0] < 0 and [ids[k] for k in labels[1:]] == ["G1"] * 19
    assert any("segment unlabeled overlaps the segment on line 1 (G1) by 1 frame(s)" in w
               for w in ds.warnings)


def test_duplicate_video_ids(tmp_path):
    write_rarp(tmp_path, [("train", "Log_A", 5, "0 5 1\n"), ("test", "Log_A", 5, "0 5 1\n")])
    with pytest.raises(DataError, match="video id 'Log_A' is also used"):
        Rarp45Dataset(tmp_path, cache_root=tmp_path / "c").videos()


def test_nested_deeper_is_found(tmp_path):
    d = tmp_path / "RARP-45_train" / "train" / "Log_Q" / "extra" / "DVC"
    write_video(d / "EndoscopeImageMemory_0_sync.avi", 6, fps=60.0)
    (d / "EndoscopeImageMemory_0_sync.segments.txt").write_text("0 6 5\n")
    ds = Rarp45Dataset(tmp_path, cache_root=tmp_path / "c")
    assert [v.id for v in ds.videos()] == ["Log_Q"]


def test_both_cameras_of_a_recording_give_the_left_one(tmp_path):
    """The paper's code reads ``EndoscopeImageMemory_0_sync``; a folder that also holds the
    right camera is one video, not a clash of ids."""
    write_rarp(tmp_path, [("train", "Log_A", 20, "0 20 1\n"), ("test", "Log_B", 20, "0 20 2\n")])
    d = rarp_video_dir(tmp_path, "train", "Log_A")
    write_video(d / "EndoscopeImageMemory_1_sync.avi", 20)
    (d / "EndoscopeImageMemory_1_sync.segments.txt").write_text("0 20 3\n")
    ds = Rarp45Dataset(tmp_path, cache_root=tmp_path / "c")
    assert [(v.id, v.path.name) for v in ds.videos()] == [
        ("Log_A", "EndoscopeImageMemory_0_sync.avi"), ("Log_B", "EndoscopeImageMemory_0_sync.avi")]
    assert not any("EndoscopeImageMemory_1" in w for w in ds.warnings)


def test_files_that_fit_no_video_are_warned_not_dropped_silently(tmp_path):
    write_rarp(tmp_path, [("train", "Log_A", 20, "0 20 1\n"), ("test", "Log_B", 20, "0 20 2\n")])
    lone = rarp_video_dir(tmp_path, "train", "Log_C")
    lone.mkdir(parents=True)
    (lone / "EndoscopeImageMemory_0_sync.segments.txt").write_text("0 20 1\n")
    upper = rarp_video_dir(tmp_path, "train", "Log_D")
    write_video(upper / "EndoscopeImageMemory_0_sync.AVI", 20)
    plain = rarp_video_dir(tmp_path, "test", "Log_E")
    write_video(plain / "EndoscopeImageMemory_0.avi", 20)
    ds = Rarp45Dataset(tmp_path, cache_root=tmp_path / "c")
    assert [v.id for v in ds.videos()] == ["Log_A", "Log_B"]
    warned = "\n".join(ds.warnings)
    assert f"{lone / 'EndoscopeImageMemory_0_sync.segments.txt'}: a segments file without " \
           "its video" in warned
    assert f"{upper / 'EndoscopeImageMemory_0_sync.AVI'}: not named as a RARP-45 video" in warned
    assert f"{plain / 'EndoscopeImageMemory_0.avi'}: not named as a RARP-45 video" in warned


def test_a_linked_video_folder_is_followed(tmp_path):
    write_rarp(tmp_path / "a", [("train", "Log_A", 20, "0 20 1\n"), ("test", "Log_B", 20,
                                                                     "0 20 2\n")])
    write_rarp(tmp_path / "disk2", [("train", "Log_C", 20, "0 20 3\n")])
    (tmp_path / "a" / "RARP-45_train" / "train" / "Log_C").symlink_to(
        tmp_path / "disk2" / "RARP-45_train" / "train" / "Log_C", target_is_directory=True)
    ds = Rarp45Dataset(tmp_path / "a", cache_root=tmp_path / "c")
    assert {v.id: ds.split_of(v) for v in ds.videos()} == {"Log_A": "train", "Log_B": "test",
                                                           "Log_C": "train"}


@pytest.mark.parametrize(("text", "message"), [
    ("", r":1: empty segments file"),
    ("\n  \n", r":1: empty segments file"),
    ("0 10 0\n10 20 0\n", r": every segment is unlabeled \(id 0\)"),
    ("40 44 1\n", r": no segment within the video's 20 decodable frames"),
])
def test_a_segments_file_with_nothing_to_learn_is_named(tmp_path, text, message):
    """Not the video: its label file is what holds no gesture."""
    write_rarp(tmp_path, [("train", "Log_A", 20, text)])
    seg = rarp_video_dir(tmp_path, "train", "Log_A") / "EndoscopeImageMemory_0_sync.segments.txt"
    with pytest.raises(DataError, match=rf"^{seg}{message}"):
        Rarp45Dataset(tmp_path, tolerance=30, cache_root=tmp_path / "c").videos()
