"""The ``folders`` dataset: one folder per task, a video and a CSV of segments per trial.

    ROOT/gestures.csv                id,description: the gestures, in label order
    ROOT/<task>/<user>_<trial>.avi   a video (any container OpenCV reads)
    ROOT/<task>/<user>_<trial>.csv   start,end,gesture: 0-based frames, end exclusive

Frames that no segment covers are unlabeled. A video without its CSV is skipped with a note in
``warnings``; a malformed file is a ``DataError`` that names the file and the line.
"""

import csv
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gesturebench.data.video import count_frames, probe
from gesturebench.errors import DataError, GestureBenchError
from gesturebench.interfaces import UNLABELED, Dataset, Fold, Gesture, Video, Vocabulary

SCHEMES = ("louo",)  # leave one user out: the only fold scheme here


def csv_rows(path: Path, header: tuple[str, ...]) -> list[tuple[int, list[str]]]:
    """``(line number, fields)`` of each row after the header; ``DataError`` at file:line."""
    try:
        rows = list(csv.reader(path.read_text().splitlines()))
    except OSError as exc:
        raise DataError(f"{path}: cannot read it ({exc.strerror})") from None
    if not rows or tuple(rows[0]) != header:
        raise DataError(f"{path}:1: the header must be {','.join(header)}")
    out = []
    for number, fields in enumerate(rows[1:], start=2):
        if len(fields) != len(header):
            raise DataError(f"{path}:{number}: expected {len(header)} fields "
                            f"({','.join(header)}), got {len(fields)}")
        out.append((number, [f.strip() for f in fields]))
    return out


def read_vocabulary(path: Path) -> Vocabulary:
    rows = csv_rows(path, ("id", "description"))
    # Label value k - 1 means the k-th gesture of the file; index_text is the text that a
    # text-tuned encoder reads in the "index" ablation.
    return Vocabulary(tuple(Gesture(gid, description, f"Gesture {k}")
                            for k, (_, (gid, description)) in enumerate(rows, start=1)))


def read_labels(path: Path, n_frames: int, vocabulary: Vocabulary) -> np.ndarray:
    """Per-frame int64 labels: an index into ``vocabulary``, or ``UNLABELED``."""
    labels = np.full(n_frames, UNLABELED, dtype=np.int64)
    for number, (start, end, gesture) in csv_rows(path, ("start", "end", "gesture")):
        where = f"{path}:{number}"
        if not (start.isdigit() and end.isdigit()):
            raise DataError(f"{where}: start and end must be frame numbers, got "
                            f"{start!r} and {end!r}")
        if not int(start) < int(end) <= n_frames:
            raise DataError(f"{where}: segment {start}-{end} is not inside the video's "
                            f"{n_frames} frames")
        if gesture not in vocabulary.ids:
            raise DataError(f"{where}: unknown gesture {gesture!r}; known: "
                            f"{', '.join(vocabulary.ids)}")
        labels[int(start):int(end)] = vocabulary.index(gesture)
    return labels


class FoldersDataset(Dataset):
    """The core calls ``FoldersDataset(root=..., **suite_options)``."""

    name = "folders"

    def __init__(self, root: str, tasks: Sequence[str] | None = None) -> None:
        # Only cheap checks here: the planner opens the dataset before any work.
        self.root = Path(root).expanduser()
        if not (self.root / "gestures.csv").is_file():
            raise DataError(f"{self.root}: no gestures.csv here, so not a folders dataset")
        on_disk = sorted(p.name for p in self.root.iterdir() if p.is_dir())
        for task in tasks or ():
            if task not in on_disk:
                raise GestureBenchError(f"folders: no task folder {task!r} in {self.root}; "
                                        f"tasks: {', '.join(on_disk)}")
        self._tasks = tuple(tasks or on_disk)
        self._vocabulary = read_vocabulary(self.root / "gestures.csv")
        self._videos: dict[str, Video] | None = None
        self._labels: dict[str, np.ndarray] = {}
        self._warnings: list[str] = []

    def _load(self) -> dict[str, Video]:
        """Read the root once, on first use (counting frames decodes every video)."""
        if self._videos is None:
            videos = {}
            for task in self._tasks:
                for path in sorted((self.root / task).glob("*.avi")):
                    user, _, trial = path.stem.partition("_")
                    if not (user and trial):
                        raise DataError(f"{path}: name videos <user>_<trial>.avi")
                    labels = path.with_suffix(".csv")
                    if not labels.is_file():
                        self._warnings.append(f"{path}: no {labels.name}, skipped")
                        continue
                    n_frames = count_frames(path)  # what decodes, not what the header says
                    video = Video(f"{task}_{path.stem}", task, user, trial, path,
                                  probe(path).fps, n_frames)
                    self._labels[video.id] = read_labels(labels, n_frames, self._vocabulary)
                    videos[video.id] = video
            self._videos = videos
        return self._videos

    @property
    def tasks(self) -> tuple[str, ...]:
        return self._tasks

    def videos(self) -> list[Video]:
        videos = self._load()
        return [videos[k] for k in sorted(videos)]

    def labels(self, video: Video) -> np.ndarray:
        self._load()
        return self._labels[video.id].copy()

    def vocabulary(self, task: str) -> Vocabulary:
        return self._vocabulary  # one label space for every task

    def folds(self, task: str, scheme: str | None = None) -> list[Fold]:
        # None is the standard scheme: protocols call folds(task); `data inspect` passes None
        # unless the user gives --scheme.
        if (scheme or "louo") not in SCHEMES:
            raise GestureBenchError(f"folders: unknown fold scheme {scheme!r}; known: "
                                    f"{', '.join(SCHEMES)}")
        user_of = {v.id: v.user for v in self.videos() if v.task == task}
        folds = []
        for user in sorted(set(user_of.values())):
            test = tuple(i for i, u in user_of.items() if u == user)
            train = tuple(i for i, u in user_of.items() if u != user)
            if train:  # a fold with an empty side is never returned
                folds.append(Fold(user, task, train, test, scheme="louo"))
        return folds

    @property
    def warnings(self) -> list[str]:
        self._load()
        return list(self._warnings)

    def config(self) -> dict[str, Any]:
        # What identifies this instance; the stages' keys also hold every video's content
        # fingerprint and labels, so the root's path is not needed (a moved root keeps its
        # cache).
        return {"name": self.name, "tasks": list(self._tasks)}
