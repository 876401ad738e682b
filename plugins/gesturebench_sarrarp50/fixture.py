"""A tiny SAR-RARP50 tree in the published layout, with the quirks of the real release.

``gesturebench.testing.write_fixture("sar-rarp50", out)`` writes it (the kit finds this
writer through the dataset's ``fixture`` capability, never by importing this plugin). Every
frame of a video shows its index as its grey level (``4 * i mod 256``), so a test can tell
which frame was decoded. The quirks: ``video_01``'s labels end with a blank line,
``video_02`` is longer than its labels (its last 24 frames are unannotated), ``video_41`` is
shorter than its labels (its last row starts after the video's end, the one before is
clamped), split folders are ``train1/``, ``train2/`` and ``test/`` as the challenge toolkit
unpacks them, and one video folder also holds the toolkit's ``rgb/`` frames.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from gesturebench.cache import atomic_folder
from gesturebench.errors import GestureBenchError

from .layout import LABELS_FILE, VIDEO_FILE

FPS = 60.0
PERIOD = 6  #: frames per annotation (10 Hz at 60 fps)
#: video id -> (split folder, decodable frames, class id of each 10 Hz annotation)
FIXTURE: dict[str, tuple[str, int, tuple[int, ...]]] = {
    "video_01": ("train1", 60, (0, 1, 1, 2, 2, 3, 3, 0, 0, 0)),
    "video_03": ("train1", 48, (1, 2, 3, 4, 4, 5, 6, 7)),
    "video_02": ("train2", 72, (0, 1, 2, 2, 3, 4, 7, 7)),  # longer than its labels
    "video_41": ("test", 51, (0, 1, 2, 3, 3, 4, 5, 5, 6, 6)),  # shorter than its labels
}
TRAILING_BLANK = "video_01"  #: its labels file ends with an empty line


def frame_value(i: int) -> int:
    return (i * 4) % 256


def _write_video(path: Path, n_frames: int) -> None:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), FPS, (32, 24))
    if not writer.isOpened():
        raise GestureBenchError(f"fixture: OpenCV cannot write MJPG video {path}")
    for i in range(n_frames):
        writer.write(np.full((24, 32, 3), frame_value(i), np.uint8))
    writer.release()


def write_tree(dest: Path) -> None:
    for vid, (split, n_frames, classes) in FIXTURE.items():
        folder = dest / split / vid
        folder.mkdir(parents=True)
        _write_video(folder / VIDEO_FILE, n_frames)
        text = "".join(f"{k * PERIOD:09d},{c}\n" for k, c in enumerate(classes))
        if vid == TRAILING_BLANK:
            text += "\n"
        (folder / LABELS_FILE).write_text(text)
    rgb = dest / "test" / "video_41" / "rgb"
    rgb.mkdir()
    cv2.imwrite(str(rgb / "000000000.png"), np.zeros((24, 32, 3), np.uint8))


def write_fixture(out: Path) -> Path:
    """Write the fixture tree at ``out`` (which must not exist or be empty), atomically."""
    out = Path(out)
    with atomic_folder(out, what="fixture") as scratch:
        write_tree(scratch)
    return out
