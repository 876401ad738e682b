"""The SAR-RARP50 plugin on its real-layout fixture: parsing, expansion to frames, splits,
broken files (one line, exit 2), generated data, and dry-run planning of its suite."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from gesturebench import create_dataset
from gesturebench.cli import main
from gesturebench.errors import GestureBenchError
from gesturebench.interfaces import UNLABELED
from gesturebench.testing import check_dataset_contract, check_plugin_is_lazy, write_fixture

ROOT = Path(__file__).resolve().parents[1]
#: what the fixture holds, worked out by hand from its 10 Hz rows (one row = 6 frames at 60
#: fps; class 0 "other" is unlabeled; frames after the last row's 6 are unannotated)
EXPECTED = {
    "video_01": (60, [[6, 18, "G1"], [18, 30, "G2"], [30, 42, "G3"]]),
    "video_02": (72, [[6, 12, "G1"], [12, 24, "G2"], [24, 30, "G3"], [30, 36, "G4"],
                      [36, 48, "G7"]]),
    "video_03": (48, [[0, 6, "G1"], [6, 12, "G2"], [12, 18, "G3"], [18, 30, "G4"],
                      [30, 36, "G5"], [36, 42, "G6"], [42, 48, "G7"]]),
    "video_41": (51, [[6, 12, "G1"], [12, 18, "G2"], [18, 30, "G3"], [30, 36, "G4"],
                      [36, 48, "G5"], [48, 51, "G6"]]),
}


@pytest.fixture(scope="module")
def fixture_root(tmp_path_factory) -> Path:
    return write_fixture("sar-rarp50", tmp_path_factory.mktemp("sar") / "SAR-RARP50")


def inspect(root: Path, tmp_path: Path, capsys, *options: str) -> tuple[int, str, str]:
    sets = [a for o in options for a in ("--set", o)]
    code = main(["data", "inspect", "--dataset", "sar-rarp50", "--root", str(root), "--set",
                 f"cache_root={tmp_path / 'cache'}", *sets, "--json"])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_inspect_parses_the_fixture_exactly(fixture_root, tmp_path, capsys):
    code, out, _ = inspect(fixture_root, tmp_path, capsys, "other=unlabeled")
    assert code == 0
    doc = json.loads(out)
    assert doc["dataset"] == "sar-rarp50" and doc["tasks"] == ["RARP"]
    got = {v["id"]: (v["n_frames"], v["segments"]) for v in doc["videos"]}
    assert got == EXPECTED
    assert [g["id"] for g in doc["vocabulary"]] == [f"G{i}" for i in range(1, 8)]
    code, out, _ = inspect(fixture_root, tmp_path, capsys)  # other: class, the default
    assert code == 0
    doc = json.loads(out)
    got = {v["id"]: (v["n_frames"], v["segments"]) for v in doc["videos"]}
    assert got["video_01"] == (60, [[0, 6, "G0"], [6, 18, "G1"], [18, 30, "G2"],
                                    [30, 42, "G3"], [42, 60, "G0"]])
    assert doc["vocabulary"][0] == {**doc["vocabulary"][0], "id": "G0", "description": "other"}
    code, out, _ = inspect(fixture_root, tmp_path, capsys, "other=unlabeled")
    doc = json.loads(out)
    assert all(v["fps"] == 60.0 for v in doc["videos"])
    (fold,) = doc["folds"]
    assert (fold["name"], fold["train"], fold["test"]) == (
        "official", ["video_01", "video_02", "video_03"], ["video_41"])
    assert [g["id"] for g in doc["vocabulary"]] == [f"G{i}" for i in range(1, 8)]
    assert doc["vocabulary"][0]["description"] == "picking-up the needle"
    warnings = "\n".join(doc["warnings"])
    labels = fixture_root / "test" / "video_41" / "action_discrete.txt"
    assert f"{labels}:10: annotation of frame 54 is past the video's 51" in warnings
    assert "video_02/action_discrete.txt: the video has 24 frame(s) after the last" in warnings
    assert "video_01" not in warnings  # a trailing blank line is no problem


def test_labels_other_and_the_unannotated_tail(fixture_root, tmp_path):
    ds = create_dataset("sar-rarp50", root=str(fixture_root), cache_root=str(tmp_path),
                        other="unlabeled")
    labels = ds.labels(ds.video("video_02"))
    assert (labels[:6] == UNLABELED).all()  # class 0, "other"
    assert (labels[48:] == UNLABELED).all()  # after the last annotation's 6 frames
    assert labels[36:48].tolist() == [6] * 12  # class 7 -> G7 -> label value 6
    check_dataset_contract(ds)
    eight = create_dataset("sar-rarp50", root=str(fixture_root), cache_root=str(tmp_path))
    labels = eight.labels(eight.video("video_02"))
    assert (labels[:6] == 0).all() and (labels[48:] == UNLABELED).all()  # G0; tail unlabeled
    assert labels[36:48].tolist() == [7] * 12  # class id n is label value n
    assert eight.keep_labels(3) == ("G0", "G1", "G2")  # "other", G1, G2: 3 labels
    assert len(eight.keep_labels(8)) == 8
    with pytest.raises(GestureBenchError, match="keep_labels 9 is past every label number"):
        eight.keep_labels(9)
    check_dataset_contract(eight)
    as_class = create_dataset("sar-rarp50", root=str(fixture_root), cache_root=str(tmp_path),
                              unlabeled="class")
    assert as_class.unlabeled == "class"
    assert ds.keep_labels(3) == ("G1", "G2")  # RARP-45's numbering: 0 is "other"
    with pytest.raises(GestureBenchError, match="other must be one of class, unlabeled"):
        create_dataset("sar-rarp50", root=str(fixture_root), other="drop")


def test_cv_folds_on_the_training_videos(fixture_root, tmp_path):
    ds = create_dataset("sar-rarp50", root=str(fixture_root), cache_root=str(tmp_path),
                        cv_folds=3)
    folds = ds.folds("RARP")
    assert [f.name for f in folds] == ["cv1", "cv2", "cv3"]
    assert sorted(v for f in folds for v in f.test) == ["video_01", "video_02", "video_03"]
    assert all("video_41" not in f.train + f.test for f in folds)
    assert [f.name for f in ds.folds("RARP", "official")] == ["official"]
    check_dataset_contract(ds)


def _broken(fixture_root: Path, tmp_path: Path) -> Path:
    root = tmp_path / "broken"
    shutil.copytree(fixture_root, root)
    return root


@pytest.mark.parametrize("case", ["non-monotonic", "unknown class", "missing video",
                                  "missing labels"])
def test_broken_files_fail_in_one_line_with_exit_2(fixture_root, tmp_path, capsys, case):
    root = _broken(fixture_root, tmp_path)
    folder = root / "train1" / "video_03"
    labels = folder / "action_discrete.txt"
    lines = labels.read_text().splitlines()
    if case == "non-monotonic":
        lines[3], lines[4] = lines[4], lines[3]
        labels.write_text("\n".join(lines) + "\n")
        where = f"{labels}:5: frame index 18 is not after"
    elif case == "unknown class":
        lines[2] = "000000012,9"
        labels.write_text("\n".join(lines) + "\n")
        where = f"{labels}:3: unknown class id 9"
    elif case == "missing video":
        (folder / "video_left.avi").unlink()
        where = f"{folder / 'video_left.avi'}: missing"
    else:
        labels.unlink()
        where = f"{labels}: missing"
    code, _, err = inspect(root, tmp_path, capsys)
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and where in err


def test_labels_far_past_the_video_are_an_error(fixture_root, tmp_path, capsys):
    root = _broken(fixture_root, tmp_path)
    labels = root / "test" / "video_41" / "action_discrete.txt"
    labels.write_text(labels.read_text() + "000000090,1\n")
    code, _, err = inspect(root, tmp_path, capsys)
    assert code == 2 and f"{labels}:11: annotation of frame 90 is 40 frame(s) past" in err


def test_data_synth_writes_the_layout(tmp_path, capsys):
    out = tmp_path / "gen"
    assert main(["data", "synth", str(out), "--layout", "sar-rarp50", "--quiet", "--set",
                 "train=2", "--set", "test=1", "--set", "min_seconds=2", "--set",
                 "max_seconds=3", "--set", "fps=30"]) == 0
    assert "SAR-RARP50 layout" in capsys.readouterr().out
    assert sorted(p.relative_to(out).as_posix() for p in out.rglob("video_left.avi")) == [
        "test/video_03/video_left.avi", "train1/video_01/video_left.avi",
        "train2/video_02/video_left.avi"]
    ds = create_dataset("sar-rarp50", root=str(out), cache_root=str(tmp_path / "cache"))
    assert ds.synthetic
    assert {v.id: ds.split_of(v) for v in ds.videos()} == {
        "video_01": "train", "video_02": "train", "video_03": "test"}
    for v in ds.videos():  # 10 Hz rows at 30 fps: one every 3 frames, every gesture present
        assert {s.label for s in ds.segments(v)} == {f"G{i}" for i in range(8)}  # G0: other
    assert main(["data", "synth", str(out), "--layout", "sar-rarp50", "--set",
                 "bogus=1"]) == 2
    assert "unknown option 'bogus'" in capsys.readouterr().err


def test_listing_imports_nothing_heavy_and_the_suite_plans_without_data(tmp_path, capsys,
                                                                        monkeypatch):
    assert check_plugin_is_lazy("gesturebench_sarrarp50") == {"datasets": ["sar-rarp50"],
                                                              "tables": ["sar-rarp50"]}
    monkeypatch.delenv("SARRARP50_ROOT", raising=False)
    monkeypatch.setenv("GESTUREBENCH_CACHE", str(tmp_path / "cache"))
    assert main(["run", str(ROOT / "suites" / "sar-rarp50.yaml"), "--dry-run",
                 "--out", str(tmp_path / "run")]) == 0
    out = capsys.readouterr().out
    assert "planned from the dataset catalogue" in out and "official" in out


def test_the_kit_finds_fixture_writers_through_the_registry(tmp_path):
    with pytest.raises(GestureBenchError, match="unknown dataset with a fixture 'sar-rarp5' "
                                                r"\(did you mean 'sar-rarp50'\?\)"):
        write_fixture("sar-rarp5", tmp_path / "x")
    with pytest.raises(GestureBenchError, match="exists and is not empty"):
        write_fixture("sar-rarp50", Path(__file__).parent)


# ---- scored as the challenge scores ---------------------------------------------------------


def test_per_video_metrics_equal_the_challenge_evaluator_on_generated_rows():
    """gesturebench's per-video accuracy and F1@10 are the evaluator's on any 8-class rows."""
    from gesturebench import metrics
    from tests.sarrarp50_evaluator import video_accuracy, video_f1

    rng = np.random.default_rng(0)
    for _ in range(300):
        n = int(rng.integers(1, 80))
        reference = np.repeat(rng.integers(0, 8, 12), rng.integers(1, 9, 12))[:n]
        predicted = reference.copy()
        flip = rng.random(len(reference)) < rng.uniform(0, 0.5)
        predicted[flip] = rng.integers(0, 8, int(flip.sum()))
        ours = metrics.score([predicted], [reference])
        assert ours["acc"] == pytest.approx(100 * video_accuracy(predicted, reference))
        assert ours["f1@10"] == pytest.approx(100 * video_f1(predicted, reference))


def test_flicker_between_rows_is_not_scored(tmp_path):
    """Two-frame flicker at 60 fps between 10 Hz rows: the rows (stride 6) see none of it."""
    from gesturebench import metrics
    from tests.sarrarp50_evaluator import video_f1

    rows = np.repeat([1, 2, 3, 0, 4], 8)
    frames = np.repeat(rows, 6)
    flicker = frames.copy()
    for k in range(len(rows) - 1):  # the 2 frames before each row flip to another class
        flicker[6 * k + 4:6 * k + 6] = (rows[k] + 1) % 8
    assert metrics.score([flicker[::6]], [frames[::6]])["f1@10"] == pytest.approx(
        100 * video_f1(flicker[::6], rows)) == 100
    assert metrics.score([flicker], [frames])["f1@10"] < 60


def _challenge_rows(root: Path, vid: str) -> np.ndarray:
    found = next(root.rglob(f"{vid}/action_discrete.txt"))
    rows = [line.split(",") for line in found.read_text().split() if line]
    return np.array([int(c) for _, c in rows])


@pytest.mark.slow
def test_the_sar_rarp50_table_equals_the_challenge_evaluator(tmp_path, capsys, monkeypatch):
    """A generated release, a tiny run of the shipped suite's scoring (stride 6, other:
    class), and the evaluator's numbers recomputed from the run's saved predictions and the
    release's own 10 Hz rows: the table shows the same per-video means, std and score."""
    from gesturebench.cache import Cache
    from gesturebench.report import build_tables
    from gesturebench.report import load_report_results as load_report
    from gesturebench.run.runner import plan_suite, run_plan
    from gesturebench.suite.model import load_suite
    from tests.sarrarp50_evaluator import action_score

    monkeypatch.setenv("SARRARP50_ROOT", str(tmp_path))
    shipped = load_suite(ROOT / "suites" / "sar-rarp50.yaml").config
    assert shipped.extract.stride == 6 and shipped.dataset.options.get("other") == "class"
    data = tmp_path / "gen"
    assert main(["data", "synth", str(data), "--layout", "sar-rarp50", "--quiet", "--set",
                 "train=2", "--set", "test=3", "--set", "min_seconds=3", "--set",
                 "max_seconds=4"]) == 0
    capsys.readouterr()
    suite = tmp_path / "sar.yaml"
    suite.write_text(f"""\
name: sar
dataset: {{name: sar-rarp50, root: "{data}", other: class}}
extract: {{stride: 6}}
head: {{name: mstcn++, epochs: 2, num_f_maps: 8, num_layers_pg: 3, num_layers_r: 2, num_r: 1}}
experiments:
  - name: within
    protocol: within-task
    encoders: [{{name: clip-vit-b16, weights: random, preset: tiny, label: tiny}}]
""")
    monkeypatch.setenv("GESTUREBENCH_CACHE", str(tmp_path / "cache"))
    _, plan = plan_suite(suite, device="cpu")
    cache = Cache()
    assert run_plan(plan, run_dir=tmp_path / "run", cache=cache, device="cpu",
                    progress=False) == 0
    (cell,) = plan.cells
    saved = np.load(cache.get("scores", cell.score) / "predictions.npz")
    videos = sorted(saved.files)
    assert len(videos) == 3
    reference = [_challenge_rows(data, v) for v in videos]
    predicted = [saved[v].astype(np.int64) for v in videos]
    assert [len(p) for p in predicted] == [len(r) for r in reference]  # one per 10 Hz row
    assert any((r == 0).any() for r in reference)  # "other" is scored
    acc, f1, score = action_score(predicted, reference)
    (table,) = [t for t in build_tables(load_report(tmp_path / "run")) if t.id == "sar-rarp50"]
    (row,) = table.rows
    cells = {c.metric: row.cells[c.key] for c in table.columns}
    assert cells["acc"].mean == pytest.approx(100 * np.mean(acc))
    assert cells["acc"].std == pytest.approx(100 * np.std(acc, ddof=1))
    assert cells["f1@10"].mean == pytest.approx(100 * np.mean(f1))
    assert cells["f1@10"].std == pytest.approx(100 * np.std(f1, ddof=1))
    assert cells["score"].mean == pytest.approx(100 * score)
    assert not any("Not the challenge's scoring" in n for n in table.notes)


def test_the_table_names_rows_not_scored_as_the_challenge_scores():
    from types import SimpleNamespace

    from gesturebench_sarrarp50.tables import scoring_differs

    def result(stride, other=None):
        dataset = {"name": "sar-rarp50"} if other is None else {"name": "sar-rarp50",
                                                                "other": other}
        return SimpleNamespace(raw={"config": {"extract": {"stride": stride},
                                               "dataset": dataset}})

    assert scoring_differs(result(6)) is None and scoring_differs(result(6, "class")) is None
    assert scoring_differs(result(1, "unlabeled")) == (
        "stride 1, not 6 (one frame per 10 Hz row), 'other' unlabeled, not a class")


def _splits(root: Path, tmp_path: Path) -> dict[str, str]:
    ds = create_dataset("sar-rarp50", root=str(root), cache_root=str(tmp_path / "cache"))
    return {v.id: ds.split_of(v) for v in ds.videos()}


@pytest.mark.parametrize("folder", ["testing_set", "SAR_RARP50_test_set", "Test", "test-2"])
def test_a_test_folder_is_known_by_a_word_of_its_name(fixture_root, tmp_path, folder):
    root = tmp_path / "sar"
    shutil.copytree(fixture_root, root)
    (root / "test").rename(root / folder)
    assert _splits(root, tmp_path)["video_41"] == "test"


def test_linked_folders_are_followed_and_a_loop_is_read_once(fixture_root, tmp_path):
    """A split folder on another disk, linked in, keeps its videos (``rglob`` on Python 3.11
    would skip it); a link back up the tree neither loops nor doubles a video."""
    root = tmp_path / "sar"
    shutil.copytree(fixture_root, root)
    elsewhere = tmp_path / "other-disk" / "test"
    elsewhere.parent.mkdir()
    (root / "test").rename(elsewhere)
    (root / "test").symlink_to(elsewhere, target_is_directory=True)
    (root / "train1" / "up").symlink_to(root, target_is_directory=True)
    assert _splits(root, tmp_path) == {"video_01": "train", "video_02": "train",
                                       "video_03": "train", "video_41": "test"}


def test_an_official_test_video_that_trains_and_missing_rows_are_warned(fixture_root, tmp_path):
    root = tmp_path / "sar"
    shutil.copytree(fixture_root, root)
    (root / "test").rename(root / "held_out")  # no word of it says test
    labels = root / "train1" / "video_03" / "action_discrete.txt"
    rows = labels.read_text().splitlines()
    labels.write_text("\n".join(rows[:2] + rows[5:]) + "\n")  # frames 12-24 not annotated
    ds = create_dataset("sar-rarp50", root=str(root), cache_root=str(tmp_path / "cache"))
    assert {v.id: ds.split_of(v) for v in ds.videos()}["video_41"] == "train"
    assert any("video_41 is an official test video (41-50)" in w for w in ds.warnings)
    (gap,) = [w for w in ds.warnings if "gap(s)" in w]
    assert gap.startswith(f"{labels}:2: 1 gap(s) in the 10 Hz annotations") and \
        "from frame 6 (line 2) to 30 (line 3)" in gap


@pytest.mark.parametrize("option", ["max_seconds=.inf", "min_seconds=.nan", "width=100000"])
def test_synth_refuses_endless_or_giant_videos(tmp_path, capsys, option):
    assert main(["data", "synth", str(tmp_path / "gen"), "--layout", "sar-rarp50", "--set",
                 option]) == 2
    assert "sar-rarp50 generator: " in capsys.readouterr().err
    assert not (tmp_path / "gen").exists()
