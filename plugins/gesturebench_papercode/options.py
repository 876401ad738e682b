"""The options of ``i3d-inception`` and ``r3d-50``, declared for validation (no torch here).

The defaults are the paper's code: ``i3d/train_i3d.py`` and ``3DCNN_Resnet/train_3Dresnet.py``
(SGD lr 0.1, momentum 0.9, weight decay 1e-7, MultiStepLR at steps 300 and 1000, 2500
optimiser steps of 4 accumulated batches of 40 clips), and their feature extraction (I3D: each
frame fed alone; 3D-ResNet: each frame repeated 16 times). The encoders validate their keyword
arguments with these models too, so a suite and ``create_encoder`` see the same rules.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any, ClassVar, Literal

from pydantic import Field, field_validator, model_validator

from gesturebench.options import (
    PluginOptions,
    check_preset_weights,
    check_weights_tag,
    precision_option,
)
from gesturebench.weights import weights_kind
from gesturebench_papercode.weights import I3D_PUBLISHED, I3D_TAG, i3d_tag_file


class PaperCodeOptions(PluginOptions):
    """What both paper-code baselines accept."""

    #: the encoder these options build, and the weights tags it knows (besides random and
    #: a file path)
    ENCODER: ClassVar[str]
    WEIGHT_TAGS: ClassVar[tuple[str, ...]] = ()

    @classmethod
    def weights_files(cls, options: Mapping[str, Any]) -> list[tuple[Path, str]]:
        """The file a real run reads its weights from (``validate`` and ``--dry-run`` list
        it); here, not beside the network, so that asking imports no torch."""
        weights = str(options.get("weights", cls.model_fields["weights"].default))
        if weights_kind(weights) == "path":
            return [(Path(weights).expanduser(), f"{cls.ENCODER} weights")]
        if weights in cls.WEIGHT_TAGS:
            return [(i3d_tag_file(options.get("cache_dir")), f"{cls.ENCODER} weights "
                     f"{weights!r}, {I3D_PUBLISHED}")]
        return []

    weights: str = Field("random", description="random or a file path")
    preset: Literal["tiny"] | None = Field(
        None, description="tiny: the same architecture at 1/8 width, 64 px (tests, demo)")
    cache_dir: str | None = Field(None, description="where tagged weights are looked for "
                                  "(default $GESTUREBENCH_WEIGHTS)")
    temporal: Literal["window", "single", "repeat"] = Field(
        "single", description="a centred clip, the frame alone, or the frame repeated "
                              "frames_per_clip times (as gesturebench_pytorchvideo's encoders)")
    frames_per_clip: int | None = Field(
        None, ge=1, description="clip length for window/repeat and for tuning (16; tiny 4)")
    clip_stride: int | None = Field(
        None, ge=1, description="frames between clip frames in window mode (4; tiny 2)")
    batch_size: int | None = Field(None, ge=1, description="clips per forward pass (speed only)")
    channels_last: bool = Field(False, description="channels_last_3d memory format (speed only)")
    seed: int = Field(0, description="seed of random initialisation and of tuning")
    tuning: Literal["none", "supervised"] = Field(
        "supervised", description="supervised: the code's recipe, per fold, on the fold's "
                                  "tuning users only")
    tuning_users: Literal["fold", "paper"] = Field(
        "fold", description="paper: every task's videos but the test user's (the code's leak)")
    steps: int = Field(2500, ge=1, description="optimiser steps")
    clip_batch: int = Field(40, ge=1, description="clips per forward/backward batch")
    accumulation: int = Field(4, ge=1, description="batches accumulated per optimiser step")
    accumulate: Literal["mean", "sum"] = Field(
        "mean", description="mean: each batch's loss / accumulation (I3D code); sum: not "
                            "divided (3D-ResNet code)")
    lr: float = Field(0.1, gt=0, description="SGD learning rate")
    momentum: float = Field(0.9, ge=0, description="SGD momentum")
    weight_decay: float = Field(1e-7, ge=0, description="SGD weight decay")
    lr_milestones: tuple[int, ...] = Field((300, 1000),
                                           description="optimiser steps where lr drops 10x")
    loss: Literal["bce", "ce"] = Field(
        "bce", description="bce: 0.5 per-frame + 0.5 max-pooled BCE on one-hot frames (I3D "
                           "code); ce: cross-entropy on each clip's majority label")
    background_class: bool = Field(
        False, description="unlabeled frames are class 0 (16 classes on JIGSAWS, 3D-ResNet "
                           "code); else they are left out of the loss")
    checkpoint_every: int = Field(50, ge=1, description="steps between resume checkpoints")
    tune_precision: Literal["auto", "fp32", "bf16"] = precision_option(
        "auto", "training-3d", "tuning autocast (auto: bf16 only where this machine's bf16 3D "
        "convolutions pass the self-test)")

    @field_validator("weights")
    @classmethod
    def _known_tag(cls, v: str) -> str:
        return check_weights_tag(v, cls.WEIGHT_TAGS)

    @model_validator(mode="after")
    def _preset_weights(self) -> PaperCodeOptions:
        check_preset_weights(self.preset, self.weights)
        return self


class InceptionI3dOptions(PaperCodeOptions):
    """``i3d-inception``: Inception-v1 I3D from ImageNet-inflated weights, fine-tuned."""

    ENCODER = "i3d-inception"
    WEIGHT_TAGS = (I3D_TAG,)
    weights: str = Field("rgb-imagenet", description="random, rgb-imagenet "
                         "($GESTUREBENCH_WEIGHTS/i3d/rgb_imagenet.pt, pytorch-i3d's file) or a "
                         "file path in that state-dict layout")
    crop: Literal["native", "resize"] = Field(
        "native", description="native: 224 crops of the frame at its own resolution (random "
                              "in tuning, centred in extraction), scaled up only when the "
                              "shorter side is under 226, as the code; resize: the shorter "
                              "side resized first (a wider field of view)")


class Resnet3dOptions(PaperCodeOptions):
    """``r3d-50``: Hara et al.'s 3D-ResNet-50, trained from scratch with 16 classes."""

    ENCODER = "r3d-50"
    weights: str = Field("random", description="random (the code: trained from scratch) or a "
                         "file path in the code's resnet.py state-dict layout")
    temporal: Literal["window", "single", "repeat"] = Field(
        "repeat", description="a centred clip, the frame alone, or the frame repeated "
                              "frames_per_clip times (the code: 16 times)")
    channels_last: bool = Field(True, description="channels_last_3d memory format (speed only)")
    accumulate: Literal["mean", "sum"] = Field(
        "sum", description="sum: the code backpropagates each batch's undivided loss")
    loss: Literal["bce", "ce"] = Field("ce", description="ce: the code's cross-entropy on "
                                       "each clip's majority frame label")
    background_class: bool = Field(True, description="unlabeled frames are class 0, as the "
                                   "code's 16 classes")


def tuning_mode(options: dict[str, Any]) -> str:
    """The tuning phase these options select (both encoders tune unless ``tuning: none``)."""
    return str(options.get("tuning", "supervised"))
