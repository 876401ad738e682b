"""Data-free stand-ins of JIGSAWS, RARP-45 and the synthetic data, for planning (``run
--dry-run`` without data) and for ``validate``'s fold and task checks.

They list the standard structure (tasks, users B–I with five trials each, the task grammars,
RARP-45's 26/10 official split; for the synthetic data, what the generator's options make) so
that protocols can expand folds and count stages. Their videos point nowhere: a catalogue can
be planned, never run.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from gesturebench.errors import DataError
from gesturebench.interfaces import Dataset, Fold, Video, Vocabulary

from .base import as_name_list, labels_below
from .gestures import jigsaws_vocabulary, rarp45_vocabulary

#: gestures that occur in each JIGSAWS task's transcriptions
TASK_GRAMMARS = {
    "Suturing": ("G1", "G2", "G3", "G4", "G5", "G6", "G8", "G9", "G10", "G11"),
    "Knot_Tying": ("G1", "G11", "G12", "G13", "G14", "G15"),
    "Needle_Passing": ("G1", "G2", "G3", "G4", "G5", "G6", "G8", "G11"),
}
USERS = "BCDEFGHI"
TRIALS = 5
#: frames of a catalogue video: the mean length the paper gives (its dataset table: JIGSAWS
#: 9488 s in 103 videos at 30 fps, RARP-45 10526 s in 36 videos at 60 fps), so that
#: ``--estimate`` can count a plan's frames without the data
JIGSAWS_MEAN_FRAMES = round(9488 / 103 * 30)
RARP45_MEAN_FRAMES = round(10526 / 36 * 60)


class _Catalogue(Dataset):
    catalogue = True

    def __init__(self, name: str, videos: list[Video], folds: dict[str, list[Fold]],
                 vocabularies: dict[str, Vocabulary], unlabeled: str,
                 full: Vocabulary, pool: list[Video] | None = None) -> None:
        self.name = name
        self._videos = sorted(videos, key=lambda v: v.id)
        self._pool = sorted(pool or [], key=lambda v: v.id)
        self._folds = folds
        self._vocabularies = vocabularies
        self.unlabeled = unlabeled
        self._full = full
        self._gesture_ids = full.ids

    @property
    def tasks(self) -> tuple[str, ...]:
        return tuple(self._folds)

    def videos(self) -> list[Video]:
        return list(self._videos)

    def pool_videos(self) -> list[Video]:
        return sorted(self._videos + self._pool, key=lambda v: v.id)

    def full_vocabulary(self) -> Vocabulary:
        return self._full

    def video(self, video_id: str) -> Video:
        for v in self.pool_videos():
            if v.id == video_id:
                return v
        raise KeyError(f"{self.name}: no video {video_id!r}")

    def keep_labels(self, k: int) -> tuple[str, ...]:
        """Label 0 is unlabeled and ``n`` is ``Gn``, as in the datasets themselves."""
        return labels_below(self.name, self._gesture_ids, k)

    def labels(self, video: Video) -> np.ndarray:
        raise DataError(f"{self.name}: planned from the catalogue; no data to read")

    def vocabulary(self, task: str) -> Vocabulary:
        return self._vocabularies[task]

    def folds(self, task: str, scheme: str | None = None) -> list[Fold]:
        return list(self._folds[task])

    def config(self) -> dict[str, Any]:
        return {"name": self.name, "catalogue": True}


def jigsaws_catalogue(tasks: Any = None, unlabeled: str = "drop", g14_text: str = "jigsaws",
                      **_: Any) -> Dataset:
    """Served ``tasks`` (default: all three); the others are in the tuning pool, as a
    release on disk would have them."""
    wanted = as_name_list(tasks) or list(TASK_GRAMMARS)
    return _jigsaws_layout("jigsaws", TASK_GRAMMARS, wanted, list(TASK_GRAMMARS), USERS,
                           TRIALS, 30.0, JIGSAWS_MEAN_FRAMES, unlabeled, g14_text)


def synthetic_catalogue(tasks: Any = ("Suturing", "Knot_Tying"), extra_tasks: Any = None,
                        unlabeled: str = "drop", g14_text: str = "jigsaws", **options: Any
                        ) -> Dataset:
    """What the generator's options make, without generating it: every user letter of
    ``users`` with ``trials`` trials of each of ``tasks`` (served) and ``extra_tasks`` (the
    tuning pool only), each of the mean length of ``min_seconds`` and ``max_seconds``. A
    tree on disk made with other options is read as it is (with a warning), but a suite's
    fold and task names are checked against its own options: give the ones it was made
    with."""
    from .synth_params import GRAMMARS
    from .synthetic import SyntheticDataset, synth_params

    params = synth_params("synthetic", tasks=tasks, extra_tasks=extra_tasks, **{
        k: v for k, v in options.items() if k in SyntheticDataset.GENERATOR_OPTIONS})
    served = as_name_list(tasks) or list(params.tasks)
    frames = round((params.min_seconds + params.max_seconds) / 2 * params.fps)
    return _jigsaws_layout("synthetic", GRAMMARS, served, list(params.tasks),
                           params.user_letters, params.trials, params.fps, frames, unlabeled,
                           g14_text)


def _jigsaws_layout(name: str, grammars: dict[str, tuple[str, ...]], wanted: list[str],
                    on_disk: list[str], users: str, trials: int, fps: float, frames: int,
                    unlabeled: str, g14_text: str) -> Dataset:
    """A JIGSAWS-layout catalogue: ``trials`` videos per user of each task ``on_disk``, LOUO
    folds for the ``wanted`` ones and the rest in the tuning pool, as the loader reads such a
    tree (a task of one user has no fold: it would have nothing to train on)."""
    unknown = [t for t in wanted if t not in on_disk]
    if unknown:
        raise DataError(f"{name}: unknown task {unknown[0]!r}; known: {', '.join(on_disk)}")
    videos, pool, folds, vocabs = [], [], {}, {}
    for task in on_disk:
        vids = [Video(f"{task}_{u}{t:03d}", task, u, f"{t:03d}", Path("/catalogue"), fps,
                      frames) for u in users for t in range(1, trials + 1)]
        vocabs[task] = jigsaws_vocabulary(grammars[task], g14_text)
        if task not in wanted:
            pool += vids
            continue
        videos += vids
        folds[task] = [Fold(u, task, tuple(v.id for v in vids if v.user != u),
                            tuple(v.id for v in vids if v.user == u))
                       for u in users if len(users) > 1]
    folds = {t: folds[t] for t in wanted if t in folds}
    return _Catalogue(name, videos, folds, vocabs, unlabeled,
                      jigsaws_vocabulary(g14_text=g14_text), pool)


def rarp45_catalogue(unlabeled: str = "drop", **_: Any) -> Dataset:
    train = [f"train_{i:02d}" for i in range(1, 27)]
    test = [f"test_{i:02d}" for i in range(1, 11)]
    videos = [Video(v, "RARP", v, "1", Path("/catalogue"), 60.0, RARP45_MEAN_FRAMES)
              for v in train + test]
    folds = {"RARP": [Fold("official", "RARP", tuple(train), tuple(test), scheme="official")]}
    catalogue = _Catalogue("rarp45", videos, folds, {"RARP": rarp45_vocabulary()}, unlabeled,
                           rarp45_vocabulary())
    catalogue.default_strides = (6, 15, 30)  # Rarp45Dataset.default_strides: tuning clips
    return catalogue
