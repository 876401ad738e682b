"""The options of the built-in heads, declared for validation (no torch here).

Training options are shared; each head adds its architecture's. Defaults mirror
``base.TRAINING_DEFAULTS`` and each head's ``ARCH_DEFAULTS``; the head itself stays the
authority on resolved values (``Head.config()`` keys the fit stage).
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from gesturebench.options import PluginOptions, precision_option


class TrainingOptions(PluginOptions):
    epochs: int | None = Field(None, ge=1, description="training epochs (head default)")
    lr: float | None = Field(None, gt=0, description="Adam learning rate")
    weight_decay: float | None = Field(None, ge=0, description="Adam weight decay")
    batch_size: int | None = Field(None, ge=1, description="videos per step")
    sample_rate: int | None = Field(None, ge=1, description="keep every n-th feature frame")
    lambda_smooth: float | None = Field(None, ge=0, description="weight of the T-MSE loss")
    clamp: float | None = Field(None, gt=0, description="clamp of the T-MSE log-ratio")
    precision: Literal["fp32", "bf16"] | None = precision_option(None, "training",
                                                                 "autocast of the head")
    kernels: Literal["fused", "fused-native", "fused-mkl", "fused-onednn", "reference"] | None = (
        Field(None, description="fused kernels (the layer compiled in C for this CPU where a C "
                                "compiler and AVX-512 allow, else a GEMM library chosen per "
                                "CPU; fused-native, fused-mkl or fused-onednn force one) or "
                                "plain nn.Conv1d (same maths)"))


class MSTCNPlusPlusOptions(TrainingOptions):
    num_layers_pg: int | None = Field(None, ge=1, description="prediction-generation layers")
    num_layers_r: int | None = Field(None, ge=1, description="layers per refinement stage")
    num_r: int | None = Field(None, ge=0, description="refinement stages")
    num_f_maps: int | None = Field(None, ge=1, description="feature maps")
    dropout: float | None = Field(None, ge=0, le=1, description="dropout probability")


class MSTCNOptions(TrainingOptions):
    num_stages: int | None = Field(None, ge=1, description="stages")
    num_layers: int | None = Field(None, ge=1, description="dilated layers per stage")
    num_f_maps: int | None = Field(None, ge=1, description="feature maps")
    dropout: float | None = Field(None, ge=0, le=1, description="dropout probability")


class LinearOptions(TrainingOptions):
    dropout: float | None = Field(None, ge=0, le=1, description="dropout on the features")
