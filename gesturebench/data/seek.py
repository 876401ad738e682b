"""Reading a clip from the middle of a video file by seeking, checked frame by frame.

Why: :func:`~gesturebench.data.video.read_frames` decodes from the video's first frame up to
the clip's last (seeking can land on another frame than asked for, silently), so a tuning
epoch decodes each video about as many times as it has clips: 98 % of a RARP-45 tuning's
decoding is frames before the clips. Here each video is decoded once from the start to
record a hash of every frame (cached by the video's content, kind ``frame-hashes``); a clip
then seeks to its first frame, and every frame it keeps is checked against the hash of the
frame at that index in the sequential decode. A frame that does not match (the seek landed
elsewhere: a key frame, a container's timestamps) sends the clip back to the sequential
reader, so the frames are always those of a decode from the start.
"""

from __future__ import annotations

import hashlib
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from gesturebench.data.video import (
    _open,
    _to_rgb,
    is_frame_source,
    read_frames,
    video_fingerprint,
)

#: bump when the frames hashed or the hash change (it is part of the cache key)
HASHER_VERSION = "cv2-bgr-blake2b64-v1"
#: a clip that starts within this many frames of the video's start is read from the start
NEAR_START = 48
CACHE_KIND = "frame-hashes"


def frame_hashes(path: Path | str) -> np.ndarray:
    """A 64-bit hash of every decoded frame (BGR, as OpenCV returns it), in decode order:
    one pass from the start, ``grab()`` and ``retrieve()`` each frame."""
    out: list[int] = []
    with _open(path) as cap:
        while cap.grab():
            ok, frame = cap.retrieve()
            out.append(_hash(frame) if ok and frame is not None else 0)
    return np.asarray(out, dtype=np.uint64)


def _hash(frame: np.ndarray) -> int:
    digest = hashlib.blake2b(np.ascontiguousarray(frame).data, digest_size=8).digest()
    return int.from_bytes(digest, "little")


def cached_frame_hashes(path: Path | str, cache: Any = None) -> np.ndarray:
    """:func:`frame_hashes`, kept in the cache by the video's fingerprint and OpenCV's
    version; a damaged entry is recomputed. ``cache``: a :class:`~gesturebench.cache.Cache`
    (``None``: the default one)."""
    from gesturebench.cache import Cache, content_key

    cache = cache if cache is not None else Cache()
    key = content_key({"fingerprint": video_fingerprint(path), "hasher": HASHER_VERSION,
                       "cv2": cv2.__version__})
    with cache.lock(CACHE_KIND, key):
        entry = cache.get(CACHE_KIND, key)
        if entry is not None:
            try:
                return np.load(entry / "hashes.npy", allow_pickle=False)
            except (OSError, ValueError):
                cache.discard(CACHE_KIND, key)
        hashes = frame_hashes(path)
        with cache.writer(CACHE_KIND, key, meta={"video": Path(path).name,
                                                 "frames": int(hashes.size)}) as d:
            np.save(d / "hashes.npy", hashes)
    return hashes


def read_frames_seeking(path: Path | str, indices: Sequence[int], size: int | None,
                        hashes: np.ndarray) -> tuple[np.ndarray, bool]:
    """:func:`~gesturebench.data.video.read_frames` of a video file whose frame
    ``hashes`` are known: seek to the first wanted frame, check each wanted frame's hash.
    Returns the frames and whether the seek held (else they came from the start)."""
    idx = np.asarray(indices, dtype=np.int64).reshape(-1)
    first = int(idx.min()) if idx.size else 0
    if first < NEAR_START or is_frame_source(path) or int(idx.max()) >= hashes.size:
        return read_frames(path, indices, size), False
    wanted = np.unique(idx)
    got: dict[int, np.ndarray] = {}
    with _open(path) as cap:
        if cap.set(cv2.CAP_PROP_POS_FRAMES, first):
            at = first - 1  # the frame the last grab() stands on, if the seek held
            for want in wanted.tolist():
                while at < want and cap.grab():
                    at += 1
                ok, frame = cap.retrieve() if at == want else (False, None)
                if not ok or frame is None or _hash(frame) != int(hashes[want]):
                    break
                got[want] = _to_rgb(frame, size)
    if len(got) < wanted.size:
        return read_frames(path, indices, size), False
    return np.stack([got[int(i)] for i in idx]), True


#: a video whose first seeks all land elsewhere is read from the start from then on
GIVE_UP_AFTER = 3


class ClipReader:
    """A dataset's clips read by seeking (:func:`read_frames_seeking`), each video's hashes
    taken once (in the cache) when its first clip past the start is read; a video whose
    first ``GIVE_UP_AFTER`` seeks all miss is read from the start after them. Safe to call
    from reader threads. ``seeks`` and ``fallbacks`` count how the clips were read."""

    def __init__(self, paths: dict[str, Path], cache: Any = None) -> None:
        self.paths = paths
        self.cache = cache
        self.seeks = self.fallbacks = 0
        self._hashes: dict[str, np.ndarray] = {}
        self._misses: dict[str, int] = dict.fromkeys(paths, 0)  # -1: a seek held
        self._locks: dict[str, threading.Lock] = {v: threading.Lock() for v in paths}
        self._count = threading.Lock()

    def __call__(self, video_id: str, frames: Sequence[int], size: int | None) -> np.ndarray:
        path = self.paths[video_id]
        if is_frame_source(path) or min(frames) < NEAR_START \
                or self._misses[video_id] >= GIVE_UP_AFTER:
            return read_frames(path, frames, size)
        with self._locks[video_id]:
            if video_id not in self._hashes:
                self._hashes[video_id] = cached_frame_hashes(path, self.cache)
        out, held = read_frames_seeking(path, frames, size, self._hashes[video_id])
        with self._count:
            if held:
                self.seeks += 1
                self._misses[video_id] = -1
            else:
                self.fallbacks += 1
                if self._misses[video_id] >= 0:
                    self._misses[video_id] += 1
        return out


__all__ = ["CACHE_KIND", "GIVE_UP_AFTER", "ClipReader", "HASHER_VERSION", "NEAR_START",
           "cached_frame_hashes", "frame_hashes", "read_frames_seeking"]
