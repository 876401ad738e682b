"""Files a dataset derives from its data live under the cache the command uses: ``run
--cache`` is the default cache for the run, so frame counts and ``Dataset.derived_dir`` land
there, not in ``$GESTUREBENCH_CACHE``."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from gesturebench import create_dataset
from gesturebench.cache import CACHE_ENV
from gesturebench.cli import _default_cache, main
from gesturebench.testing import make_tiny_jigsaws, write_tiny_suite


def test_derived_dir_follows_the_commands_cache(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "default"))
    root = make_tiny_jigsaws(tmp_path / "JIGSAWS")
    dataset = create_dataset("jigsaws", root=str(root))
    assert dataset.derived_dir("index", "v1") == tmp_path / "default" / "derived" / "jigsaws" \
        / "index" / "v1"
    with _default_cache(tmp_path / "run-cache"):
        assert dataset.derived_dir("x") == (tmp_path / "run-cache").resolve() / "derived" / \
            "jigsaws" / "x"
    assert os.environ[CACHE_ENV] == str(tmp_path / "default")  # restored


def test_run_cache_receives_the_datasets_frame_counts(tmp_path: Path, monkeypatch,
                                                       capsys: pytest.CaptureFixture[str]):
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "default"))
    root = make_tiny_jigsaws(tmp_path / "JIGSAWS")
    suite = write_tiny_suite(tmp_path / "suite.yaml",
                             [{"name": "clip-vit-b16", "weights": "random", "preset": "tiny"}],
                             dataset={"name": "jigsaws", "root": str(root),
                                      "tasks": ["Suturing"]}, head_epochs=1)
    assert main(["run", str(suite), "--cache", str(tmp_path / "run-cache"), "--out",
                 str(tmp_path / "out"), "--no-progress"]) == 0
    assert any((tmp_path / "run-cache" / "frame-counts").rglob("count.json"))
    assert not (tmp_path / "default" / "frame-counts").exists()
