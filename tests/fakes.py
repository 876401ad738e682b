"""Small in-memory stand-ins for protocol and planner tests (no video files needed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gesturebench.interfaces import UNLABELED, Dataset, Fold, Gesture, Video, Vocabulary

TASK_GESTURES = {"Suturing": ["G1", "G2", "G3", "G4", "G5", "G6", "G8", "G9", "G10", "G11"],
                 "Knot_Tying": ["G1", "G11", "G12", "G13", "G14", "G15"]}


class FakeDataset(Dataset):
    name = "fake"

    def __init__(self, users: str = "BCDE", trials: int = 2, frames: int = 40) -> None:
        self._videos = [Video(f"{t}_{u}{i:03d}", t, u, f"{i:03d}", Path(f"/nowhere/{t}_{u}{i}.avi"),
                              30.0, frames)
                        for t in TASK_GESTURES for u in users for i in range(1, trials + 1)]
        self._videos.sort(key=lambda v: v.id)
        self._frames = frames

    @property
    def tasks(self) -> tuple[str, ...]:
        return tuple(TASK_GESTURES)

    def videos(self) -> list[Video]:
        return list(self._videos)

    def vocabulary(self, task: str) -> Vocabulary:
        return Vocabulary(tuple(Gesture(g, f"text of {g}", f"Gesture {g[1:]}")
                                for g in TASK_GESTURES[task]), "lead in", "tail")

    def labels(self, video: Video) -> np.ndarray:
        n = len(self.vocabulary(video.task))
        y = np.repeat(np.arange(self._frames // 4) % n, 4)
        y[:2] = UNLABELED
        return y

    def folds(self, task: str, scheme: str | None = None) -> list[Fold]:
        vids = [v for v in self._videos if v.task == task]
        users = sorted({v.user for v in vids})
        return [Fold(u, task, tuple(v.id for v in vids if v.user != u),
                     tuple(v.id for v in vids if v.user == u)) for u in users]
