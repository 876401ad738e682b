"""The JIGSAWS loader on fixture trees in the real release layout."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest
from data_fixtures import write_jigsaws, write_transcription, write_video

import gesturebench
from gesturebench.cli import main
from gesturebench.data import video as V
from gesturebench.errors import DataError, GestureBenchError
from gesturebench.interfaces import UNLABELED, split_hash
from gesturebench_jigsaws.jigsaws import JigsawsDataset

SUT = "3 10 G1   \n\n11 20 G2\n21 25 G10 \n26 30 G3\n\n"  # trailing spaces, blank lines
KNOT = "5 20 G12\n21 30 G13\n"


@pytest.fixture(scope="module")
def tree(tmp_path_factory):
    root = tmp_path_factory.mktemp("jigsaws")
    write_jigsaws(root, [
        ("Suturing", "B", "001", 32, SUT),
        ("Suturing", "B", "002", 32, SUT),
        ("Suturing", "C", "001", 32, SUT),
        ("Suturing", "D", "003", 32, "1 30 G1\n31 35 G5\n"),  # 35 > 32 frames by 3: clamp
        ("Suturing", "E", "001", 32, None),  # no transcription: skipped
        ("Knot_Tying", "B", "001", 30, KNOT),
        ("Knot_Tying", "C", "002", 30, KNOT),
        ("Needle_Passing", "B", "001", 30, "1 30 G1\n"),  # one user only: no fold
    ], captures=(1, 2))
    write_transcription(root, "Suturing", "F", "001", "1 10 G1\n")  # no video: skipped
    return root


@pytest.fixture(scope="module")
def ds(tree, tmp_path_factory):
    return JigsawsDataset(tree, cache_root=tmp_path_factory.mktemp("cache"))


def test_videos(ds, tree):
    ids = [v.id for v in ds.videos()]
    assert ids == ["Knot_Tying_B001", "Knot_Tying_C002", "Needle_Passing_B001",
                   "Suturing_B001", "Suturing_B002", "Suturing_C001", "Suturing_D003"]
    v = ds.video("Suturing_B002")
    assert (v.task, v.user, v.trial, v.fps, v.n_frames) == ("Suturing", "B", "002", 30.0, 32)
    assert v.path == tree / "Suturing" / "video" / "Suturing_B002_capture1.avi"
    assert ds.tasks == ("Suturing", "Knot_Tying", "Needle_Passing")


def test_labels_are_zero_based_half_open(ds):
    v = ds.video("Suturing_B001")
    vocab = ds.vocabulary("Suturing")
    assert vocab.ids == ("G1", "G2", "G3", "G5", "G10")  # by number, not by string
    labels = ds.labels(v)
    assert labels.dtype == np.int64 and labels.shape == (32,)
    assert (labels[:2] == UNLABELED).all()  # "3 10 G1" starts at 0-based frame 2
    assert (labels[2:10] == vocab.index("G1")).all()
    assert (labels[10:20] == vocab.index("G2")).all()
    assert (labels[20:25] == vocab.index("G10")).all()
    assert (labels[25:30] == vocab.index("G3")).all()
    assert (labels[30:] == UNLABELED).all()  # tail
    segs = [(s.start, s.end, s.label) for s in ds.segments(v)]
    assert segs == [(2, 10, "G1"), (10, 20, "G2"), (20, 25, "G10"), (25, 30, "G3")]
    labels[:] = 0
    assert ds.labels(v)[0] == UNLABELED  # callers get a copy


def test_clamp_within_tolerance_warns(ds, tree):
    v = ds.video("Suturing_D003")
    assert ds.segments(v)[-1].end == 32
    t = tree / "Suturing" / "transcriptions" / "Suturing_D003.txt"
    assert any(f"{t}:2" in w and "clamped" in w for w in ds.warnings)


def test_skips_are_warnings(ds, tree):
    w = "\n".join(ds.warnings)
    assert "Suturing_E001_capture1.avi: no transcription" in w
    assert "Suturing_F001.txt: transcription without a capture1 video" in w


def test_vocabularies(ds):
    assert ds.vocabulary("Knot_Tying").ids == ("G12", "G13")
    full = ds.full_vocabulary()
    assert len(full) == 15 and full.ids[0] == "G1" and full.ids[-1] == "G15"
    g = {x.id: x for x in full.gestures}
    assert g["G3"].description == "pushing needle through tissue"
    assert g["G3"].index_text == "Gesture 3" and g["G3"].text("index") == "Gesture 3"
    # JIGSAWS' G14, as the paper code's MS-TCN mapping.txt line "13 reaching_for_suture_with_right_hand"
    assert g["G14"].description == "reaching for suture with right hand"
    assert g["G14"].description != g["G1"].description
    assert full.lead_in == "Waiting and preparing for the surgery"
    assert full.tail == "Finishing the surgery"
    assert ds.vocabulary("Suturing").lead_in == full.lead_in
    with pytest.raises(GestureBenchError, match="no task"):
        ds.vocabulary("Peg_Transfer")


def test_g14_paper_reproduces_table_6s_copied_line(tree, tmp_path):
    """``g14_text: paper``: Table 6 printed G1's text for G14, so the two share one text."""
    ds = JigsawsDataset(tree, g14_text="paper", cache_root=tmp_path)
    g = {x.id: x for x in ds.full_vocabulary().gestures}
    assert g["G14"].description == g["G1"].description == "reaching for needle with right hand"
    assert g["G14"].index_text == "Gesture 14"
    assert ds.config()["g14_text"] == "paper"
    with pytest.raises(GestureBenchError, match="g14_text"):
        JigsawsDataset(tree, g14_text="typo", cache_root=tmp_path)


def test_louo_folds(ds):
    folds = ds.folds("Suturing")
    assert [f.name for f in folds] == ["B", "C", "D"]
    b = folds[0]
    assert b.scheme == "louo" and b.test == ("Suturing_B001", "Suturing_B002")
    assert b.train == ("Suturing_C001", "Suturing_D003")
    assert b.split_hash == split_hash("Suturing", b.train, b.test)
    assert [f.name for f in ds.folds("Knot_Tying")] == ["B", "C"]
    assert ds.folds("Needle_Passing") == []  # one user: no fold, never an empty side
    assert any("Needle_Passing has only louo group 'B'; no fold" in w for w in ds.warnings)
    assert all(f.train and f.test for t in ds.tasks for f in ds.folds(t))


def test_loso_folds(ds):
    folds = ds.folds("Suturing", scheme="loso")
    assert [f.name for f in folds] == ["1", "2", "3"]
    assert folds[0].test == ("Suturing_B001", "Suturing_C001")
    assert folds[0].scheme == "loso"
    with pytest.raises(GestureBenchError, match="unknown fold scheme"):
        ds.folds("Suturing", scheme="random")


def test_capture2_and_task_filter(tree, tmp_path):
    ds = JigsawsDataset(tree, tasks=["Knot_Tying"], capture=2, cache_root=tmp_path)
    assert ds.tasks == ("Knot_Tying",)
    assert [v.path.name for v in ds.videos()] == ["Knot_Tying_B001_capture2.avi",
                                                  "Knot_Tying_C002_capture2.avi"]
    assert JigsawsDataset(tree, tasks="Suturing,Knot_Tying", cache_root=tmp_path).tasks == \
        ("Suturing", "Knot_Tying")


def test_frame_counts_cached(tree, tmp_path, monkeypatch):
    JigsawsDataset(tree, cache_root=tmp_path).load()
    monkeypatch.setattr(V, "count_frames", lambda p: pytest.fail(f"counted {p} again"))
    again = JigsawsDataset(tree, cache_root=tmp_path)
    assert len(again.videos()) == 7


def test_config_hashes_contents_not_root(tree, ds, tmp_path):
    cfg = ds.config()
    assert cfg["name"] == "jigsaws" and cfg["capture"] == 1 and cfg["unlabeled"] == "drop"
    assert cfg["tasks"] == ["Suturing", "Knot_Tying", "Needle_Passing"]
    assert str(tree) not in json.dumps(cfg)
    copy = tmp_path / "copy"
    shutil.copytree(tree, copy)
    assert JigsawsDataset(copy, cache_root=tmp_path / "c").config() == cfg
    write_transcription(copy, "Knot_Tying", "B", "001", "5 20 G12\n21 29 G13\n")
    assert JigsawsDataset(copy, cache_root=tmp_path / "c").config()["transcripts"] != \
        cfg["transcripts"]
    assert JigsawsDataset(tree, unlabeled="class", cache_root=tmp_path).config()["unlabeled"] \
        == "class"


def test_registered_and_contract(tree, tmp_path):
    ds = gesturebench.create_dataset("jigsaws", root=str(tree), cache_root=tmp_path,
                                     tasks=["Suturing", "Knot_Tying"])
    assert isinstance(ds, JigsawsDataset)
    from gesturebench.testing import check_dataset_contract

    check_dataset_contract(ds)


def test_plugin_import_is_light():
    code = ("import sys, gesturebench_jigsaws; "
            "heavy = [m for m in ('cv2', 'torch', 'open_clip') if m in sys.modules]; "
            "assert not heavy, heavy")
    subprocess.run([sys.executable, "-c", code], check=True)


# ---- options ------------------------------------------------------------------------------


@pytest.mark.parametrize(("options", "match"), [
    ({"captur": 2}, "unknown option 'captur' \\(did you mean 'capture'\\?\\)"),
    ({"unlabeled": "keep"}, "unlabeled must be one of drop, class"),
    ({"capture": 3}, "capture must be 1 or 2"),
    ({"tolerance": -1}, "tolerance must be >= 0"),
    ({"tolerance": "x"}, "tolerance must be an integer"),
    ({"tasks": ["Suturing", "Peg_Transfer"]}, "unknown task 'Peg_Transfer'"),
])
def test_bad_options(tree, options, match):
    with pytest.raises(GestureBenchError, match=match):
        JigsawsDataset(tree, **options)


def test_missing_root_and_task(tmp_path):
    with pytest.raises(DataError, match="is not a directory"):
        JigsawsDataset(tmp_path / "nope")
    with pytest.raises(DataError, match="no task folder"):
        JigsawsDataset(tmp_path)
    write_jigsaws(tmp_path, [("Suturing", "B", "001", 10, "1 10 G1\n")])
    with pytest.raises(DataError, match="Knot_Tying requested"):
        JigsawsDataset(tmp_path, tasks=["Knot_Tying"])


def test_no_usable_video(tmp_path):
    write_jigsaws(tmp_path, [("Suturing", "B", "001", 10, None)])
    with pytest.raises(DataError, match="no usable video"):
        JigsawsDataset(tmp_path, cache_root=tmp_path / "c").videos()


# ---- every malformed-transcription case names file:line -----------------------------------


@pytest.mark.parametrize(("text", "line", "match"), [
    ("1 10 G1\n5 12 G2\n", 2, "overlaps the segment on line 1"),
    ("1 10 G1\n\n11 12 G16\n", 3, "unknown gesture label 'G16'"),
    ("1 10 SIL\n", 1, "unknown gesture label 'SIL'"),
    ("1 10\n", 1, "expected 'start end Gk'"),
    ("1 10 G1 extra\n", 1, "expected 'start end Gk'"),
    ("1 ten G1\n", 1, "end 'ten' is not an integer"),
    ("0 10 G1\n", 1, "start frame 0 < 1"),
    ("1 5 G1\n9 7 G2\n", 2, "end frame 7 is before start frame 9"),
    ("1 10 G1\n11 31 G2\n", 2, "ends at frame 31 but the video has only 20 decodable frames"),
])
def test_transcription_errors(tmp_path, text, line, match):
    write_jigsaws(tmp_path, [("Suturing", "B", "001", 20, text)])
    path = tmp_path / "Suturing" / "transcriptions" / "Suturing_B001.txt"
    with pytest.raises(DataError, match=match) as err:
        JigsawsDataset(tmp_path, tolerance=5, cache_root=tmp_path / "c").videos()
    assert str(err.value).startswith(f"{path}:{line}: ")


def test_a_one_frame_boundary_overlap_is_mended_with_a_warning(tmp_path):
    """``1 10 G1`` then ``10 20 G2`` (an inclusive end read as exclusive): frame 10 is G2's,
    as in the paper's code, where the later line overwrites; two frames shared are an error."""
    write_jigsaws(tmp_path, [("Suturing", "B", "001", 20, "1 10 G1\n10 20 G2\n")])
    ds = JigsawsDataset(tmp_path, cache_root=tmp_path / "c")
    video = ds.videos()[0]
    ids = ds.vocabulary("Suturing").ids
    assert [ids[k] for k in ds.labels(video)] == ["G1"] * 9 + ["G2"] * 11
    path = tmp_path / "Suturing" / "transcriptions" / "Suturing_B001.txt"
    assert any(w.startswith(f"{path}:2: segment G2 overlaps the segment on line 1 (G1) by 1 "
                            "frame(s)") for w in ds.warnings)
    write_jigsaws(tmp_path, [("Suturing", "B", "001", 20, "1 10 G1\n9 20 G2\n")])
    with pytest.raises(DataError, match=r":2: segment G2 overlaps .* by 2 frame\(s\)$"):
        JigsawsDataset(tmp_path, cache_root=tmp_path / "c").videos()


@pytest.mark.parametrize(("text", "labels"), [
    # a one-frame segment at the start of a longer one: only that frame changes hands
    ("1 20 G1\n1 1 G2\n", ["G2"] + ["G1"] * 19),
    # ... read first: the later line (G1) keeps the frame, G2 has none left
    ("1 1 G2\n1 20 G1\n", ["G1"] * 20),
    # one frame inside a longer segment: the longer one keeps both sides
    ("1 20 G1\n8 8 G3\n", ["G1"] * 7 + ["G3"] + ["G1"] * 12),
    # the boundary written the other way round: the earlier line loses nothing it keeps alone
    ("10 20 G2\n1 10 G1\n", ["G1"] * 10 + ["G2"] * 10),
    # a one-frame boundary at each end of one segment
    ("1 10 G1\n10 15 G2\n15 20 G3\n", ["G1"] * 9 + ["G2"] * 5 + ["G3"] * 6),
])
def test_every_one_frame_overlap_is_mended_as_the_later_line_overwrites(tmp_path, text,
                                                                         labels):
    """The paper's code fills a label array line by line: what it reads is what we read,
    whichever way round the two segments share their frame."""
    write_jigsaws(tmp_path, [("Suturing", "B", "001", 20, text)])
    ds = JigsawsDataset(tmp_path, cache_root=tmp_path / "c")
    ids = ds.vocabulary("Suturing").ids
    assert [ids[k] if k >= 0 else None for k in ds.labels(ds.videos()[0])] == labels
    assert any("this later line keeps the shared frame(s)" in w for w in ds.warnings)


def test_tolerance_zero_makes_any_overrun_an_error(tmp_path):
    write_jigsaws(tmp_path, [("Suturing", "B", "001", 20, "1 21 G1\n")])
    with pytest.raises(DataError, match="1 past the end; tolerance 0"):
        JigsawsDataset(tmp_path, tolerance=0, cache_root=tmp_path / "c").videos()
    ds = JigsawsDataset(tmp_path, tolerance=1, cache_root=tmp_path / "c")
    assert ds.labels(ds.videos()[0]).tolist() == [0] * 20


def test_corrupt_video_is_a_clear_error(tmp_path):
    write_jigsaws(tmp_path, [("Suturing", "B", "001", 20, "1 20 G1\n")])
    video = tmp_path / "Suturing" / "video" / "Suturing_B001_capture1.avi"
    video.write_bytes(b"not a video" * 100)
    with pytest.raises(V.VideoDecodeError, match="Suturing_B001_capture1.avi"):
        JigsawsDataset(tmp_path, cache_root=tmp_path / "c").videos()


# ---- the inspect command ------------------------------------------------------------------


def test_inspect_json(tree, tmp_path, capsys):
    code = main(["data", "inspect", "--dataset", "jigsaws", "--root", str(tree), "--set",
                 f"cache_root={tmp_path}", "--json"])
    assert code == 0
    doc = json.loads(capsys.readouterr().out)
    v = {x["id"]: x for x in doc["videos"]}["Suturing_B001"]
    assert v == {"id": "Suturing_B001", "task": "Suturing", "user": "B", "trial": "001",
                 "fps": 30.0, "n_frames": 32, "served": True,
                 "segments": [[2, 10, "G1"], [10, 20, "G2"], [20, 25, "G10"], [25, 30, "G3"]]}
    folds = {(f["task"], f["name"]): f for f in doc["folds"]}
    assert sorted(folds) == [("Knot_Tying", "B"), ("Knot_Tying", "C"), ("Suturing", "B"),
                             ("Suturing", "C"), ("Suturing", "D")]
    assert folds[("Suturing", "C")]["test"] == ["Suturing_C001"]
    assert [g["id"] for g in doc["vocabulary"]] == ["G1", "G2", "G3", "G5", "G10", "G12",
                                                    "G13"]
    assert doc["vocabulary"][0]["description"] == "reaching for needle with right hand"
    assert any("no transcription" in w for w in doc["warnings"])


def test_inspect_shows_tasks_that_are_only_pooled(tree, tmp_path, capsys):
    """A task on disk that the dataset does not serve is still shown: it has no folds, but
    ``tuning_tasks: all`` tunes on it."""
    code = main(["data", "inspect", "--dataset", "jigsaws", "--root", str(tree), "--set",
                 f"cache_root={tmp_path}", "--set", "tasks=[Suturing]", "--json"])
    assert code == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["tasks"] == ["Suturing"]
    assert doc["pool_tasks"] == ["Knot_Tying", "Needle_Passing"]
    assert {v["task"] for v in doc["videos"] if not v["served"]} == {"Knot_Tying",
                                                                      "Needle_Passing"}
    assert {f["task"] for f in doc["folds"]} == {"Suturing"}
    assert main(["data", "inspect", "--dataset", "jigsaws", "--root", str(tree), "--set",
                 f"cache_root={tmp_path}", "--set", "tasks=[Suturing]"]) == 0
    assert "pool only" in capsys.readouterr().out


def test_inspect_summary_and_errors(tree, tmp_path, capsys):
    assert main(["data", "inspect", "--dataset", "jigsaws", "--root", str(tree),
                 "--set", f"cache_root={tmp_path}"]) == 0
    out = capsys.readouterr().out
    assert "Suturing" in out and "minutes" in out and "G10" in out and "warning" in out
    assert main(["data", "inspect", "--dataset", "jigsaws", "--root", str(tree),
                 "--set", "bogus=1"]) == 2
    assert "unknown dataset 'jigsaws' option 'bogus'" in capsys.readouterr().err
    assert main(["data", "inspect", "--dataset", "jigsaw", "--root", str(tree)]) == 2
    assert "did you mean 'jigsaws'" in capsys.readouterr().err


def test_unlabeled_gap_inside_video(tmp_path):
    write_jigsaws(tmp_path, [("Suturing", "B", "001", 20, "1 5 G1\n11 15 G2\n")])
    ds = JigsawsDataset(tmp_path, cache_root=tmp_path / "c")
    labels = ds.labels(ds.videos()[0])
    assert labels.tolist() == [0] * 5 + [UNLABELED] * 5 + [1] * 5 + [UNLABELED] * 5


def test_video_name_must_match_pattern(tmp_path):
    write_jigsaws(tmp_path, [("Suturing", "B", "001", 10, "1 10 G1\n")])
    write_video(tmp_path / "Suturing" / "video" / "Suturing_notes_capture1.avi", 5)
    ds = JigsawsDataset(tmp_path, cache_root=tmp_path / "c")
    assert [v.id for v in ds.videos()] == ["Suturing_B001"]


def test_a_named_pipe_for_a_video_or_a_transcription_fails_and_never_blocks(tmp_path):
    """A FIFO named like data would block the first read forever: refused before opening."""
    import os

    write_jigsaws(tmp_path, [("Suturing", "B", "001", 20, "1 20 G1\n")])
    video = tmp_path / "Suturing" / "video" / "Suturing_B001_capture1.avi"
    video.unlink()
    os.mkfifo(video)
    with pytest.raises(DataError, match=rf"{video}: not a regular file \(a named pipe"):
        JigsawsDataset(tmp_path, cache_root=tmp_path / "c").videos()
    video.unlink()
    write_video(video, 20)
    text = tmp_path / "Suturing" / "transcriptions" / "Suturing_B001.txt"
    text.unlink()
    os.mkfifo(text)
    with pytest.raises(DataError, match="no usable video"):  # as if it had none
        JigsawsDataset(tmp_path, cache_root=tmp_path / "c").videos()


def test_a_transcription_not_in_utf8_names_its_line(tmp_path):
    write_jigsaws(tmp_path, [("Suturing", "B", "001", 20, None)])
    text = tmp_path / "Suturing" / "transcriptions" / "Suturing_B001.txt"
    text.parent.mkdir(parents=True, exist_ok=True)
    text.write_bytes(b"1 10 G1 \r\n11 20 G2 \xa0\r\n")
    with pytest.raises(DataError, match=rf"^{text}:2: not UTF-8 text \(byte 0xa0\)"):
        JigsawsDataset(tmp_path, cache_root=tmp_path / "c").videos()


@pytest.mark.parametrize("folder", ["suturing", "Knot Tying", "needle-passing"])
def test_a_task_folder_spelt_otherwise_is_named_not_ignored(tmp_path, folder):
    write_jigsaws(tmp_path, [("Suturing", "B", "001", 20, "1 20 G1\n")])
    (tmp_path / folder).mkdir()
    ds = JigsawsDataset(tmp_path, cache_root=tmp_path / "c")
    ds.videos()
    assert any(w.startswith(f"{tmp_path / folder}: named like the ") and "rename it" in w
               for w in ds.warnings), ds.warnings
    shutil.rmtree(tmp_path / "Suturing")
    (tmp_path / folder).rmdir()
    (tmp_path / "suturing" / "video").mkdir(parents=True)
    with pytest.raises(DataError, match=rf"{tmp_path / 'suturing'} is spelt otherwise than "
                                        "Suturing: rename it"):
        JigsawsDataset(tmp_path, cache_root=tmp_path / "c")


def test_a_transcription_wholly_past_its_video_is_named(tmp_path):
    write_jigsaws(tmp_path, [("Suturing", "B", "001", 20, "22 24 G1\n")])
    text = tmp_path / "Suturing" / "transcriptions" / "Suturing_B001.txt"
    with pytest.raises(DataError, match=rf"^{text}: no segment within the video's 20 decodable "
                                        r"frames \(each starts after its last frame\)"):
        JigsawsDataset(tmp_path, cache_root=tmp_path / "c").videos()
