"""The example dataset's tests, on tiny data written by the fixture writer (write_fixture.py)."""

import json
import re
from pathlib import Path

import pytest
from write_fixture import write_dataset

import gesturebench
from gesturebench.cli import main
from gesturebench.errors import DataError
from gesturebench.interfaces import UNLABELED
from gesturebench.testing import check_dataset_contract, check_plugin_is_lazy
from gesturebench_example_dataset.dataset import FoldersDataset


@pytest.fixture
def root(tmp_path: Path) -> Path:
    return write_dataset(tmp_path / "folders")


def test_dataset_keeps_the_contract(root: Path) -> None:
    check_dataset_contract(FoldersDataset(str(root)))


def test_listing_the_plugin_imports_nothing_heavy() -> None:
    assert check_plugin_is_lazy("gesturebench_example_dataset") == {"datasets": ["folders"]}


def test_reads_what_the_files_say(root: Path) -> None:
    dataset = gesturebench.create_dataset("folders", root=str(root), tasks=["Suturing"])
    video = dataset.videos()[0]
    assert (video.id, video.user, video.trial, video.n_frames) == ("Suturing_A_001", "A",
                                                                   "001", 30)
    assert dataset.labels(video).tolist() == [UNLABELED] * 3 + [0] * 9 + [1] * 9 + [2] * 9
    assert dataset.vocabulary("Suturing").ids == ("G1", "G2", "G3")
    assert [(f.name, f.test) for f in dataset.folds("Suturing")] == [
        ("A", ("Suturing_A_001",)), ("B", ("Suturing_B_001",)), ("C", ("Suturing_C_001",))]


def test_a_video_without_labels_is_skipped_with_a_warning(root: Path) -> None:
    (root / "Suturing" / "B_001.csv").unlink()
    dataset = FoldersDataset(str(root))
    assert "Suturing_B_001" not in [v.id for v in dataset.videos()]
    assert dataset.warnings == [f"{root / 'Suturing' / 'B_001.avi'}: no B_001.csv, skipped"]


def test_a_malformed_line_names_its_file_and_line(root: Path) -> None:
    labels = root / "Knot_Tying" / "C_001.csv"
    labels.write_text("start,end,gesture\n3,12,G1\n12,40,G2\n")
    with pytest.raises(DataError, match=rf"^{re.escape(str(labels))}:3: segment 12-40 is not"):
        FoldersDataset(str(root)).videos()


def test_data_inspect_asks_for_the_standard_scheme(root: Path, capsys) -> None:
    assert main(["data", "inspect", "--dataset", "folders", "--root", str(root), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert {(f["task"], f["name"], f["scheme"]) for f in doc["folds"]} == {
        (t, u, "louo") for t in ("Knot_Tying", "Suturing") for u in "ABC"}


def test_runs_the_example_suite(root: Path, tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("EXAMPLE_DATASET_ROOT", str(root))  # suite.yaml reads its root there
    suite = Path(__file__).parents[1] / "suite.yaml"
    run_dir = tmp_path / "run"
    assert main(["run", str(suite), "--out", str(run_dir), "--cache", str(tmp_path / "cache"),
                 "--no-progress"]) == 0
    cells = [json.loads(p.read_text())["cell"] for p in run_dir.rglob("result.json")]
    assert sorted((c["task"], c["fold"]) for c in cells) == [
        (t, u) for t in ("Knot_Tying", "Suturing") for u in "ABC"]
