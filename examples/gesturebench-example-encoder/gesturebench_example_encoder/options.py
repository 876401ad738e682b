"""The options of ``colour-histogram``: what a suite may write under its name.

gesturebench imports this module to check a suite before any work (``validate`` and ``run``
alike), so it must not import torch: the model lives here, apart from encoder.py.
"""

from pydantic import Field

from gesturebench.options import PluginOptions


class ColourHistogramOptions(PluginOptions):
    """Every option the encoder's constructor takes, with its type, default and meaning."""

    bins: int = Field(8, ge=2, description="bins per colour channel")
    grid: int = Field(2, ge=1, description="the frame is split into grid x grid cells")
    input_size: int = Field(64, ge=1, description="frames are resized and centre-cropped to "
                                                  "this square side first")
