"""JIGSAWS as the paper's code stores it, extracted frames (``frames/<Task>/video/<trial>/
img_00001.jpg``): the loader reads it, and the within-task protocol runs on it end to end."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import pytest

from gesturebench import create_dataset
from gesturebench.cache import Cache
from gesturebench.data.video import iter_frames
from gesturebench.run.runner import plan_suite, run_plan
from gesturebench.testing import make_tiny_jigsaws, write_tiny_suite


def to_frames_layout(videos_root: Path, out: Path, *, name: str = "img_{:05d}.png") -> Path:
    """Copy a JIGSAWS tree, each video replaced by its frames (1-based names, as ffmpeg
    writes them), losslessly, so features must not change."""
    for transcript in videos_root.glob("*/transcriptions/*.txt"):
        target = out / transcript.relative_to(videos_root)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(transcript, target)
    for video in videos_root.glob("*/video/*.avi"):
        folder = out / "frames" / video.relative_to(videos_root).with_suffix("")
        folder.mkdir(parents=True)
        for i, rgb in iter_frames(video):
            cv2.imwrite(str(folder / name.format(i + 1)), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    return out


@pytest.fixture(scope="module")
def roots(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    base = tmp_path_factory.mktemp("frames-layout")
    videos = make_tiny_jigsaws(base / "videos")
    return videos, to_frames_layout(videos, base / "frames-root")


def test_the_loader_reads_the_paper_codes_frame_layout(roots) -> None:
    videos_root, frames_root = roots
    from_videos = create_dataset("jigsaws", root=str(videos_root), cache_root=str(
        videos_root.parent / "c1"))
    from_frames = create_dataset("jigsaws", root=str(frames_root), cache_root=str(
        videos_root.parent / "c2"))
    assert from_frames.tasks == from_videos.tasks
    a, b = from_videos.videos(), from_frames.videos()
    assert [v.id for v in b] == [v.id for v in a]
    assert [v.n_frames for v in b] == [v.n_frames for v in a]
    assert all(v.path.is_dir() and v.fps == 30.0 for v in b)
    assert not any("frame rate" in w for w in from_frames.warnings)
    for va, vb in zip(a, b, strict=True):
        assert (from_frames.labels(vb) == from_videos.labels(va)).all()


def _scores(root: Path, tmp_path: Path, run: str) -> dict[str, float]:
    """The pooled metrics of a one-fold within-task run on ``root``."""
    suite = write_tiny_suite(tmp_path / f"{run}.yaml",
                             [{"name": "clip-vit-b16", "weights": "random", "preset": "tiny"}],
                             dataset={"name": "jigsaws", "root": str(root),
                                      "tasks": ["Suturing"]}, head_epochs=1)
    _, plan = plan_suite(suite, device="cpu")
    assert run_plan(plan, run_dir=tmp_path / run, cache=Cache(tmp_path / "cache"),
                    progress=False) == 0
    (result,) = (tmp_path / run / "results").rglob("result.json")
    return json.loads(result.read_text())["metrics"]["pooled"]


def test_within_task_runs_on_frame_folders_as_on_the_videos(roots, tmp_path) -> None:
    videos_root, frames_root = roots
    on_frames = _scores(frames_root, tmp_path, "frames")
    assert on_frames and on_frames == _scores(videos_root, tmp_path, "videos")
