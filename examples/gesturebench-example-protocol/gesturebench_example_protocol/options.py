"""The options (axes) of ``user-halves``, for validation: each may be set in an experiment's
``options:`` or, as a list, in its ``grid:``."""

from typing import Literal

from pydantic import Field

from gesturebench.options import PluginOptions


class UserHalvesOptions(PluginOptions):
    label_text: Literal["description", "index"] = Field(
        "description", description="tuning texts: gesture descriptions or 'Gesture k'")
    tune_on: Literal["train", "none"] = Field(
        "train", description="train: tune on the fold's training videos; none: do not tune")
