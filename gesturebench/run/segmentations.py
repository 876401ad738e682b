"""A cell's segmentations in the run folder: the true and predicted label of every scored frame.

The score stage keeps its predictions in the cache; ``report`` reads only the run folder. So
the runner copies them, with the ground truth of the same frames and the task's label texts,
to ``RUN_DIR/predictions/<score key>.npz`` (keyed by content: one score stage, one file, shared
by the cells that share it) and names the file in ``result.json`` (``predictions``). The frames
are those the score stage scored: every ``stride``-th frame whose label the dataset gives
(under ``unlabeled: drop`` the unlabeled ones are left out).
"""

from __future__ import annotations

import io
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gesturebench.cache import Cache, atomic_write_bytes
from gesturebench.errors import GestureBenchError
from gesturebench.interfaces import UNLABELED, Dataset

PREDICTIONS_DIR = "predictions"
#: the class a ``unlabeled: class`` dataset gives unlabeled frames (after the vocabulary)
UNLABELED_ID = "unlabeled"


@dataclass(frozen=True)
class VideoSegmentation:
    """One test video: the scored frames' indices in the video, true and predicted classes."""

    video: str
    frames: np.ndarray  #: frame numbers (0-based) in the video
    truth: np.ndarray  #: class index per scored frame
    prediction: np.ndarray
    fps: float


@dataclass(frozen=True)
class Segmentations:
    """A cell's test videos, with the task's classes (ids and label texts, index = class)."""

    classes: tuple[str, ...]
    texts: tuple[str, ...]
    videos: tuple[VideoSegmentation, ...]

    def video(self, video_id: str) -> VideoSegmentation | None:
        return next((v for v in self.videos if v.video == video_id), None)


def predictions_file(score_key: str) -> str:
    """The file's path relative to the run folder."""
    return f"{PREDICTIONS_DIR}/{score_key}.npz"


def _classes(dataset: Dataset, task: str) -> tuple[list[str], list[str]]:
    vocab = dataset.vocabulary(task)
    ids, texts = list(vocab.ids), [g.description for g in vocab.gestures]
    if dataset.unlabeled == "class":
        ids.append(UNLABELED_ID)
        texts.append(vocab.lead_in or UNLABELED_ID)
    return ids, texts


def write_segmentations(run_dir: Path, cache: Cache, dataset: Dataset,
                        task: str, stride: int, score_key: str) -> str | None:
    """Copy a score stage's predictions (of ``task``'s videos, every ``stride``-th frame),
    with their ground truth, into the run folder; return the path relative to it (``None``:
    the cache has no predictions for this key)."""
    from gesturebench.stages.work import head_labels

    target = Path(run_dir) / predictions_file(score_key)
    if target.is_file():
        return predictions_file(score_key)
    entry = cache.get("scores", score_key)
    if entry is None or not (entry / "predictions.npz").is_file():
        return None
    ids, texts = _classes(dataset, task)
    n_vocab = len(dataset.vocabulary(task))
    arrays: dict[str, np.ndarray] = {"classes": np.array(ids), "texts": np.array(texts)}
    names, fps = [], []
    with np.load(entry / "predictions.npz") as stored:
        for vid in stored.files:
            video = dataset.video(vid)
            y = head_labels(dataset.labels(video)[::stride], dataset.unlabeled, n_vocab)
            keep = np.flatnonzero(y != UNLABELED)
            prediction = stored[vid]
            if len(prediction) != len(keep):
                raise GestureBenchError(f"score {score_key[:12]}: {vid} has {len(prediction)} "
                                        f"predictions for {len(keep)} labelled frames")
            i = len(names)
            arrays[f"frames_{i}"] = (keep * stride).astype(np.int32)
            arrays[f"truth_{i}"] = y[keep].astype(np.int16)
            arrays[f"prediction_{i}"] = prediction.astype(np.int16)
            names.append(vid)
            fps.append(float(video.fps))
    arrays["videos"], arrays["fps"] = np.array(names), np.array(fps, dtype=np.float64)
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    atomic_write_bytes(target, buffer.getvalue())
    return predictions_file(score_key)


def read_segmentations(path: Path) -> Segmentations:
    """Read one predictions file (one line naming it when it is damaged)."""
    try:
        with np.load(path, allow_pickle=False) as data:
            videos = tuple(
                VideoSegmentation(str(v), data[f"frames_{i}"], data[f"truth_{i}"],
                                  data[f"prediction_{i}"], float(data["fps"][i]))
                for i, v in enumerate(data["videos"]))
            return Segmentations(tuple(str(c) for c in data["classes"]),
                                 tuple(str(t) for t in data["texts"]), videos)
    except (OSError, KeyError, ValueError, IndexError, EOFError, zipfile.BadZipFile,
            zlib.error) as exc:  # truncated, overwritten or not an archive at all
        raise GestureBenchError(f"{path}: not a predictions file ({type(exc).__name__}: "
                                f"{exc}); rerun the suite into its folder to write it "
                                "again") from None
