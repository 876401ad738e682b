"""The extract stage: one ``(T, D)`` float16 feature array per video, cached by content.

Speed (see ``bench/extract.py``): frames are decoded, resized and centre-cropped in a
background thread (:func:`gesturebench.data.video.prefetch`) while the model runs; batches go
through the encoder under ``torch.inference_mode`` with bf16 autocast where the hardware has
it, and CNNs get channels_last inputs and weights. Clip encoders (``frames_per_clip > 1``)
keep a ring buffer of the decoded frames the next clips still need, so memory stays flat
however long the video is; each frame is decoded once.

Cache: ``FeatureStore`` keys an entry by the encoder key (name, config, weights sha256, spec,
:data:`EXTRACTOR_VERSION`), the video fingerprint, the stride, the frame count and the
precision actually used, and stores it through :class:`gesturebench.cache.Cache` (atomic,
checksummed; a damaged entry is recomputed).
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator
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

from gesturebench.cache import Cache, content_key
from gesturebench.data.video import iter_frame_batches, prefetch, video_fingerprint
from gesturebench.device import autocast, resolve_device, resolve_precision
from gesturebench.errors import GestureBenchError
from gesturebench.interfaces import Encoder, Video
from gesturebench.weights import weights_kind

if TYPE_CHECKING:  # pragma: no cover
    import torch

#: Bump when a change here changes the features an encoder produces.
EXTRACTOR_VERSION = 2  # 2: resize_crop crops before it shrinks
FEATURES_KIND = "features"
DECODE_BATCH = 16  #: frames per decode batch for clip encoders

__all__ = ["EXTRACTOR_VERSION", "FeatureStore", "FramesPerSecondColumn", "clip_indices",
           "encoder_key", "extract_video", "extraction_progress", "output_indices"]


# --------------------------------------------------------------------------------------------
# Keys
# --------------------------------------------------------------------------------------------


def encoder_key(encoder: Encoder) -> str:
    """Content key of everything about an encoder that determines its features.

    A weights *path* enters only through the file's sha256 (``spec.weights`` becomes
    ``"file"``), so moving a file does not invalidate its features.
    """
    spec = encoder.spec.to_json()
    if weights_kind(spec["weights"]) == "path":
        spec["weights"] = "file"
    return content_key({"name": encoder.spec.name, "config": encoder.config(),
                        "weights_sha256": encoder.weights_sha256(), "spec": spec,
                        "extractor": EXTRACTOR_VERSION})


_encoder_key = encoder_key  # FeatureStore methods take a parameter of the same name


# --------------------------------------------------------------------------------------------
# Which frames
# --------------------------------------------------------------------------------------------


def output_indices(n_frames: int, stride: int = 1) -> np.ndarray:
    """The frames that get a feature: ``0, stride, 2·stride, …`` (``ceil(n / stride)`` of them)."""
    if stride < 1:
        raise GestureBenchError(f"stride must be >= 1, got {stride}")
    return np.arange(0, max(0, n_frames), stride, dtype=np.int64)


def clip_indices(centres: np.ndarray, n_frames: int, frames_per_clip: int,
                 clip_stride: int) -> np.ndarray:
    """``(len(centres), frames_per_clip)`` frame indices of the clip centred on each frame:
    offsets ``(k - T//2) · clip_stride``, clamped to the video."""
    offsets = (np.arange(frames_per_clip, dtype=np.int64) - frames_per_clip // 2) * clip_stride
    return np.clip(np.asarray(centres, dtype=np.int64)[:, None] + offsets[None, :], 0,
                   max(0, n_frames - 1))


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


EXTRACT_ENGINE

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
        """Content key of one video's features."""
        return content_key({"encoder": encoder_key, "video": video_fingerprint,
                            "stride": int(stride), "n_frames": n_frames,
                            "precision": precision, "extractor": EXTRACTOR_VERSION})

    def get_or_extract(self, encoder: Encoder, video: Video, *, encoder_key: str | None = None,
                       stride: int = 1, batch_size: int | None = None, device: str = "cpu",
                       precision: str = "auto", progress: Progress | None = None,
                       mmap: bool = False) -> np.ndarray:
        """The cached features of ``video``, extracting (and caching) them if missing or
        damaged."""
        dev = resolve_device(device)
        prec = resolve_precision(dev, precision)
        ekey = encoder_key or _encoder_key(encoder)
        key = self.key(ekey, video_fingerprint(video.path), stride, n_frames=video.n_frames,
                       precision=prec)
        expected = (math.ceil(video.n_frames / stride), encoder.spec.feature_dim)
        cached = self.cache.get_array(self.kind, key, mmap=mmap)
        if cached is not None and cached.shape == expected and cached.dtype == np.float16:
            return cached
        if cached is not None:  # a well-formed entry of the wrong shape: never trust it
            self.cache.discard(self.kind, key)
        features = extract_video(encoder, video, stride=stride, batch_size=batch_size,
                                 device=dev, precision=prec, progress=progress)
        self.encoder_calls += 1
        self.cache.stats[f"{self.kind}.extract"] += 1
        self.cache.put_array(self.kind, key, features, meta={
            "video": video.id, "encoder": encoder.spec.name, "encoder_key": ekey,
            "stride": stride, "precision": prec, "shape": list(features.shape),
            "extractor": EXTRACTOR_VERSION})
        return features
