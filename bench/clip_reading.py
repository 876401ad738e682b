"""Tuning clips read from a video file: from its first frame, and by seeking, side by side.

Writes a 640x480 MJPG video of a JIGSAWS trial's mean length (2,763 frames at 30 fps), samples
clips as a tuning epoch does (16 frames every 16 x stride, strides 4, 8 and 16, the JIGSAWS
defaults) and reads a random sample of them both ways in one process: every clip from the
video's first frame (:func:`gesturebench.data.video.read_frames`), and by seeking
(:class:`gesturebench.data.seek.ClipReader`) after the video's one hashing pass, timed
apart. It checks that both return the same frames, and prints milliseconds per clip and the
time of one epoch of the video's clips.

    .venv/bin/python bench/clip_reading.py                 # about 2 minutes on 2 cores
    .venv/bin/python bench/clip_reading.py --frames 1000 --clips 10
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
from _machine import cpu_model  # noqa: E402  (bench/ is on sys.path)


def write_video(path: Path, frames: int) -> None:
    """A textured scene that moves, so that MJPG frames have a realistic size."""
    rng = np.random.default_rng(0)
    base = rng.integers(0, 256, (480 + frames, 640, 3), dtype=np.uint8)
    base = cv2.GaussianBlur(base, (7, 7), 0)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (640, 480))
    for i in range(frames):
        writer.write(base[i:i + 480])
    writer.release()


def main() -> int:
    from gesturebench.cache import Cache
    from gesturebench.data.clips import WINDOW_FRAMES
    from gesturebench.data.seek import ClipReader, cached_frame_hashes
    from gesturebench.data.video import read_frames

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=2763)
    p.add_argument("--clips", type=int, default=16, help="clips read each way")
    p.add_argument("--size", type=int, default=224)
    args = p.parse_args()
    cv2.setNumThreads(1)
    with tempfile.TemporaryDirectory() as tmp:
        video = Path(tmp) / "trial_capture1.avi"
        write_video(video, args.frames)
        epoch = [[k * WINDOW_FRAMES * d + j * d for j in range(WINDOW_FRAMES)
                  if k * WINDOW_FRAMES * d + j * d < args.frames]
                 for d in (4, 8, 16) for k in range(-(-args.frames // (WINDOW_FRAMES * d)))]
        rng = np.random.default_rng(1)
        sample = [epoch[i] for i in rng.choice(len(epoch), args.clips, replace=False)]
        times: dict[str, float] = {}
        frames: dict[str, list[np.ndarray]] = {}
        t = time.perf_counter()
        frames["from the start"] = [read_frames(video, c, args.size) for c in sample]
        times["from the start"] = time.perf_counter() - t
        cache = Cache(Path(tmp) / "cache")
        t = time.perf_counter()
        cached_frame_hashes(video, cache)
        hashing = time.perf_counter() - t
        reader = ClipReader({"v": video}, cache)
        t = time.perf_counter()
        frames["seeking"] = [reader("v", c, args.size) for c in sample]
        times["seeking"] = time.perf_counter() - t
        same = all(np.array_equal(a, b) for a, b in zip(frames["from the start"],
                                                        frames["seeking"], strict=True))
    print(f"CPU: {cpu_model()}; {args.frames} frames 640x480 MJPG, {len(epoch)} clips an "
          f"epoch (strides 4, 8, 16), {args.clips} read each way at {args.size} px; "
          f"same frames: {same}; seeks held: {reader.seeks} of "
          f"{reader.seeks + reader.fallbacks}; the hashing pass (once per video, cached): "
          f"{hashing:.1f} s")
    print("| way | ms per clip | one epoch's clips (s) |")
    print("|---|---:|---:|")
    for way, s in times.items():
        per = s / args.clips
        print(f"| {way} | {per * 1e3:.0f} | {per * len(epoch):.0f} |")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
