"""Streamed video decoding: exact frames by grab(), resize/crop, prefetch, errors."""

from __future__ import annotations

import threading
import time

import cv2
import numpy as np
import pytest
from data_fixtures import decoded_index, write_video

from gesturebench.cache import Cache
from gesturebench.data import video as V


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    return write_video(tmp_path_factory.mktemp("video") / "clip.avi", 40, fps=25.0,
                       width=40, height=30)


class _SpyCapture:
    """Wraps cv2.VideoCapture, counting retrieve() calls and failing on any seek."""

    instances: list[_SpyCapture] = []
    real = cv2.VideoCapture

    def __init__(self, *args):
        self.cap = self.real(*args)
        self.retrieves = 0
        self.grabs = 0
        self.instances.append(self)

    def grab(self):
        self.grabs += 1
        return self.cap.grab()

    def retrieve(self, *args):
        self.retrieves += 1
        return self.cap.retrieve(*args)

    def set(self, prop, value):  # pragma: no cover - must never be called
        raise AssertionError(f"seeking is not allowed (set {prop}={value})")

    def __getattr__(self, name):
        return getattr(self.cap, name)


@pytest.fixture
def spy(monkeypatch):
    _SpyCapture.instances = []
    monkeypatch.setattr(V.cv2, "VideoCapture", _SpyCapture)
    return _SpyCapture.instances


def test_probe_and_count(clip):
    info = V.probe(clip)
    assert info == V.VideoInfo(fps=25.0, n_frames=40, width=40, height=30)
    assert V.count_frames(clip) == 40


def test_iter_frames_all_stride_and_rgb(clip):
    frames = list(V.iter_frames(clip))
    assert [i for i, _ in frames] == list(range(40))
    assert all(decoded_index(f) == i for i, f in frames)
    assert frames[0][1].shape == (30, 40, 3) and frames[0][1].dtype == np.uint8
    assert [i for i, _ in V.iter_frames(clip, stride=7)] == [0, 7, 14, 21, 28, 35]


def test_iter_frames_rgb_order(tmp_path):
    path = tmp_path / "red.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (16, 16))
    writer.write(np.dstack([np.zeros((16, 16)), np.zeros((16, 16)),
                            np.full((16, 16), 255)]).astype(np.uint8))  # BGR red
    writer.release()
    (_, frame), = V.iter_frames(path)
    assert frame[..., 0].mean() > 200 and frame[..., 2].mean() < 50  # RGB: red first


def test_indices_use_grab_and_retrieve_only_wanted(clip, spy):
    got = list(V.iter_frames(clip, indices=[3, 3, 10, 20], size=16))
    assert [i for i, _ in got] == [3, 3, 10, 20]
    assert [decoded_index(f) for _, f in got] == [3, 3, 10, 20]
    assert got[0][1].shape == (16, 16, 3)
    (cap,) = spy
    assert cap.retrieves == 3  # the duplicate is decoded once, yielded twice
    assert cap.grabs == 21  # frames 0..20, nothing after the last wanted index


def test_stride_retrieves_only_strided(clip, spy):
    assert len(list(V.iter_frames(clip, stride=10))) == 4
    assert spy[0].retrieves == 4 and spy[0].grabs == 41  # the final grab finds the end


def test_indices_must_be_sorted(clip):
    with pytest.raises(ValueError, match="sorted"):
        list(V.iter_frames(clip, indices=[5, 2]))
    with pytest.raises(ValueError, match="stride"):
        list(V.iter_frames(clip, stride=0))


def test_read_frames_any_order(clip):
    out = V.read_frames(clip, [30, 2, 30, 7], 12)
    assert out.shape == (4, 12, 12, 3) and out.dtype == np.uint8
    assert [decoded_index(f) for f in out] == [30, 2, 30, 7]
    assert V.read_frames(clip, [], 12).shape == (0, 12, 12, 3)


def test_index_past_end_names_file_and_last_good_frame(clip):
    with pytest.raises(V.VideoDecodeError) as err:
        V.read_frames(clip, [5, 45], 8)
    msg = str(err.value)
    assert str(clip) in msg and "frame 45" in msg and "last good frame 39" in msg
    assert err.value.last_good == 39


def test_truncated_video(tmp_path):
    path = write_video(tmp_path / "long.avi", 60, width=64, height=48)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    n = V.count_frames(path)
    assert 0 < n < 60
    with pytest.raises(V.VideoDecodeError, match=f"last good frame {n - 1}"):
        V.read_frames(path, [59], 8)


def test_unreadable_and_missing(tmp_path):
    junk = tmp_path / "junk.avi"
    junk.write_bytes(np.random.default_rng(0).bytes(5000))
    for path in (junk, tmp_path / "missing.avi"):
        with pytest.raises(V.VideoDecodeError, match=str(path.name)):
            list(V.iter_frames(path))
        with pytest.raises(V.VideoDecodeError, match="no frame decoded"):
            V.probe(path)


def test_resize_crop():
    img = np.zeros((30, 90, 3), np.uint8)
    img[:, 30:60] = 200  # the centre third
    out = V.resize_crop(img, 10)
    assert out.shape == (10, 10, 3) and out.dtype == np.uint8
    assert out.min() == 200  # centre crop of a 3:1 frame is the centre third
    tall = V.resize_crop(np.zeros((80, 20, 3), np.uint8), 40)  # growing
    assert tall.shape == (40, 40, 3)
    same = np.arange(16 * 16 * 3, dtype=np.uint8).reshape(16, 16, 3)
    assert np.array_equal(V.resize_crop(same, 16), same)
    with pytest.raises(ValueError):
        V.resize_crop(same, 0)


def test_fingerprint(tmp_path, clip):
    a = V.video_fingerprint(clip)
    assert a == V.video_fingerprint(clip) and len(a) == 64
    copy = tmp_path / "copy.avi"
    copy.write_bytes(clip.read_bytes())
    assert V.video_fingerprint(copy) == a  # content, not name
    copy.write_bytes(clip.read_bytes() + b"\0")
    assert V.video_fingerprint(copy) != a
    big = tmp_path / "big.bin"
    payload = bytearray(np.random.default_rng(1).bytes(5 << 20))
    big.write_bytes(payload)
    first = V.video_fingerprint(big)
    payload[-10] ^= 0xFF  # the last MiB is sampled
    big.write_bytes(payload)
    assert V.video_fingerprint(big) != first


def test_cached_frame_count(tmp_path, clip, monkeypatch):
    cache = Cache(tmp_path / "cache")
    assert V.cached_frame_count(clip, cache) == 40
    monkeypatch.setattr(V, "count_frames", lambda p: pytest.fail("counted again"))
    assert V.cached_frame_count(clip, Cache(tmp_path / "cache")) == 40


def test_prefetch_order_errors_and_early_stop():
    assert list(V.prefetch(iter(range(100)), depth=3)) == list(range(100))

    def boom():
        yield 1
        raise RuntimeError("producer failed")

    it = V.prefetch(boom())
    assert next(it) == 1
    with pytest.raises(RuntimeError, match="producer failed"):
        next(it)

    closed = threading.Event()

    def endless():
        try:
            i = 0
            while True:
                yield i
                i += 1
        finally:
            closed.set()

    before = threading.active_count()
    it = V.prefetch(endless(), depth=2)
    assert [next(it) for _ in range(5)] == list(range(5))
    it.close()
    assert closed.wait(2), "the producer's iterator was not closed"
    deadline = time.time() + 2
    while threading.active_count() > before and time.time() < deadline:
        time.sleep(0.01)
    assert threading.active_count() == before


@pytest.mark.parametrize("workers", [1, 2])
def test_iter_frame_batches(clip, workers):
    batches = list(V.iter_frame_batches(clip, stride=3, size=8, batch_size=5, workers=workers))
    ids = [i for b, _ in batches for i in b]
    assert ids == list(range(0, 40, 3))
    assert [a.shape[0] for _, a in batches] == [5, 5, 4]
    stacked = np.concatenate([a for _, a in batches])
    assert np.array_equal(stacked, V.read_frames(clip, ids, 8))
    picked = list(V.iter_frame_batches(clip, indices=[1, 2, 39], size=8, batch_size=2,
                                       workers=workers))
    assert [b for b, _ in picked] == [[1, 2], [39]]


def test_batches_raise_decode_errors(clip):
    with pytest.raises(V.VideoDecodeError):
        list(V.iter_frame_batches(clip, indices=[1, 99], size=8, batch_size=4, workers=2))
