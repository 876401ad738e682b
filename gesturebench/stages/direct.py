"""Features from encoders that read no pixels (robot kinematics, event streams, ...).

Such an encoder is registered with the capability ``no-pixels`` and implements
:meth:`gesturebench.interfaces.Encoder.encode_video`, reading its own per-video signal aligned
to the frames that the dataset reports (``video.n_frames``); the extract stage then decodes
nothing. :func:`gesturebench.stages.extract.encoder_features` chooses between the two.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from gesturebench.capabilities import NO_PIXELS
from gesturebench.errors import GestureBenchError
from gesturebench.interfaces import Video


def reads_pixels(name: str) -> bool:
    """Whether encoder ``name`` is fed decoded frames (its plugin declares otherwise)."""
    from gesturebench.plugins import registry

    return NO_PIXELS not in registry("encoders").get(name).capabilities


def direct_features(encoder: Any, video: Video, *, stride: int = 1) -> np.ndarray:
    """The float16 features of ``video`` from a no-pixels encoder's ``encode_video``, checked
    for the shape and finiteness that decoded features have."""
    array = np.asarray(encoder.encode_video(video, stride=stride), dtype=np.float16)
    expected = (math.ceil(video.n_frames / stride), encoder.spec.feature_dim)
    if array.shape != expected:
        raise GestureBenchError(f"{encoder.spec.name}: encode_video gave {array.shape} "
                                f"for {video.id}; expected {expected}")
    if not np.isfinite(array).all():
        raise GestureBenchError(f"{encoder.spec.name}: non-finite features for {video.id}")
    return array
