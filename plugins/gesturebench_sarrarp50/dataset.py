"""The SAR-RARP50 dataset: the published layout (:mod:`.layout`), 10 Hz labels (:mod:`.labels`).

Gesture texts are the paper's RARP-45 texts: the two datasets name the same seven gestures and
"other" (SAR-RARP50's class ids 1-7 are RARP-45's), so ``keep_labels`` means the same on both
(label number 0 is "other", number ``n`` is ``Gn``).

``other: class`` (the default) makes "other" a class of its own, gesture ``G0``, as the
challenge scores it (8 classes); only the frames no annotation covers are unlabeled then.
``other: unlabeled`` treats "other" frames as unlabeled, as the paper treats RARP-45's.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from gesturebench.data.video import VideoDecodeError, probe
from gesturebench.errors import DataError, GestureBenchError
from gesturebench.interfaces import Fold, Video, Vocabulary
from gesturebench_jigsaws.base import (
    OneTaskDataset,
    check_int,
    check_scheme,
    check_unlabeled,
    progress_bar,
    reject_unknown_options,
)
from gesturebench_jigsaws.gestures import gesture, rarp45_vocabulary

from . import labels as L
from . import layout

FPS = 60.0
TASK = "RARP"
SCHEMES = ("official", "cv")


OTHER = "G0"  #: the gesture id of "other" under ``other: class`` (class id 0)
OTHER_POLICIES = ("class", "unlabeled")


def vocabulary(other: str = "class") -> Vocabulary:
    """G1-G7 with the paper's RARP-45 texts; "other" is gesture G0 before them
    (``other: class``), or the lead-in/tail text of unlabeled frames (``unlabeled``)."""
    rarp = rarp45_vocabulary()
    if other == "unlabeled":
        return rarp
    return Vocabulary((gesture(OTHER, rarp.lead_in or "other"), *rarp.gestures))


def cv_folds(task: str, train_ids: list[str], k: int) -> list[Fold]:
    """``k`` folds over the training videos (``cv1`` .. ``cvk``), contiguous in id order;
    fragments of one video (``video_11_1``, ``video_11_2``) stay in one fold."""
    groups: dict[str, list[str]] = {}
    for vid in sorted(train_ids):
        parts = vid.split("_")
        groups.setdefault("_".join(parts[:2]), []).append(vid)
    names = sorted(groups)
    if len(names) < k:
        raise GestureBenchError(f"sar-rarp50: cv_folds {k} needs at least {k} training "
                                f"videos, found {len(names)}")
    chunks = np.array_split(np.arange(len(names)), k)
    folds = []
    for i, chunk in enumerate(chunks, start=1):
        test = sorted(v for j in chunk for v in groups[names[j]])
        train = tuple(v for v in sorted(train_ids) if v not in set(test))
        folds.append(Fold(f"cv{i}", task, train, tuple(test), scheme="cv"))
    return folds


class SarRarp50Dataset(OneTaskDataset):
    """SAR-RARP50 videos with per-frame labels; the ``official`` split, or k-fold CV.

    ``cv_folds: k`` makes ``cv`` (folds ``cv1``..``cvk`` over the training videos; the
    official test videos are in none) the default scheme; ``official`` stays available.
    ``other``: "other" is a ``class`` (G0, the challenge's 8 classes) or ``unlabeled``.
    ``unlabeled``: ``drop`` the unlabeled frames (unannotated, and "other" under ``other:
    unlabeled``), or keep them as one ``class``.
    """

    name = "sar-rarp50"
    task, release, release_fps = TASK, "SAR-RARP50", FPS
    default_strides = (6, 15, 30)
    OPTIONS = ("root", "unlabeled", "other", "tolerance", "cv_folds", "cache_root")

    def __init__(self, root: Path | str, unlabeled: str = "drop", tolerance: int = 12,
                 cv_folds: int | None = None, cache_root: Path | str | None = None,
                 other: str = "class", **unknown: Any) -> None:
        reject_unknown_options(self.name, unknown, self.OPTIONS)
        super().__init__(Path(root), cache_root)
        if not self.root.is_dir():
            raise DataError(f"{self.name}: root {self.root} is not a directory")
        self.unlabeled = check_unlabeled(self.name, unlabeled)
        if other not in OTHER_POLICIES:
            raise GestureBenchError(f"{self.name}: other must be one of "
                                    f"{', '.join(OTHER_POLICIES)}, got {other!r}")
        self.other = other
        self.tolerance = check_int(self.name, "tolerance", tolerance, minimum=0)
        self.cv_folds = None if cv_folds is None else check_int(self.name, "cv_folds",
                                                                cv_folds, minimum=2)

    def _load(self, progress: bool) -> None:
        found = layout.find_videos(self.root)
        if not found:
            raise DataError(f"{self.name}: no video folder ({layout.VIDEO_DIR_PREFIX}*/"
                            f"{layout.VIDEO_FILE}) under {self.root}")
        index = {g: i for i, g in enumerate(vocabulary(self.other).ids)}
        videos: dict[str, Video] = {}
        warnings: list[str] = []
        bar = progress_bar(progress, f"{self.name}: counting frames", len(found))
        try:
            for f in found:
                bar.advance()
                annotations = L.parse_action_discrete(f.labels)
                fps = probe(f.video).fps
                fps = self._frame_rate(f.video, fps, warnings, "one annotation holds "
                                       f"{L.annotation_period(fps)} frames")
                n_frames = self._count_frames(f.video)
                if n_frames == 0:
                    raise VideoDecodeError(f.video, "no frame decodes")
                ids = L.expand(annotations, f.labels, n_frames, fps, self.tolerance, warnings)
                videos[f.id] = Video(f.id, self.task, f.id, "", f.video, fps, n_frames)
                self._labels[f.id] = L.to_labels(ids, index)
                self._split[f.id] = f.split
                self._label_files[f.id] = f.labels
                if f.split == "train" and layout.official_split(f.id) == "test":
                    warnings.append(f"{f.video.parent}: {f.id} is an official test video "
                                    "(41-50), but no folder above it is a test folder "
                                    "(test/, testing_set/, ...); here it trains")
        finally:
            bar.close()
        self._warnings = warnings
        self._videos = videos

    def full_vocabulary(self) -> Vocabulary:
        return vocabulary(self.other)

    def gesture_ids(self) -> tuple[str, ...]:
        """G0 ("other", under ``other: class``) and G1..G7: class id ``n`` is ``Gn``."""
        return vocabulary(self.other).ids

    def folds(self, task: str, scheme: str | None = None) -> list[Fold]:
        """``official`` (test folders test, the rest train) or ``cv`` (``cv_folds`` folds of
        the training videos); the default is ``cv`` when ``cv_folds`` is set."""
        self._check_task(task)
        scheme = scheme or ("cv" if self.cv_folds else "official")
        check_scheme(self.name, scheme, SCHEMES)
        ids = [v.id for v in self.videos()]
        train = [i for i in ids if self._split[i] == "train"]
        if scheme == "cv":
            if not self.cv_folds:
                raise GestureBenchError(f"{self.name}: fold scheme 'cv' needs cv_folds")
            return cv_folds(task, train, self.cv_folds)
        test = [i for i in ids if self._split[i] == "test"]
        return self._one_fold(task, "official", train, test)

    def config(self) -> dict[str, Any]:
        return {"name": self.name, "unlabeled": self.unlabeled, "other": self.other,
                "tolerance": self.tolerance, "cv_folds": self.cv_folds,
                "labels": self._label_files_digest()}

    # ---- generated data ---------------------------------------------------------------------

    @classmethod
    def generate(cls, out: Path, options: Mapping[str, Any], *, progress: bool = False,
                 overwrite: bool = False) -> str:
        """``gesturebench data synth OUT --dataset sar-rarp50``: generated data in the
        published layout (:mod:`.synth`)."""
        from .synth import generate

        return generate(Path(out), dict(options), progress=progress, overwrite=overwrite)

    @classmethod
    def write_fixture(cls, out: Path, **options: Any) -> Path:
        """The small real-layout tree with the release's quirks (:mod:`.fixture`)."""
        from .fixture import write_fixture

        return write_fixture(Path(out), **options)
