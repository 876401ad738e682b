"""Streamed video decoding with OpenCV: frames on demand, in flat memory.

Every reader walks the file once from the start, calling ``grab()`` for every frame and
``retrieve()`` only for the frames it wants. Seeking (``CAP_PROP_POS_FRAMES``) is not used
here: on some AVIs it lands on another frame (a key frame, a misleading timestamp),
silently, so a sequential grab loop is the only way to get exact, reproducible frame
indices without a reference. (:mod:`gesturebench.data.seek` seeks for tuning clips, checking
every frame it keeps against the hashes of one such sequential pass.) Nothing here holds
more than a bounded number of frames, however long the video.

Frames come out as ``(H, W, 3)`` uint8 **RGB** (OpenCV decodes BGR; it is converted once, after
resizing, where it is cheapest).

A video may also be a **frame folder**: a folder of numbered image files (``img_00001.jpg``,
...: how the paper's code stores JIGSAWS) or a printf pattern naming them
(``frames/%06d.png``). Frame ``i`` is the ``i``-th file in numeric order, whatever number the
first one has; each is decoded with ``cv2.imread``, only when wanted. Every function here takes
either kind of path.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import re
import threading
from collections.abc import Iterable, Iterator, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import cv2
import numpy as np

from gesturebench.data.handoff import Handoff
from gesturebench.errors import DataError

__all__ = ["IMAGE_SUFFIXES", "VideoDecodeError", "VideoInfo", "cached_frame_count",
           "count_frames", "frame_files", "is_frame_source", "iter_frame_batches",
           "iter_frames", "native_crop", "prefetch", "probe", "read_frames", "resize_crop",
           "scale_up",
           "video_fingerprint"]

T = TypeVar("T")

_FINGERPRINT_CHUNK = 1 << 20  # 1 MiB

# Decoding runs in one background thread beside the model's own threads; OpenCV's thread pool
# would oversubscribe the cores (each resize fanning out to every core) and slow the model more
# than it speeds the decode.
cv2.setNumThreads(1)


class VideoDecodeError(DataError):
    """A video that will not open, or that ends (or breaks) before a wanted frame."""

    def __init__(self, path: Path | str, reason: str, last_good: int | None = None) -> None:
        self.path = Path(path)
        self.last_good = last_good
        good = ("no frame decoded" if last_good is None
                else f"last good frame {last_good}")
        super().__init__(f"{self.path}: {reason} ({good})")


@dataclass(frozen=True)
class VideoInfo:
    """What the container header says; ``n_frames`` may differ from what really decodes."""

    fps: float
    n_frames: int
    width: int
    height: int


#: the image files a frame folder's frames may be
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")
_PRINTF = re.compile(r"%(0?\d*)d")
_NUMBERED = re.compile(r"^(?P<prefix>.*?)(?P<number>\d+)(?P<suffix>\.[A-Za-z]+)$")


def is_frame_source(path: Path | str) -> bool:
    """True for a frame folder or a printf pattern of frame files (not a video file)."""
    return bool(_PRINTF.search(Path(path).name)) or Path(path).is_dir()


def frame_files(path: Path | str) -> list[Path]:
    """The image files of a frame folder (or printf pattern), in frame order.

    A folder holds frames named ``<prefix><number><suffix>`` with one prefix and suffix
    (``img_00001.jpg``); a pattern's ``%d`` / ``%06d`` stands for the number. Raises
    :class:`VideoDecodeError` where no frame is found or a folder mixes two namings."""
    path = Path(path)
    match = _PRINTF.search(path.name)
    folder = path.parent if match else path
    if not folder.is_dir():
        raise VideoDecodeError(path, "frame folder not found")
    try:
        names = [e.name for e in os.scandir(folder) if e.is_file()]
    except OSError as exc:
        raise VideoDecodeError(path, _os_reason(exc)) from None
    if match:
        head, tail = path.name[:match.start()], path.name[match.end():]
        width = match.group(1).lstrip("0")
        digits = rf"\d{{{width},}}" if match.group(1).startswith("0") and width else r"\d+"
        wanted = re.compile(f"^{re.escape(head)}(?P<number>{digits}){re.escape(tail)}$")
        numbered = [(int(m["number"]), n) for n in names if (m := wanted.match(n))]
    else:
        groups: dict[tuple[str, str], list[tuple[int, str]]] = {}
        for n in names:
            m = _NUMBERED.match(n)
            if m and m["suffix"].lower() in IMAGE_SUFFIXES:
                groups.setdefault((m["prefix"], m["suffix"]), []).append((int(m["number"]), n))
        if len(groups) > 1:
            kinds = ", ".join(f"{p}N{s}" for p, s in sorted(groups))
            raise VideoDecodeError(path, f"frame folder mixes frame namings ({kinds}): keep "
                                   "one, or name one with a pattern such as img_%05d.jpg")
        numbered = next(iter(groups.values()), [])
    if not numbered:
        what = "no file matches the frame pattern" if match else \
            "folder holds no numbered image frames (img_00001.jpg, ...)"
        raise VideoDecodeError(path, what)
    return [folder / n for _, n in sorted(numbered)]


def _frames_fingerprint(path: Path) -> str:
    """Every frame's name and size, and the bytes of the first, middle and last frame."""
    files = frame_files(path)
    h = hashlib.sha256(f"gesturebench-frames-v1:{len(files)}:".encode())
    try:
        for f in files:
            h.update(f"{f.name}:{f.stat().st_size}\n".encode())
        for f in (files[0], files[len(files) // 2], files[-1]):
            h.update(f.read_bytes())
    except OSError as exc:
        raise VideoDecodeError(path, _os_reason(exc)) from None
    return h.hexdigest()


def _read_image(files: list[Path], index: int, path: Path) -> np.ndarray:
    if index >= len(files):
        raise VideoDecodeError(path, f"video ends before frame {index}", len(files) - 1)
    frame = cv2.imread(str(files[index]), cv2.IMREAD_COLOR)
    if frame is None:
        raise VideoDecodeError(path, f"frame {index} ({files[index].name}) does not decode",
                               index - 1 if index else None)
    return frame


def video_fingerprint(path: Path | str) -> str:
    """A cheap content hash of a video: sha256 over its size and its first, middle and last MiB.

    Why not the whole file: real surgical videos are gigabytes, and fingerprints are taken every
    time a dataset is opened (they key the frame-count and feature caches). Any re-encode,
    truncation or replacement changes the size or one of the sampled blocks, so the key moves;
    a file edited only in an unsampled middle region without changing its size would not, which
    does not happen to video files in practice. Files up to 3 MiB are hashed whole. A frame
    folder: every frame's name and size, and the first, middle and last frame's bytes.
    """
    path = Path(path)
    if is_frame_source(path):
        return _frames_fingerprint(path)
    _refuse_special(path)
    try:
        size = path.stat().st_size
        h = hashlib.sha256(f"gesturebench-video-v1:{size}:".encode())
        with open(path, "rb") as f:
            if size <= 3 * _FINGERPRINT_CHUNK:
                h.update(f.read())
            else:
                for offset in (0, (size - _FINGERPRINT_CHUNK) // 2, size - _FINGERPRINT_CHUNK):
                    f.seek(offset)
                    h.update(f.read(_FINGERPRINT_CHUNK))
    except OSError as exc:
        raise VideoDecodeError(path, _os_reason(exc)) from None
    return h.hexdigest()


def _os_reason(exc: OSError) -> str:
    """``permission denied``, ``is a directory``, ...: what the system said, not a guess."""
    text = exc.strerror or type(exc).__name__
    return text[0].lower() + text[1:]


def _refuse_special(path: Path) -> None:
    """A named pipe or a device named like a video would block the first read: refused."""
    if path.exists() and not path.is_dir() and not path.is_file():
        raise VideoDecodeError(path, "not a regular file (a named pipe or a device)")


def _check_readable(path: Path) -> None:
    """OpenCV says only "cannot open" for every reason; ask the system first, so that a
    permission problem says "permission denied" and not "corrupt video"."""
    if path.is_dir():
        raise VideoDecodeError(path, "is a directory, not a video file")
    if not path.exists():
        raise VideoDecodeError(path, "video file not found")
    _refuse_special(path)
    try:
        with open(path, "rb") as f:
            head = f.read(1)
    except OSError as exc:
        raise VideoDecodeError(path, _os_reason(exc)) from None
    if not head:
        raise VideoDecodeError(path, "empty file (0 bytes)")


@contextlib.contextmanager
def _open(path: Path | str) -> Iterator[cv2.VideoCapture]:
    path = Path(path)
    _check_readable(path)
    cap = cv2.VideoCapture(str(path), cv2.CAP_FFMPEG)
    try:
        if not cap.isOpened():
            raise VideoDecodeError(path, "cannot open video (unsupported or corrupt container)")
        yield cap
    finally:
        cap.release()


def probe(path: Path | str) -> VideoInfo:
    """fps, frame count and size from the container header (cheap; no frame is decoded).
    A frame folder has no frame rate (``fps`` is 0: the dataset knows it); its size is the
    first frame's."""
    if is_frame_source(path):
        files = frame_files(path)
        first = _read_image(files, 0, Path(path))
        return VideoInfo(fps=0.0, n_frames=len(files), width=int(first.shape[1]),
                         height=int(first.shape[0]))
    with _open(path) as cap:
        return VideoInfo(
            fps=float(cap.get(cv2.CAP_PROP_FPS) or 0.0),
            n_frames=max(0, int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)),
            width=int(cap.get(cv2.CAP_PROP_FRAME_WIDTH) or 0),
            height=int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT) or 0),
        )


def count_frames(path: Path | str) -> int:
    """The number of frames that really decode (a full ``grab()`` pass; cache the result).
    A frame folder's frames are its numbered files (a file that does not decode fails when
    its frame is read)."""
    if is_frame_source(path):
        return len(frame_files(path))
    n = 0
    with _open(path) as cap:
        while cap.grab():
            n += 1
    return n


def resize_crop(frame: np.ndarray, size: int) -> np.ndarray:
    """Resize the shorter side to ``size`` and centre-crop to ``size × size`` (uint8).

    Computed in the cheaper order: the centred square of the shorter side is cut out first
    (the part of the frame that survives the crop), then shrunk, so no pixel outside the crop
    is ever resampled. Shrinking by ``k >= 2`` first takes OpenCV's fast exact ``k × k`` box
    average, then ``INTER_AREA`` does the rest (no aliasing either way); growing uses
    ``INTER_CUBIC``. Half the cost of resizing a 640×480 frame whole. The channel order is
    kept (frames from this module are RGB).
    """
    if size <= 0:
        raise ValueError(f"size must be positive, got {size}")
    h, w = frame.shape[:2]
    side = min(h, w)
    factor = side // size
    if factor >= 2:  # trim to a multiple of the integer factor, so the box step is exact
        side -= side % factor
    top, left = (h - side) // 2, (w - side) // 2
    square = frame[top:top + side, left:left + side]
    if factor >= 2:
        square = cv2.resize(square, (side // factor, side // factor),
                            interpolation=cv2.INTER_AREA)
    if square.shape[0] != size:
        interp = cv2.INTER_AREA if square.shape[0] > size else cv2.INTER_CUBIC
        square = cv2.resize(square, (size, size), interpolation=interp)
    return np.ascontiguousarray(square, dtype=np.uint8)


#: How a frame becomes the encoder's square (``EncoderSpec.frame_crop``).
FRAME_CROPS = ("resize", "native")
#: ``native``: a frame whose shorter side is under ``size + NATIVE_MARGIN`` is first scaled up
#: to it (the I3D code's "at least 226 for a 224 crop").
NATIVE_MARGIN = 2


def scale_up(frame: np.ndarray, least: int) -> np.ndarray:
    """``frame`` (H, W, ...) with both sides scaled by one factor until the shorter is
    ``least`` (bilinear), or unchanged when it already is at least that."""
    h, w = frame.shape[:2]
    if min(h, w) >= least:
        return frame
    scale = least / min(h, w)
    return cv2.resize(frame, (max(least, round(w * scale)), max(least, round(h * scale))),
                      interpolation=cv2.INTER_LINEAR)


def native_crop(frame: np.ndarray, size: int) -> np.ndarray:
    """The centre ``size × size`` of the frame at its own resolution (no resampling), as the
    I3D code's ``CenterCrop(224)``; a frame whose shorter side is under ``size + 2`` is first
    scaled up, both sides by one factor, until it is ``size + 2`` (bilinear, as the code)."""
    if size <= 0:
        raise ValueError(f"size must be positive, got {size}")
    frame = scale_up(frame, size + NATIVE_MARGIN)
    h, w = frame.shape[:2]
    top, left = (h - size) // 2, (w - size) // 2
    return np.ascontiguousarray(frame[top:top + size, left:left + size], dtype=np.uint8)


def crop_frame(frame: np.ndarray, size: int, crop: str = "resize") -> np.ndarray:
    """``resize`` (:func:`resize_crop`) or ``native`` (:func:`native_crop`)."""
    if crop == "native":
        return native_crop(frame, size)
    if crop != "resize":
        raise ValueError(f"crop must be one of {', '.join(FRAME_CROPS)}, got {crop!r}")
    return resize_crop(frame, size)


def _to_rgb(bgr: np.ndarray, size: int | None, crop: str = "resize") -> np.ndarray:
    if bgr.ndim == 2:
        bgr = cv2.cvtColor(bgr, cv2.COLOR_GRAY2BGR)
    if size is not None:
        bgr = crop_frame(bgr, size, crop)
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def _check_sorted(indices: Sequence[int]) -> None:
    for a, b in zip(indices, indices[1:]):  # noqa: B905 - lengths differ by design
        if b < a:
            raise ValueError("iter_frames: indices must be sorted (use read_frames for any order)")
    if len(indices) and indices[0] < 0:
        raise ValueError(f"iter_frames: negative frame index {indices[0]}")


def _iter_raw(path: Path | str, indices: Sequence[int] | None,
              stride: int) -> Iterator[tuple[int, np.ndarray]]:
    """(index, BGR frame) in decode order; the shared grab/retrieve loop."""
    if stride < 1:
        raise ValueError(f"stride must be >= 1, got {stride}")
    if indices is not None:
        indices = [int(i) for i in indices]
        _check_sorted(indices)
        if not indices:
            return
    if is_frame_source(path):
        files = frame_files(path)
        wanted = range(0, len(files), stride) if indices is None else indices
        previous, frame = -1, None
        for i in wanted:
            if i != previous:
                frame = _read_image(files, i, Path(path))
                previous = i
            assert frame is not None
            yield i, frame
        return
    with _open(path) as cap:
        frame_no = -1  # index of the frame the last successful grab() stands on
        if indices is None:
            while cap.grab():
                frame_no += 1
                if frame_no % stride:
                    continue
                ok, frame = cap.retrieve()
                if not ok or frame is None:
                    raise VideoDecodeError(path, f"frame {frame_no} does not decode",
                                           frame_no - 1 if frame_no else None)
                yield frame_no, frame
            return
        frame: np.ndarray | None = None
        k = 0
        while k < len(indices):
            want = indices[k]
            while frame_no < want:
                if not cap.grab():
                    raise VideoDecodeError(
                        path, f"video ends before frame {want}",
                        frame_no if frame_no >= 0 else None)
                frame_no += 1
                frame = None
            if frame is None:
                ok, frame = cap.retrieve()
                if not ok or frame is None:
                    raise VideoDecodeError(path, f"frame {want} does not decode",
                                           want - 1 if want else None)
            yield want, frame  # once per occurrence of a duplicated index
            k += 1


def iter_frames(path: Path | str, *, indices: Sequence[int] | None = None, stride: int = 1,
                size: int | None = None, crop: str = "resize"
                ) -> Iterator[tuple[int, np.ndarray]]:
    """Yield ``(frame_index, (H, W, 3) uint8 RGB)`` in increasing frame order.

    ``indices`` (sorted; duplicates yield the frame once per occurrence) or else every
    ``stride``-th frame from 0 to the end. ``size`` resizes and centre-crops each frame with
    :func:`resize_crop` (``crop="native"``: :func:`native_crop`). Raises :class:`VideoDecodeError` if the file will not open, or ends
    or breaks before a wanted index. Memory does not depend on the video's length.
    """
    for i, bgr in _iter_raw(path, indices, stride):
        yield i, _to_rgb(bgr, size, crop)


def read_frames(path: Path | str, indices: Sequence[int], size: int | None) -> np.ndarray:
    """Decode ``indices`` (any order, duplicates allowed) to ``(len(indices), size, size, 3)``
    uint8 RGB, in the order given; ``size=None``: whole frames at the video's resolution,
    ``(len(indices), H, W, 3)``. For short clips: the result is held in memory."""
    idx = np.asarray(indices, dtype=np.int64).reshape(-1)
    if idx.size == 0:
        return np.empty((0, size or 0, size or 0, 3), dtype=np.uint8)
    order = np.argsort(idx, kind="stable")
    out: np.ndarray | None = None
    for slot, (_, frame) in zip(order, iter_frames(path, indices=idx[order].tolist(), size=size),
                                strict=True):
        if out is None:
            out = np.empty((idx.size, *frame.shape), dtype=np.uint8)
        out[slot] = frame
    assert out is not None
    return out


_DONE = object()


class _Raised:
    def __init__(self, exc: BaseException) -> None:
        self.exc = exc


def prefetch(iterable: Iterable[T], depth: int = 64) -> Iterator[T]:
    """Run ``iterable`` in a background thread, ``depth`` items ahead of the consumer.

    OpenCV releases the GIL while decoding and resizing, so this overlaps decoding with the
    consumer's compute. An exception in the producer is re-raised in the consumer; if the
    consumer stops early (``break``, ``close()``, garbage collection) the producer is told to
    stop, its iterator is closed, and the thread is joined.
    """
    if depth < 1:
        raise ValueError(f"prefetch depth must be >= 1, got {depth}")
    q: Handoff[Any] = Handoff(depth)
    put = q.put

    def produce() -> None:
        it = iter(iterable)
        try:
            for item in it:
                if not put(item):
                    break
            else:
                put(_DONE)
        except BaseException as exc:  # noqa: BLE001 - handed to the consumer
            put(_Raised(exc))
        finally:
            close = getattr(it, "close", None)
            if close is not None:
                with contextlib.suppress(Exception):
                    close()

    thread = threading.Thread(target=produce, name="gesturebench-prefetch", daemon=True)
    thread.start()
    try:
        while True:
            item = q.get()
            if item is _DONE:
                return
            if isinstance(item, _Raised):
                raise item.exc
            yield item
    finally:
        q.stop()
        thread.join()


def iter_frame_batches(path: Path | str, *, indices: Sequence[int] | None = None,
                       stride: int = 1, size: int, batch_size: int, workers: int = 1,
                       depth: int = 4) -> Iterator[tuple[list[int], np.ndarray]]:
    """Yield ``(frame_indices, (B, size, size, 3) uint8 RGB)`` batches (the last may be short).

    Decoding runs in a background thread, ahead of the consumer by at most ``depth`` batches.
    With ``workers > 1`` the resize/colour conversion of each batch runs on a pool of
    ``workers`` threads while the decoder thread carries on with the next batch (decoding
    itself is sequential: it must be, to avoid seeking). OpenCV releases the GIL in both.
    """
    if batch_size < 1:
        raise ValueError(f"batch_size must be >= 1, got {batch_size}")
    if workers <= 1:
        def batches() -> Iterator[tuple[list[int], np.ndarray]]:
            buf = np.empty((batch_size, size, size, 3), dtype=np.uint8)
            ids: list[int] = []
            for i, frame in iter_frames(path, indices=indices, stride=stride, size=size):
                buf[len(ids)] = frame
                ids.append(i)
                if len(ids) == batch_size:
                    yield ids, buf.copy()
                    ids = []
            if ids:
                yield ids, buf[:len(ids)].copy()

        yield from prefetch(batches(), depth=depth)
        return

    def convert(raw: list[np.ndarray]) -> np.ndarray:
        out = np.empty((len(raw), size, size, 3), dtype=np.uint8)
        for j, bgr in enumerate(raw):
            out[j] = _to_rgb(bgr, size)
        return out

    with ThreadPoolExecutor(max_workers=workers, thread_name_prefix="gesturebench-resize") as pool:
        def futures() -> Iterator[tuple[list[int], Future[np.ndarray]]]:
            ids: list[int] = []
            raw: list[np.ndarray] = []
            for i, bgr in _iter_raw(path, indices, stride):
                ids.append(i)
                raw.append(bgr)
                if len(ids) == batch_size:
                    yield ids, pool.submit(convert, raw)
                    ids, raw = [], []
            if ids:
                yield ids, pool.submit(convert, raw)

        # depth bounds the decoded-but-not-consumed batches; the pool has at most
        # depth + workers batches of raw frames in flight.
        for ids, fut in prefetch(futures(), depth=max(1, depth)):
            yield ids, fut.result()


#: bump when the way frames are counted changes (it is part of the cache key)
FRAME_COUNTER_VERSION = "cv2-grab-v1"


def cached_frame_count(path: Path | str, cache: Any = None) -> int:
    """:func:`count_frames`, memoised in the cache (kind ``frame-counts``) by the video's
    :func:`video_fingerprint`, so re-opening a dataset does not decode every video again.
    ``cache`` is a :class:`gesturebench.cache.Cache` (``None``: the default cache)."""
    import json

    from gesturebench.cache import Cache, content_key

    cache = cache if cache is not None else Cache()
    key = content_key({"fingerprint": video_fingerprint(path), "counter": FRAME_COUNTER_VERSION,
                       "cv2": cv2.__version__})
    entry = cache.get("frame-counts", key)
    if entry is not None:
        try:
            return int(json.loads((entry / "count.json").read_text())["n_frames"])
        except (OSError, ValueError, KeyError):
            cache.discard("frame-counts", key)
    n = count_frames(path)
    with cache.writer("frame-counts", key, meta={"video": Path(path).name}) as d:
        (d / "count.json").write_text(json.dumps({"n_frames": n}))
    return n
