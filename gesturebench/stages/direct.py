"""Features from encoders that read no pixels (robot kinematics, event streams, ...).

Such an encoder is registered with the capability ``no-pixels`` and implements
:meth:`gesturebench.interfaces.Encoder.encode_video`, reading its own per-video signal aligned
to the frames that the dataset reports (``video.n_frames``); the extract stage then decodes
nothing. Every other encoder goes through :func:`gesturebench.stages.extract.extract_videos`.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np

from gesturebench.capabilities import NO_PIXELS
from gesturebench.errors import GestureBenchError
from gesturebench.interfaces import Video


def reads_pixels(name: str) -> bool:
    """Whether encoder ``name`` is fed decoded frames (its plugin declares otherwise)."""
    from gesturebench.plugins import registry

    return NO_PIXELS not in registry("encoders").get(name).capabilities


def encoder_features(encoder: Any, videos: Sequence[Video], *, name: str, stride: int = 1,
                     **extract: Any) -> Iterator[tuple[Video, np.ndarray]]:
    """``(video, features)`` for each video, as ``extract_videos`` gives them."""
    if reads_pixels(name):
        from gesturebench.stages.extract import extract_videos

        yield from extract_videos(encoder, videos, stride=stride, **extract)
        return
    for video in videos:
        array = np.asarray(encoder.encode_video(video, stride=stride), dtype=np.float16)
        expected = (math.ceil(video.n_frames / stride), encoder.spec.feature_dim)
        if array.shape != expected:
            raise GestureBenchError(f"{encoder.spec.name}: encode_video gave {array.shape} "
                                    f"for {video.id}; expected {expected}")
        if not np.isfinite(array).all():
            raise GestureBenchError(f"{encoder.spec.name}: non-finite features for {video.id}")
        yield video, array
