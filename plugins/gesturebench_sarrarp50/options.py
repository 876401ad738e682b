"""The options of the ``sar-rarp50`` dataset, declared for validation (no OpenCV, no torch)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from gesturebench.options import PluginOptions


class SarRarp50Options(PluginOptions):
    root: str | None = Field(None, description="the unpacked release (any split folders)")
    other: Literal["class", "unlabeled"] = Field(
        "class", description="'other': a class of its own (G0; the challenge scores 8 "
                             "classes), or unlabeled (as the paper treats RARP-45's)")
    unlabeled: Literal["drop", "class"] = Field(
        "drop", description="unlabeled frames (unannotated; 'other' under other: unlabeled): "
                            "dropped, or one extra class")
    tolerance: int = Field(12, ge=0, description="frames past the video's end that an "
                           "annotation may name (dropped, with a warning); further is an error")
    cv_folds: int | None = Field(None, ge=2, description="k: k-fold CV on the training videos "
                                 "becomes the default scheme (folds cv1..cvk)")
    cache_root: str | None = Field(None, description="where frame counts are cached")
