"""Clips read by seeking into a video file are the frames of a decode from the start, or
come from one: every kept frame is checked against the sequential decode's hash."""

from __future__ import annotations

import threading
from pathlib import Path

import cv2
import numpy as np
import pytest

from gesturebench.cache import Cache
from gesturebench.data import seek
from gesturebench.data.video import read_frames

N_FRAMES = 240


def write_noise_video(path: Path, codec: str) -> Path:
    """Every frame different (seeded noise), so a frame from the wrong index shows."""
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*codec), 30.0, (48, 32))
    assert writer.isOpened()
    for i in range(N_FRAMES):
        writer.write(np.random.default_rng(i).integers(0, 256, (32, 48, 3), dtype=np.uint8))
    writer.release()
    return path


@pytest.fixture(scope="module", params=["MJPG", "XVID"])
def video(request, tmp_path_factory) -> Path:
    return write_noise_video(tmp_path_factory.mktemp("seek") / f"v_{request.param}.avi",
                             request.param)


def clips(rng: np.random.Generator, n: int) -> list[list[int]]:
    """Clips as the tuning sampler makes them: 16 frames at a stride, anywhere."""
    out = []
    for _ in range(n):
        stride = int(rng.choice([1, 2, 4]))
        start = int(rng.integers(0, N_FRAMES - 16 * stride))
        out.append([start + k * stride for k in range(16)])
    return out


def test_a_seeking_clip_is_the_sequential_decode(video, tmp_path):
    reader = seek.ClipReader({"v": video}, Cache(tmp_path / "cache"))
    for frames in clips(np.random.default_rng(0), 12) + [[200, 100, 150, 100]]:
        for size in (None, 24):
            assert np.array_equal(reader("v", frames, size), read_frames(video, frames, size))
    if video.name.endswith("MJPG.avi"):  # every frame a key frame: the seek holds
        assert reader.seeks > 0
    assert reader.seeks + reader.fallbacks == 2 * sum(
        min(f) >= seek.NEAR_START for f in clips(np.random.default_rng(0), 12) + [[200]])


def test_a_seek_that_lands_elsewhere_falls_back_to_the_start(video, monkeypatch):
    hashes = seek.frame_hashes(video)
    assert hashes.size == N_FRAMES and len(set(hashes.tolist())) == N_FRAMES
    frames = list(range(100, 132, 2))
    expected = read_frames(video, frames, None)
    real_set = cv2.VideoCapture.set

    def off_by_one(cap, prop, value):  # a container whose timestamps mislead the seek
        return real_set(cap, prop, value + 1 if prop == cv2.CAP_PROP_POS_FRAMES else value)

    monkeypatch.setattr(cv2.VideoCapture, "set", off_by_one)
    got, held = seek.read_frames_seeking(video, frames, None, hashes)
    assert not held and np.array_equal(got, expected)
    monkeypatch.undo()
    got, held = seek.read_frames_seeking(video, frames, None, hashes)
    assert np.array_equal(got, expected)
    shifted = np.roll(hashes, 1)  # hashes of another decode: nothing checks, all from the start
    got, held = seek.read_frames_seeking(video, frames, None, shifted)
    assert not held and np.array_equal(got, expected)


def test_hashes_are_cached_by_content_and_a_damaged_entry_is_recomputed(video, tmp_path,
                                                                      monkeypatch):
    cache = Cache(tmp_path / "cache")
    first = seek.cached_frame_hashes(video, cache)
    calls = []
    real = seek.frame_hashes
    monkeypatch.setattr(seek, "frame_hashes", lambda p: calls.append(p) or real(p))
    assert np.array_equal(seek.cached_frame_hashes(video, cache), first) and not calls
    (entry,) = (tmp_path / "cache" / seek.CACHE_KIND).glob("*/*/hashes.npy")
    entry.write_bytes(b"not an array")
    assert np.array_equal(seek.cached_frame_hashes(video, cache), first) and len(calls) == 1


def test_reader_threads_share_one_hash_pass(video, tmp_path, monkeypatch):
    calls = []
    real = seek.frame_hashes
    monkeypatch.setattr(seek, "frame_hashes", lambda p: calls.append(p) or real(p))
    reader = seek.ClipReader({"v": video}, Cache(tmp_path / "cache"))
    frames = clips(np.random.default_rng(1), 8)
    frames = [f for f in frames if min(f) >= seek.NEAR_START] or [list(range(60, 76))]
    got: dict[int, np.ndarray] = {}
    threads = [threading.Thread(target=lambda i=i, f=f: got.__setitem__(i, reader("v", f, 24)))
               for i, f in enumerate(frames)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(calls) == 1
    for i, f in enumerate(frames):
        assert np.array_equal(got[i], read_frames(video, f, 24))


def test_a_video_whose_seeks_all_miss_is_read_from_the_start(video, tmp_path, monkeypatch):
    real_set = cv2.VideoCapture.set
    tried = []

    def misleading(cap, prop, value):
        tried.append(value)
        return real_set(cap, prop, value + 1 if prop == cv2.CAP_PROP_POS_FRAMES else value)

    monkeypatch.setattr(cv2.VideoCapture, "set", misleading)
    reader = seek.ClipReader({"v": video}, Cache(tmp_path / "cache"))
    for start in range(60, 160, 10):
        frames = list(range(start, start + 16))
        assert np.array_equal(reader("v", frames, 24), read_frames(video, frames, 24))
    assert len(tried) == reader.fallbacks == seek.GIVE_UP_AFTER and reader.seeks == 0
