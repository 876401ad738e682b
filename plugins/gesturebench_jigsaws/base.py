"""What the built-in datasets share: option checks, one lazy load, labels held in memory.

A dataset's label arrays are small (one int64 per frame), so they are built once, when first
needed, and kept; frames are never loaded, only decoded on demand by the consumers.
"""

from __future__ import annotations

import difflib
import hashlib
import json
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gesturebench.cache import Cache
from gesturebench.data.video import cached_frame_count
from gesturebench.errors import GestureBenchError
from gesturebench.interfaces import Dataset, Fold, Video, Vocabulary

UNLABELED_POLICIES = ("drop", "class")


def reject_unknown_options(dataset: str, unknown: Mapping[str, Any], known: Iterable[str]) -> None:
    """A misspelt option must not be silently ignored: raise naming it (and a close match)."""
    if not unknown:
        return
    known = sorted(known)
    name = sorted(unknown)[0]
    close = difflib.get_close_matches(name, known, n=1, cutoff=0.5)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    raise GestureBenchError(f"{dataset}: unknown option {name!r}{hint}; known: {', '.join(known)}")


def check_unlabeled(dataset: str, value: str) -> str:
    if value not in UNLABELED_POLICIES:
        raise GestureBenchError(f"{dataset}: unlabeled must be one of "
                                f"{', '.join(UNLABELED_POLICIES)}, got {value!r}")
    return value


def check_int(dataset: str, option: str, value: Any, minimum: int = 0) -> int:
    """An integer option (``5`` or ``"5"``, never ``True`` or ``2.5``) of at least ``minimum``."""
    number: int | None = None
    if isinstance(value, int) and not isinstance(value, bool):
        number = value
    elif isinstance(value, str) and value.strip().lstrip("-").isdigit():
        number = int(value)
    if number is None:
        raise GestureBenchError(f"{dataset}: {option} must be an integer, got {value!r}")
    if number < minimum:
        raise GestureBenchError(f"{dataset}: {option} must be >= {minimum}, got {number}")
    return number


def labels_below(dataset: str, gesture_ids: tuple[str, ...], k: Any) -> tuple[str, ...]:
    """The paper code's ``--keep_labels K``: the gestures whose label number (``Gn`` is ``n``;
    0 is the unlabeled frames, or G0) is below ``k``. A ``k`` past every number is refused
    as the typo it is (``111`` for ``11``), since it keeps everything."""
    k = check_int(dataset, "keep_labels", k, minimum=1)
    numbers = [int(g[1:]) for g in gesture_ids]
    kept = tuple(g for g, n in zip(gesture_ids, numbers, strict=True) if n < k)
    if not kept:
        raise GestureBenchError(f"{dataset}: keep_labels {k} keeps no gesture (label 0 is the "
                                f"unlabeled frames; keep_labels {min(numbers) + 1} keeps "
                                f"G{min(numbers)})")
    if k > max(numbers) + 1:
        raise GestureBenchError(f"{dataset}: keep_labels {k} is past every label number (the "
                                f"last is {max(numbers)}; keep_labels {max(numbers) + 1} keeps "
                                "every gesture, as gestures: all does)")
    return kept


def as_name_list(value: Any) -> list[str] | None:
    """``None``, ``"A,B"``, ``"A"`` or a sequence of names → list (``None`` stays ``None``)."""
    if value is None:
        return None
    if isinstance(value, str):
        return [v.strip() for v in value.split(",") if v.strip()]
    return [str(v) for v in value]


#: the file the synthetic generator writes at the root of every tree it makes
GENERATED_MARKER = "synthetic.json"


def is_generated(root: Path) -> bool:
    """Whether ``root`` holds generated data: the generator's marker file is in it or in one
    of its folders (each task folder has one), so that results on it are marked synthetic
    whichever loader reads it, also when task folders were copied into another root."""
    def marked(folder: Path) -> bool:
        try:
            doc = json.loads((folder / GENERATED_MARKER).read_text())
        except (OSError, ValueError):
            return False
        return isinstance(doc, dict) and "params" in doc

    root = Path(root)
    if marked(root):
        return True
    try:
        return any(marked(d) for d in root.iterdir() if d.is_dir())
    except OSError:
        return False


class LoadedDataset(Dataset):
    """A dataset that reads its root once (on first use) into videos, labels and warnings."""

    default_strides: tuple[int, ...] = (4, 8, 16)

    def __init__(self, root: Path, cache_root: Path | str | None) -> None:
        self.root = Path(root).expanduser()
        if not self.synthetic and is_generated(self.root):
            self.synthetic = True  # generated data read by a real dataset's loader
        self._cache = Cache(cache_root) if cache_root is not None else None
        self._warnings: list[str] = []
        self._videos: dict[str, Video] | None = None
        self._labels: dict[str, np.ndarray] = {}
        #: videos of tasks on disk that this instance does not serve (tuning pools only)
        self._pool: dict[str, Video] | None = None

    # ---- subclasses -----------------------------------------------------------------------

    def _load(self, progress: bool) -> None:  # fills _videos, _labels, _warnings
        raise NotImplementedError

    def _load_pool(self) -> dict[str, Video]:
        """Videos (with their labels) of the tasks on disk that are not served; none here."""
        return {}

    # ---- shared ---------------------------------------------------------------------------

    @property
    def cache(self) -> Cache:
        if self._cache is None:
            self._cache = Cache()
        return self._cache

    def load(self, *, progress: bool = False) -> LoadedDataset:
        """Read the root now (frame counts are cached); ``progress`` shows a progress bar."""
        if self._videos is None:
            self._load(progress)
        return self

    def videos(self) -> list[Video]:
        self.load()
        assert self._videos is not None
        return [self._videos[k] for k in sorted(self._videos)]

    def pool_videos(self) -> list[Video]:
        """Served videos plus those of the other tasks on disk, read on first use (their
        frame counts too), so that a suite that never pools them never pays for them."""
        self.load()
        assert self._videos is not None
        if self._pool is None:
            self._pool = self._load_pool()
        merged = {**self._pool, **self._videos}
        return [merged[k] for k in sorted(merged)]

    def video(self, video_id: str) -> Video:
        self.load()
        assert self._videos is not None
        if video_id in self._videos:
            return self._videos[video_id]
        self.pool_videos()
        assert self._pool is not None
        if video_id in self._pool:
            return self._pool[video_id]
        raise KeyError(f"{self.name}: no video {video_id!r}")

    def keep_labels(self, k: int) -> tuple[str, ...]:
        """Label number 0 marks unlabeled frames (JIGSAWS' lead-in, tail and gaps, RARP-45's
        "Other") and number ``n`` is gesture ``Gn``; ``k`` keeps the numbers below ``k``."""
        return labels_below(self.name, self.gesture_ids(), k)

    def gesture_ids(self) -> tuple[str, ...]:
        """Every gesture id of the dataset's label numbering, in number order."""
        raise NotImplementedError

    def labels(self, video: Video) -> np.ndarray:
        self.load()
        if video.id not in self._labels:
            self.pool_videos()
        return self._labels[video.id].copy()

    @property
    def warnings(self) -> list[str]:
        self.load()
        return list(self._warnings)

    def _count_frames(self, path: Path) -> int:
        return cached_frame_count(path, self.cache)

    def _check_task(self, task: str) -> None:
        if task not in self.tasks:
            raise GestureBenchError(f"{self.name}: no task {task!r} here; tasks: "
                                    f"{', '.join(self.tasks) or '(none)'}")


class OneTaskDataset(LoadedDataset):
    """A dataset of one task released as an official train/test split (RARP-45, SAR-RARP50):
    the task, its vocabulary, each video's split, the one-fold rule, the release's frame rate
    and the digest of the label files that :meth:`config` keys by.

    ``_load`` fills ``_split`` (video id → ``train`` or ``test``) and ``_label_files`` (video
    id → the file its labels were read from) besides what :class:`LoadedDataset` needs.
    """

    #: the one task's name
    task = "RARP"
    #: the release's name and frame rate, for the warning about a container that disagrees
    release = ""
    release_fps = 60.0

    def __init__(self, root: Path, cache_root: Path | str | None) -> None:
        super().__init__(root, cache_root)
        self._split: dict[str, str] = {}
        self._label_files: dict[str, Path] = {}

    @property
    def tasks(self) -> tuple[str, ...]:
        return (self.task,)

    def vocabulary(self, task: str) -> Vocabulary:
        self._check_task(task)
        return self.full_vocabulary()

    def full_vocabulary(self) -> Vocabulary:
        raise NotImplementedError

    def split_of(self, video: Video) -> str:
        """``train`` or ``test``: the official split of the folder the video was found in."""
        self.load()
        return self._split[video.id]

    def _frame_rate(self, path: Path, fps: float, warnings: list[str], mismatch: str) -> float:
        """The container's frame rate ``fps`` of ``path``, or the release's where it gives
        none; a rate that differs from the release's is warned about, ending in
        ``mismatch`` (what that means for this dataset's labels)."""
        if not fps > 0:
            warnings.append(f"{path}: container gives no frame rate; assuming "
                            f"{self.release_fps:g}")
            return self.release_fps
        if abs(fps - self.release_fps) > 0.01:
            warnings.append(f"{path}: container says {fps:g} fps, {self.release} is "
                            f"{self.release_fps:g}; {mismatch}")
        return fps

    def _one_fold(self, task: str, scheme: str, train: Sequence[str],
                  test: Iterable[str]) -> list[Fold]:
        """The fold ``scheme`` of ``train`` against ``test``; a split with an empty side
        gives no fold, and a warning."""
        test = tuple(sorted(test))
        if not train or not test:
            side = "test" if not test else "train"
            note = f"{self.name}: the {scheme} split has no {side} video; no fold"
            if note not in self._warnings:
                self._warnings.append(note)
            return []
        return [Fold(scheme, task, tuple(train), test, scheme=scheme)]

    def _label_files_digest(self) -> str:
        """sha256 over every video's id, split, frame count and label file's bytes."""
        self.load()
        assert self._videos is not None
        h = hashlib.sha256()
        for vid in sorted(self._label_files):
            h.update(f"{vid}\0{self._split[vid]}\0{self._videos[vid].n_frames}\0".encode())
            h.update(self._label_files[vid].read_bytes())
            h.update(b"\0")
        return h.hexdigest()


def progress_bar(enabled: bool, description: str, total: int) -> Any:
    """A rich progress bar on stderr; a no-op stand-in off a terminal (where a transient bar
    would leave a blank line) and when disabled (tests, --json)."""
    if not enabled:
        return _NoProgress()
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeRemainingColumn,
    )

    from gesturebench.console import make_console

    console = make_console(stderr=True)
    if not console.is_terminal:
        return _NoProgress()
    bar = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                   TimeRemainingColumn(), transient=True, console=console)
    bar.start()
    bar.add_task(description, total=total)
    return _RichProgress(bar)


class _NoProgress:
    def advance(self) -> None:
        pass

    def close(self) -> None:
        pass


class _RichProgress:
    def __init__(self, bar: Any) -> None:
        self.bar = bar

    def advance(self) -> None:
        self.bar.advance(self.bar.task_ids[0])

    def close(self) -> None:
        self.bar.stop()


def check_scheme(dataset: str, scheme: str, schemes: Sequence[str]) -> str:
    """``scheme`` if ``dataset`` has that fold scheme; else one line, with "did you mean"."""
    if scheme not in schemes:
        from gesturebench.plugins import did_you_mean

        raise GestureBenchError(f"{dataset}: unknown fold scheme {scheme!r}"
                                f"{did_you_mean(scheme, list(schemes))}; known: "
                                f"{', '.join(schemes)}")
    return scheme
