"""Helpers that build tiny dataset trees in the real JIGSAWS and RARP-45 layouts.

Videos are written with OpenCV (MJPG) and encode their frame index as the grey level of the
whole frame (``frame_value(i)``), so a test can tell which frame was decoded.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import cv2
import numpy as np


def frame_value(i: int) -> int:
    """Grey level of frame ``i`` in the fixture videos (distinct for i < 64)."""
    return (i * 4) % 256


def write_video(path: Path, n_frames: int, *, fps: float = 30.0, width: int = 32,
                height: int = 24, codec: str = "MJPG") -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*codec), fps, (width, height))
    assert writer.isOpened(), path
    for i in range(n_frames):
        writer.write(np.full((height, width, 3), frame_value(i), np.uint8))
    writer.release()
    return path


def decoded_index(frame: np.ndarray) -> int:
    """The frame index a fixture frame shows (inverse of :func:`frame_value`, i < 64)."""
    return int(round(float(frame.mean()) / 4))


def write_jigsaws(root: Path, videos: Iterable[tuple[str, str, str, int, str | None]], *,
                  captures: tuple[int, ...] = (1,), fps: float = 30.0) -> Path:
    """``videos``: (task, user, trial, n_frames, transcription text or None) per trial."""
    root = Path(root)
    for task, user, trial, n_frames, text in videos:
        for capture in captures:
            write_video(root / task / "video" / f"{task}_{user}{trial}_capture{capture}.avi",
                        n_frames, fps=fps)
        if text is not None:
            t = root / task / "transcriptions" / f"{task}_{user}{trial}.txt"
            t.parent.mkdir(parents=True, exist_ok=True)
            t.write_text(text)
    return root


def write_transcription(root: Path, task: str, user: str, trial: str, text: str) -> Path:
    t = Path(root) / task / "transcriptions" / f"{task}_{user}{trial}.txt"
    t.parent.mkdir(parents=True, exist_ok=True)
    t.write_text(text)
    return t


def rarp_video_dir(root: Path, split: str, video: str, *, inner: bool = True) -> Path:
    base = Path(root) / f"RARP-45_{split}"
    return (base / split if inner else base) / video / "DVC"


def write_rarp(root: Path, videos: Iterable[tuple[str, str, int, str | None]], *,
               fps: float = 60.0, inner: bool = True) -> Path:
    """``videos``: (split, video id, n_frames, segments text or None)."""
    for split, video, n_frames, text in videos:
        d = rarp_video_dir(root, split, video, inner=inner)
        write_video(d / "EndoscopeImageMemory_0_sync.avi", n_frames, fps=fps)
        if text is not None:
            (d / "EndoscopeImageMemory_0_sync.segments.txt").write_text(text)
    return Path(root)
