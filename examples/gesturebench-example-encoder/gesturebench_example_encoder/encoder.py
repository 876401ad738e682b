"""A colour-histogram frame encoder.

Each frame becomes the RGB histogram of each cell of a ``grid x grid`` partition: the fraction
of the cell's pixels whose red (green, blue) value falls in each of ``bins`` bins. It has no
weights, so there is nothing to download; it shows what every encoder must provide.
"""

from typing import Any

import torch
import torch.nn.functional as F

from gesturebench.errors import GestureBenchError
from gesturebench.interfaces import Encoder, EncoderSpec


class ColourHistogram(torch.nn.Module):
    """``(N, 3, H, W)`` pixels in ``[0, 1]`` -> ``(N, 3 * bins * grid * grid)`` histograms."""

    def __init__(self, bins: int, grid: int) -> None:
        super().__init__()
        self.bins = bins
        self.grid = grid

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        n, channels, height, width = frames.shape
        # The bin of every pixel value, as a one-hot vector: (N, 3, H, W, bins).
        index = (frames.clamp(0, 1) * self.bins).long().clamp(max=self.bins - 1)
        one_hot = F.one_hot(index, self.bins).to(frames.dtype)
        # Bins become channels, then averaging over each cell gives its histogram.
        one_hot = one_hot.permute(0, 1, 4, 2, 3).reshape(n, channels * self.bins, height, width)
        return F.adaptive_avg_pool2d(one_hot, self.grid).flatten(1)


class ColourHistogramEncoder(Encoder):
    """Options arrive as keyword arguments, from a suite or from ``create_encoder``."""

    def __init__(self, bins: int = 8, grid: int = 2, input_size: int = 64) -> None:
        if bins < 2 or grid < 1 or input_size < grid:
            # Bad options are user errors: one line, no traceback.
            raise GestureBenchError(f"colour-histogram: need bins >= 2, grid >= 1 and "
                                    f"input_size >= grid; got bins={bins}, grid={grid}, "
                                    f"input_size={input_size}")
        self.options = {"bins": bins, "grid": grid, "input_size": input_size}
        # The spec tells the core how to feed encode(): frames resized and centre-cropped to
        # input_size, scaled to [0, 1], then normalised with mean and std. Mean 0 and std 1
        # leave the pixels in [0, 1], which is what a histogram needs.
        self.spec = EncoderSpec(
            name="colour-histogram",
            feature_dim=3 * bins * grid * grid,
            input_size=input_size,
            mean=(0.0, 0.0, 0.0),
            std=(1.0, 1.0, 1.0),
            weights="none",  # nothing learned; others say "random", a tag or a path
            frames_per_clip=1,  # an image encoder: encode() gets (N, 3, H, W)
        )
        self._module = ColourHistogram(bins, grid).eval()

    @property
    def module(self) -> torch.nn.Module:
        # The core moves this module to the device and switches it to eval mode.
        return self._module

    def encode(self, batch: torch.Tensor) -> torch.Tensor:
        # Each frame's features depend on that frame only: never on the rest of the batch.
        return self._module(batch)

    def config(self) -> dict[str, Any]:
        # Everything that changes the features: it is part of the cache key.
        return dict(self.options)
