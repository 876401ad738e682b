"""The options of ``i3d-r50`` and ``resnet3d``, declared for validation (no torch here)."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, field_validator, model_validator

from gesturebench.options import (
    PluginOptions,
    check_preset_weights,
    check_weights_tag,
    precision_option,
)

#: The weights tags of both architectures (pytorchvideo's Kinetics-400 8x8 checkpoints).
TAGS: tuple[str, ...] = ("kinetics400",)


class VideoResNetOptions(PluginOptions):
    weights: str = Field("kinetics400", description="random, kinetics400 or a file path")
    preset: Literal["tiny"] | None = Field(None, description="tiny: a small random 3D ResNet")
    cache_dir: str | None = Field(None, description="where tagged weights are looked for")
    temporal: Literal["window", "single", "repeat"] = Field(
        "window", description="a centred clip, the frame alone, or the frame repeated")
    frames_per_clip: int | None = Field(None, ge=1, description="clip length (model default)")
    clip_stride: int | None = Field(None, ge=1, description="frames between clip frames")
    batch_size: int | None = Field(None, ge=1, description="clips per forward pass")
    channels_last: bool = Field(True, description="channels_last memory format (speed only)")
    seed: int = Field(0, description="seed of random initialisation and tuning")
    tuning: Literal["none", "supervised"] = Field(
        "none", description="supervised: fine-tune as a clip classifier on the fold's tuning set")
    epochs: int = Field(5, ge=1, description="supervised tuning epochs")
    lr: float = Field(0.1, gt=0, description="SGD learning rate")
    momentum: float = Field(0.9, ge=0, description="SGD momentum")
    weight_decay: float = Field(1e-7, ge=0, description="SGD weight decay")
    tune_batch_size: int = Field(8, ge=1, description="clips per tuning step")
    lr_milestones: tuple[int, ...] = Field((300, 1000), description="steps where lr drops 10x")
    tune_precision: Literal["auto", "fp32", "bf16"] = precision_option(
        "auto", "training-3d", "tuning autocast (auto: bf16 only where this machine's bf16 3D "
        "convolutions pass the self-test)")

    @field_validator("weights")
    @classmethod
    def _known_tag(cls, v: str) -> str:
        return check_weights_tag(v, TAGS)

    @model_validator(mode="after")
    def _preset_weights(self) -> VideoResNetOptions:
        check_preset_weights(self.preset, self.weights)
        return self


def tuning_mode(options: dict[str, Any]) -> str:
    """The tuning phase these options select (the ``tuning`` option)."""
    return str(options.get("tuning", "none"))
