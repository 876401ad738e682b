"""Writes a tiny ``folders`` dataset: the tests' fixture, and the data of suite.yaml in CI.

    python tests/write_fixture.py OUT     (OUT must not exist yet)

Each frame is the colour of its gesture plus noise, so that even a tiny encoder has something
to learn.
"""

import sys
from pathlib import Path

import cv2
import numpy as np

from gesturebench.cache import atomic_write_text

GESTURES = {"G1": "reaching for the needle", "G2": "pushing the needle through",
            "G3": "pulling the suture"}
SEGMENTS = [(3, 12, "G1"), (12, 21, "G2"), (21, 30, "G3")]  # frames 0-2: unlabeled
COLOURS = {"G1": (200, 40, 40), "G2": (40, 200, 40), "G3": (40, 40, 200), None: (128,) * 3}
N_FRAMES = 30


def write_video(path: Path, *, seed: int, fps: float = 10.0, size: tuple[int, int] = (32, 24)
                ) -> None:
    rng = np.random.default_rng(seed)
    part = path.with_name(f".{path.stem}.part.avi")  # OpenCV picks the container by suffix
    writer = cv2.VideoWriter(str(part), cv2.VideoWriter_fourcc(*"MJPG"), fps, size)
    for frame in range(N_FRAMES):
        gesture = next((g for a, b, g in SEGMENTS if a <= frame < b), None)
        noise = rng.integers(-30, 30, (size[1], size[0], 3))
        writer.write(np.clip(np.array(COLOURS[gesture]) + noise, 0, 255).astype(np.uint8))
    writer.release()
    part.replace(path)  # complete files only


def write_dataset(root: Path, *, tasks: tuple[str, ...] = ("Knot_Tying", "Suturing"),
                  users: tuple[str, ...] = ("A", "B", "C")) -> Path:
    root.mkdir(parents=True)
    atomic_write_text(root / "gestures.csv", "id,description\n"
                      + "".join(f"{g},{d}\n" for g, d in GESTURES.items()))
    for t, task in enumerate(tasks):
        (root / task).mkdir()
        for u, user in enumerate(users):
            write_video(root / task / f"{user}_001.avi", seed=10 * t + u)
            atomic_write_text(root / task / f"{user}_001.csv", "start,end,gesture\n"
                              + "".join(f"{a},{b},{g}\n" for a, b, g in SEGMENTS))
    return root


if __name__ == "__main__":
    print(write_dataset(Path(sys.argv[1])))
