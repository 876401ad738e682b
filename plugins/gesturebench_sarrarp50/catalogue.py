"""A data-free stand-in of SAR-RARP50 for planning (``run --dry-run`` without the data).

It lists the release's structure: videos 1-40 train and 41-50 test (the official split),
60 fps, one task; the training archive's fragments (``video_11_1``) are not modelled. Its
videos point nowhere: a catalogue can be planned, never run.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from gesturebench.errors import DataError
from gesturebench.interfaces import Dataset, Fold, Video, Vocabulary
from gesturebench_jigsaws.base import labels_below

from .dataset import FPS, TASK, cv_folds, vocabulary

TRAIN = tuple(f"video_{i:02d}" for i in range(1, 41))
TEST = tuple(f"video_{i:02d}" for i in range(41, 51))


class SarRarp50Catalogue(Dataset):
    name = "sar-rarp50"
    catalogue = True

    def __init__(self, unlabeled: str = "drop", cv_folds: int | None = None,
                 other: str = "class") -> None:
        self.unlabeled = unlabeled
        self.cv_folds = cv_folds
        self.other = other
        self._videos = [Video(v, TASK, v, "", Path("/catalogue"), FPS, 0) for v in TRAIN + TEST]

    @property
    def tasks(self) -> tuple[str, ...]:
        return (TASK,)

    def videos(self) -> list[Video]:
        return list(self._videos)

    def labels(self, video: Video) -> np.ndarray:
        raise DataError(f"{self.name}: planned from the catalogue; no data to read")

    def vocabulary(self, task: str) -> Vocabulary:
        return vocabulary(self.other)

    def keep_labels(self, k: int) -> tuple[str, ...]:
        return labels_below(self.name, vocabulary(self.other).ids, k)

    def folds(self, task: str, scheme: str | None = None) -> list[Fold]:
        if (scheme or ("cv" if self.cv_folds else "official")) == "cv":
            return cv_folds(task, list(TRAIN), int(self.cv_folds or 5))
        return [Fold("official", task, TRAIN, TEST, scheme="official")]

    def config(self) -> dict[str, Any]:
        return {"name": self.name, "catalogue": True, "cv_folds": self.cv_folds,
                "other": self.other}


def sarrarp50_catalogue(unlabeled: str = "drop", cv_folds: int | None = None,
                        other: str = "class", **_: Any) -> Dataset:
    return SarRarp50Catalogue(unlabeled, cv_folds, other)
