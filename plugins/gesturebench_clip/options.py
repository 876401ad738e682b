"""The options of ``clip-vit-b16`` and ``clip-rn50``, declared for validation (no torch here,
except to list open_clip's rarer weights tags: see :func:`check_clip_weights`)."""

from __future__ import annotations

from typing import ClassVar, Literal

from pydantic import Field, field_validator, model_validator

from gesturebench.options import PluginOptions, check_preset_weights, check_weights_tag
from gesturebench_clip.actionclip import TAG as ACTIONCLIP_TAG

#: The tags known without importing open_clip, per open_clip architecture name.
COMMON_TAGS: dict[str, tuple[str, ...]] = {"ViT-B-16": ("openai", ACTIONCLIP_TAG),
                                           "RN50": ("openai",)}


def clip_tags(arch: str) -> list[str]:
    """Every weights tag of ``arch``: ours, then open_clip's (this imports open_clip)."""
    import open_clip

    own = list(COMMON_TAGS[arch])
    return own + [t for t in open_clip.list_pretrained_tags_by_model(arch) if t not in own]


def check_clip_weights(arch: str, weights: str) -> str:
    """``weights`` if ``arch`` can load it. ``openai`` (the default) and ``actionclip-k400``
    are checked without open_clip, so that validating a suite stays fast; another tag
    imports open_clip (seconds) to look it up."""
    common = COMMON_TAGS[arch]
    return check_weights_tag(weights, common if weights in common else lambda: clip_tags(arch))


class ClipWeightsRules(PluginOptions):
    """The weights rules of one CLIP architecture (:func:`check_clip_weights`, and no tag with
    a preset), for the options of every encoder built on it: CLIP's and Bridge-Prompt's."""

    #: the open_clip architecture (each encoder's options subclass says which)
    ARCH: ClassVar[str]

    @field_validator("weights", check_fields=False)
    @classmethod
    def _known_tag(cls, v: str) -> str:
        return check_clip_weights(cls.ARCH, v)

    @model_validator(mode="after")
    def _preset_weights(self) -> ClipWeightsRules:
        check_preset_weights(getattr(self, "preset", None), getattr(self, "weights", "random"))
        return self


class ClipOptions(ClipWeightsRules):
    weights: str = Field("openai", description="random, an open_clip tag (openai), "
                         "actionclip-k400 (ViT-B/16 only: ActionCLIP's Kinetics-400 checkpoint, "
                         "the paper code's starting weights) or a file path")
    feature: Literal["pre_proj", "proj"] = Field(
        "pre_proj", description="ViT: 768-D CLS after ln_post (the paper's) or 512-D joint space")
    preset: Literal["tiny"] | None = Field(None, description="tiny: random 64 px towers (tests)")
    cache_dir: str | None = Field(None, description="where tagged weights are looked for")
    quick_gelu: bool | None = Field(None, description="None infers (OpenAI weights: True)")
    batch_size: int = Field(64, ge=1, description="frames per forward pass (speed only)")
    seed: int = Field(0, description="seed of random initialisation")

class ClipVitB16Options(ClipOptions):
    """``clip-vit-b16``."""

    ARCH = "ViT-B-16"


class ClipRn50Options(ClipOptions):
    """``clip-rn50``: ``actionclip-k400`` is a ViT-B/16 checkpoint, so not among its tags."""

    ARCH = "RN50"
