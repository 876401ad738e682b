"""The Bridge-Prompt encoders' options as a pydantic model, derived from
:class:`~gesturebench_bridge_prompt.options.BridgePromptOptions` so the two never drift.

The dataclass stays the authority on values: the model runs its checks too, so ``validate``
reports a bad value (``overflow: spill``) at its file:line before any work.
"""

from __future__ import annotations

import dataclasses
import typing
from typing import Any

from pydantic import Field, create_model, model_validator

from gesturebench.errors import GestureBenchError
from gesturebench.options import PluginOptions, precision_option
from gesturebench_clip.options import ClipWeightsRules

from . import options as _options
from .options import BridgePromptOptions


class _Base(PluginOptions):
    @model_validator(mode="after")
    def _dataclass_checks(self) -> _Base:
        try:
            BridgePromptOptions.from_kwargs(**self.model_dump(exclude_unset=True))
        except GestureBenchError as exc:
            raise ValueError(str(exc)) from None
        return self


def _fields() -> dict[str, Any]:
    hints = typing.get_type_hints(BridgePromptOptions, vars(_options))
    out: dict[str, Any] = {}
    for f in dataclasses.fields(BridgePromptOptions):
        if f.name == "extra":
            continue
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        out[f.name] = (hints[f.name], precision_option(default, "training", "tuning autocast")
                       if f.name == "amp" else Field(default))
    return out


BridgePromptModel = create_model("BridgePromptModel", __base__=_Base, **_fields())


class _ArchOptions(BridgePromptModel, ClipWeightsRules):  # type: ignore[misc,valid-type]
    """The weights check needs the CLIP architecture: each encoder has its own model."""


class BridgePromptVitB16Options(_ArchOptions):
    """``bridge-prompt-vit-b16``."""

    ARCH = "ViT-B-16"


class BridgePromptRn50Options(_ArchOptions):
    """``bridge-prompt-rn50``."""

    ARCH = "RN50"
