"""The extract stage: one ``(T, D)`` float16 feature array per video, cached by content.

Speed (see ``bench/extract.py``): decoding is the bottleneck of a fast model, so several
videos are decoded at once, by ``workers`` processes that each take a whole video (one decoder
is a thread of this process; :mod:`gesturebench.data.decoder_pool`), while one model fills
fixed-shape batches with frames from any of them; each frame is decoded once, in order,
resized and centre-cropped by its decoder.
Batches go through the encoder under ``torch.inference_mode`` with bf16 autocast where the
hardware has it, and CNNs get channels_last inputs and weights. Clip encoders
(``frames_per_clip > 1``) keep, per video, a ring buffer of the decoded frames its next clips
still need. Memory is bounded by ``workers x depth`` chunks of frames plus one batch, however
long the videos are.

Cache: ``FeatureStore`` keys an entry by the encoder key (name, config, weights sha256, spec,
:data:`EXTRACTOR_VERSION`), the video fingerprint, the stride, the frame count and the
precision actually used, and stores it through :class:`gesturebench.cache.Cache` (atomic,
checksummed; a damaged entry is recomputed).
"""

from __future__ import annotations

import contextlib
import math
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    ProgressColumn,
    Task,
    TextColumn,
    TimeRemainingColumn,
)
from rich.text import Text

from gesturebench.cache import Cache
from gesturebench.data.decoder_pool import (
    DECODE_CHUNK,
    QUEUE_DEPTH,
    DecodeTask,
    clip_indices,
    new_call,
    open_decoders,
    output_indices,
)
from gesturebench.data.video import video_fingerprint
from gesturebench.device import autocast, resolve_device, resolve_precision
from gesturebench.errors import DataError, GestureBenchError
from gesturebench.interfaces import Encoder, Video
from gesturebench.stages import keys

if TYPE_CHECKING:  # pragma: no cover
    import torch

#: Bump ``gesturebench.stages.keys.EXTRACTOR_VERSION`` when a change here changes the features an
#: encoder produces (2: resize_crop crops before it shrinks; 3: fixed-shape batches).
EXTRACTOR_VERSION = keys.EXTRACTOR_VERSION
FEATURES_KIND = "features"

__all__ = ["EXTRACTOR_VERSION", "BatchModel", "ExtractStats", "FeatureStore", "FramesPerSecondColumn",
           "available_cores", "default_workers", "encoder_features", "encoder_key",
           "extract_video", "extract_videos", "extraction_progress"]


# --------------------------------------------------------------------------------------------
# Keys
# --------------------------------------------------------------------------------------------


def encoder_key(encoder: Encoder, name: str | None = None) -> str:
    """Content key of everything about an encoder that determines its features (the one
    policy of :mod:`gesturebench.stages.keys`, shared with ``run``)."""
    return keys.encoder_key(encoder, name)


_encoder_key = encoder_key  # FeatureStore methods take a parameter of the same name



# --------------------------------------------------------------------------------------------
# Progress
# --------------------------------------------------------------------------------------------


class FramesPerSecondColumn(ProgressColumn):
    """``123.4 frames/s`` from rich's running speed estimate."""

    def render(self, task: Task) -> Text:
        speed = task.finished_speed or task.speed
        return Text("-- frames/s" if speed is None else f"{speed:,.1f} frames/s",
                    style="progress.data.speed")


def extraction_progress(**kwargs: Any) -> Progress:
    """A rich progress display for extraction (frames done, frames/s, time left)."""
    return Progress(TextColumn("[progress.description]{task.description}"), BarColumn(),
                    MofNCompleteColumn(), FramesPerSecondColumn(), TimeRemainingColumn(),
                    **kwargs)


# --------------------------------------------------------------------------------------------
# Extraction
# --------------------------------------------------------------------------------------------


def _channels_last(module: torch.nn.Module) -> Any:
    """``channels_last_3d`` for a module with 3-D convolutions, else ``channels_last``."""
    import torch

    has_3d = any(p.dim() == 5 for p in module.parameters())
    return torch.channels_last_3d if has_3d else torch.channels_last


def _prepare(batch: np.ndarray, device: str, mean: torch.Tensor, inv_std: torch.Tensor,
             memory_format: Any) -> torch.Tensor:
    """uint8 ``(B, [T,] H, W, 3)`` → normalised float ``(B, 3, [T,] H, W)``.

    The permute of a channels-last array *is* a channels_last tensor: no copy is made for
    CNNs; other models get a contiguous copy.
    """
    import torch

    x = torch.from_numpy(batch)
    if device != "cpu":
        x = x.pin_memory().to(device, non_blocking=True)
    x = x.permute(0, 4, 1, 2, 3) if x.dim() == 5 else x.permute(0, 3, 1, 2)
    x = x.float().sub_(mean).mul_(inv_std)
    return x.contiguous(memory_format=memory_format)


def available_cores() -> int:
    """The CPU cores this process may run on: what Slurm or taskset gave it."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def default_workers(device: str = "cpu") -> int:
    """Decoders for ``extract.workers`` left unset. A GPU model outruns one decode stream
    several times over: up to 8 decoders, leaving a core to feed the GPU. On a CPU the model and
    the decoders share the cores, and a decoder whose queue is full waits without using its
    core: one per core, up to 4."""
    cores = available_cores()
    if device.split(":", 1)[0] == "cuda":
        return max(1, min(8, cores - 1))
    return max(1, min(4, cores))


# --------------------------------------------------------------------------------------------
# Extraction: one model, batches filled across videos
# --------------------------------------------------------------------------------------------


@dataclass
class ExtractStats:
    """What an :func:`extract_videos` call did. ``peak_frames_held`` counts the decoded frames
    this process held at once (clip ring buffers and the batch being filled); with the
    ``workers x depth`` chunks in flight it bounds memory, whatever the videos' length."""

    workers: int = 1
    depth: int = QUEUE_DEPTH
    chunk: int = DECODE_CHUNK
    batch_size: int = 0
    batches: int = 0
    inputs: int = 0
    padded: int = 0  #: rows added to fill the last batch
    frames_decoded: int = 0
    peak_frames_held: int = 0
    model_threads: int = 0  #: torch threads the model ran with (:func:`model_threads`)

    @property
    def frames_in_flight(self) -> int:
        """The most decoded frames the queues hold (``workers x depth x chunk``)."""
        return self.workers * self.depth * self.chunk


class _Pending:
    """One video being extracted: its output rows, and the decoded frames its clips still
    need (a ring buffer, kept only for clip encoders)."""

    def __init__(self, video: Video, spec: Any, stride: int) -> None:
        self.video = video
        centres = output_indices(video.n_frames, stride)
        self.n = len(centres)
        self.out = np.empty((self.n, spec.feature_dim), dtype=np.float16)
        self.clips = (clip_indices(centres, video.n_frames, spec.frames_per_clip,
                                   spec.clip_stride) if spec.frames_per_clip > 1 else None)
        self.ring: dict[int, np.ndarray] = {}
        self.queued = 0  #: rows put into a batch
        self.done = 0  #: rows whose features are computed
        self.task: Any = None  #: its line in a progress display
        self.shown = 0  #: rows the progress display has been told about


#: on a CPU, a model with fewer parameters than this runs on one thread while decoders run
SMALL_MODEL_PARAMETERS = 10_000_000


def model_threads(module: Any, device: str) -> int:
    """The torch threads an encoder gets while decoders share the CPU.

    A small model waits for frames most of the time, and when it runs, a decoder that took one
    of its threads' cores stalls the others at the next OpenMP barrier: a tiny encoder beside
    two decoders ran over twice as slow on two threads as on one. A large model keeps every
    thread. The choice depends only on the model and the machine, never on the number
    of decoders or on timing, because the thread count can change a kernel's rounding.
    """
    import torch

    threads = torch.get_num_threads()
    if device.split(":", 1)[0] != "cpu" or threads == 1:
        return threads
    params = sum(p.numel() for p in module.parameters())
    return 1 if params < SMALL_MODEL_PARAMETERS else threads


class BatchModel:
    """The encoder on its device, fed fixed-shape batches.

    Every batch has exactly ``batch_size`` rows (the last one padded), so a row's features
    never depend on which rows share its batch: kernels are chosen by shape, and each output
    row depends only on its input row. That makes features identical whichever decoder
    delivered which frames first, for any number of workers.
    """

    def __init__(self, encoder: Encoder, device: str, precision: str, batch_size: int) -> None:
        import torch

        spec = encoder.spec
        self.encoder, self.spec, self.device, self.precision = encoder, spec, device, precision
        self.module = encoder.module
        self.module.to(device).eval()
        self.memory_format = torch.contiguous_format
        if spec.channels_last:
            self.memory_format = _channels_last(self.module)
            self.module.to(memory_format=self.memory_format)
            if self.memory_format == torch.channels_last_3d and spec.frames_per_clip == 1:
                self.memory_format = torch.channels_last  # 4-D frames; the encoder lifts them
        clip = spec.frames_per_clip > 1
        shape = (1, 3, 1, 1, 1) if clip else (1, 3, 1, 1)
        self.mean = torch.tensor(spec.mean, device=device).mul(255).view(shape)
        self.inv_std = torch.tensor(spec.std, device=device).mul(255).reciprocal().view(shape)
        item = ((spec.frames_per_clip,) if clip else ()) + (spec.input_size,
                                                            spec.input_size, 3)
        self.batch = np.empty((batch_size, *item), dtype=np.uint8)
        self.owners: list[tuple[_Pending, int]] = []

    @property
    def full(self) -> bool:
        return len(self.owners) == len(self.batch)

    def slot(self, pending: _Pending) -> np.ndarray:
        """The next free row of the batch, now owned by ``pending``'s next output row."""
        row = self.batch[len(self.owners)]
        self.owners.append((pending, pending.queued))
        pending.queued += 1
        return row

    def features(self) -> np.ndarray:
        """The whole batch's features: normalised, encoded and copied back (``calibrate``
        times this, the model's share of a stage)."""
        import torch

        with torch.inference_mode(), autocast(self.device, self.precision):
            x = _prepare(self.batch, self.device, self.mean, self.inv_std, self.memory_format)
            y = self.encoder.encode(x)
        if tuple(y.shape) != (len(self.batch), self.spec.feature_dim):
            raise GestureBenchError(
                f"{self.spec.name}: encode returned {tuple(y.shape)} for {len(self.batch)} "
                f"inputs; spec says {self.spec.feature_dim}-D")
        return y.float().cpu().numpy()

    def run(self, stats: ExtractStats) -> list[_Pending]:
        """Encode the batch (padding it); returns the videos it advanced."""
        n = len(self.owners)
        if n < len(self.batch):
            self.batch[n:] = 0
            stats.padded += len(self.batch) - n
        features = self.features()
        touched: dict[int, _Pending] = {}
        for i, (pending, row) in enumerate(self.owners):
            pending.out[row] = features[i]
            pending.done += 1
            touched[id(pending)] = pending
        stats.batches += 1
        stats.inputs += n
        self.owners.clear()
        return list(touched.values())


def encoder_features(encoder: Encoder, videos: Sequence[Video], *, name: str, stride: int = 1,
                     **extract: Any) -> Iterator[tuple[Video, np.ndarray]]:
    """``(video, features)`` for each video: decoded and encoded by :func:`extract_videos`,
    or, for an encoder whose plugin declares ``no-pixels``, its own signal
    (:func:`gesturebench.stages.direct.direct_features`)."""
    from gesturebench.stages.direct import direct_features, reads_pixels

    if reads_pixels(name):
        yield from extract_videos(encoder, videos, stride=stride, **extract)
        return
    for video in videos:
        yield video, direct_features(encoder, video, stride=stride)


def extract_videos(encoder: Encoder, videos: Sequence[Video], *, stride: int = 1,
                   batch_size: int | None = None, device: str = "cpu",
                   precision: str = "auto", workers: int | None = 1,
                   depth: int = QUEUE_DEPTH, progress: Progress | None = None,
                   stats: ExtractStats | None = None) -> Iterator[tuple[Video, np.ndarray]]:
    """``(video, features)`` for each of ``videos`` as its features complete (in no fixed
    order); features as :func:`extract_video` gives them, bit for bit, for any ``workers``.

    ``workers`` decoders (processes; one is a thread of this process; ``None``:
    :func:`default_workers`) each take a whole video at a time, so every frame is decoded
    once, in order, without seeking; the model fills each batch with frames (clips) from
    whichever videos have them. Each decoder has at most ``depth`` chunks of
    :data:`DECODE_CHUNK` frames in flight, so memory is bounded by ``workers x depth``, never
    by a video's length. ``stats`` (an :class:`ExtractStats`) is filled in as it runs.
    """
    spec = encoder.spec
    dev = resolve_device(device)
    prec = resolve_precision(dev, precision)
    bs = int(batch_size or encoder.batch_size or 64)
    if depth < 1:
        raise GestureBenchError(f"extract depth must be >= 1, got {depth}")
    pending = [_Pending(v, spec, stride) for v in videos]
    for p in pending:
        if p.n == 0:
            yield p.video, p.out
    pending = [p for p in pending if p.n]
    n_workers = max(1, min(int(workers or default_workers(dev)), len(pending)))
    stats = stats if stats is not None else ExtractStats()
    stats.workers, stats.depth, stats.batch_size = n_workers, depth, bs
    if not pending:
        return
    import torch

    model = BatchModel(encoder, dev, prec, bs)
    threads = torch.get_num_threads()
    stats.model_threads = model_threads(model.module, dev)
    call = new_call()
    tasks = [DecodeTask(call, k, str(p.video.path), p.video.n_frames, stride, spec.frames_per_clip,
                   spec.clip_stride, spec.input_size, DECODE_CHUNK, spec.frame_crop)
             for k, p in enumerate(pending)]
    per_input = spec.frames_per_clip

    def track() -> None:
        held = sum(len(q.ring) for q in pending) + len(model.owners) * per_input
        stats.peak_frames_held = max(stats.peak_frames_held, held)

    def finish(touched: list[_Pending]) -> Iterator[tuple[Video, np.ndarray]]:
        for p in touched:
            if progress is not None and p.task is not None:
                progress.advance(p.task, p.done - p.shown)
                p.shown = p.done
            if p.done == p.n:
                if progress is not None and p.task is not None:
                    progress.remove_task(p.task)  # one line per video would flood a display
                    p.task = None
                if not np.isfinite(p.out).all():
                    from gesturebench.stages.checks import who

                    hint = "; try precision=fp32" if prec != "fp32" else ""
                    raise GestureBenchError(
                        f"{who('encoders', spec.name)}: non-finite features for "
                        f"{p.video.id} ({p.video.path}) at precision {prec}{hint}")
                yield p.video, p.out

    decoders = open_decoders(n_workers, depth)
    messages = decoders.run(tasks)
    try:
        torch.set_num_threads(stats.model_threads)
        with contextlib.closing(messages):
            for kind, _, index, ids, frames in messages:
                p = pending[index]
                if kind == "error":
                    raise DataError(ids)
                if kind == "done":
                    if p.queued != p.n:
                        raise GestureBenchError(f"{p.video.path}: decoded frames for "
                                                f"{p.queued} of {p.n} features")
                    continue
                if progress is not None and p.task is None:
                    p.task = progress.add_task(f"extract {p.video.id}", total=p.n)
                stats.frames_decoded += len(ids)
                if p.clips is None:
                    for frame in frames:
                        model.slot(p)[...] = frame
                        track()
                        if model.full:
                            yield from finish(model.run(stats))
                    continue
                for j, frame in zip(ids.tolist(), frames, strict=True):
                    p.ring[j] = frame
                newest = int(ids[-1])
                while p.queued < p.n and p.clips[p.queued, -1] <= newest:
                    row = p.clips[p.queued]
                    slot = model.slot(p)
                    for k, j in enumerate(row.tolist()):
                        slot[k] = p.ring[j]
                    track()
                    if model.full:
                        yield from finish(model.run(stats))
                keep_from = int(p.clips[p.queued, 0]) if p.queued < p.n else newest + 1
                for j in [j for j in p.ring if j < keep_from]:
                    del p.ring[j]
        if model.owners:
            yield from finish(model.run(stats))
    finally:
        torch.set_num_threads(threads)
        decoders.close()  # no decoder process outlives its extraction
        if progress is not None:
            for p in pending:
                if p.task is not None:
                    progress.remove_task(p.task)
                    p.task = None


def extract_video(encoder: Encoder, video: Video, *, stride: int = 1,
                  batch_size: int | None = None, device: str = "cpu",
                  precision: str = "auto", progress: Progress | None = None) -> np.ndarray:
    """Features of every ``stride``-th frame of ``video``: ``(ceil(n_frames / stride), D)``
    float16, exactly as long as the video's frames (``video.n_frames``) allow.

    ``batch_size`` defaults to the encoder's own ``batch_size`` attribute (else 64): frames for
    image encoders, clips for clip encoders. ``precision``: ``auto`` (bf16 where the
    hardware is fast at it), ``fp32`` or ``bf16``. ``progress``: a rich ``Progress`` (e.g.
    :func:`extraction_progress`) that shows this video's frames/s while it runs. Decoding runs
    in a background thread; :func:`extract_videos` decodes several videos at once.
    """
    ((_, features),) = list(extract_videos(encoder, [video], stride=stride,
                                           batch_size=batch_size, device=device,
                                           precision=precision, workers=1,
                                           progress=progress))
    return features

# --------------------------------------------------------------------------------------------
# Cache
# --------------------------------------------------------------------------------------------


class FeatureStore:
    """Features in a :class:`Cache` (kind ``features``), computed only when missing.

    ``encoder_calls`` counts the videos for which a model really ran (tests assert a second
    extraction runs none).
    """

    kind = FEATURES_KIND

    def __init__(self, cache: Cache) -> None:
        self.cache = cache
        self.encoder_calls = 0

    def key(self, encoder_key: str, video_fingerprint: str, stride: int, *,
            n_frames: int | None = None, precision: str | None = None) -> str:
        """Content key of one video's features (:func:`gesturebench.stages.keys.features_key`)."""
        return keys.features_key(encoder_key, video_fingerprint, stride, n_frames=n_frames,
                                 precision=precision)

    def get_or_extract(self, encoder: Encoder, video: Video, *, encoder_key: str | None = None,
                       stride: int = 1, batch_size: int | None = None, device: str = "cpu",
                       precision: str = "auto", progress: Progress | None = None,
                       mmap: bool = False, name: str | None = None) -> np.ndarray:
        """The cached features of ``video``, extracting (and caching) them if missing or
        damaged. ``name``, the encoder's registered name, is asked what its plugin declares:
        ``no-pixels`` (it gives its own signal) and ``reads-files`` (those files key the
        features too); ``None``: it reads pixels, and nothing else."""
        from gesturebench.capabilities import NO_PIXELS, READS_FILES
        from gesturebench.plugins import registry
        from gesturebench.stages.direct import direct_features
        from gesturebench.stages.keys import files_fingerprint

        declared = registry("encoders").get(name).capabilities if name is not None else ()
        dev = resolve_device(device)
        prec = resolve_precision(dev, precision)
        ekey = encoder_key or _encoder_key(encoder)
        content = video_fingerprint(video.path)
        if READS_FILES in declared:  # what it reads besides the frames keys its features too
            content = f"{content}+{files_fingerprint(encoder.files_read(video))}"
        key = self.key(ekey, content, stride, n_frames=video.n_frames, precision=prec)
        expected = (math.ceil(video.n_frames / stride), encoder.spec.feature_dim)
        cached = self.cache.get_array(self.kind, key, mmap=mmap)
        if cached is not None and cached.shape == expected and cached.dtype == np.float16:
            return cached
        if cached is not None:  # a well-formed entry of the wrong shape: never trust it
            self.cache.discard(self.kind, key)
        if NO_PIXELS not in declared:
            features = extract_video(encoder, video, stride=stride, batch_size=batch_size,
                                     device=dev, precision=prec, progress=progress)
        else:  # a no-pixels encoder reads its own signal: nothing to decode
            features = direct_features(encoder, video, stride=stride)
        self.encoder_calls += 1
        self.cache.stats[f"{self.kind}.extract"] += 1
        self.cache.put_array(self.kind, key, features, meta={
            "video": video.id, "encoder": encoder.spec.name, "encoder_key": ekey,
            "stride": stride, "precision": prec, "shape": list(features.shape),
            "extractor": EXTRACTOR_VERSION})
        return features
