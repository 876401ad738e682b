"""The built-in heads: ``mstcn++``, ``mstcn`` and ``linear`` (notes/mstcn_metrics.md §1)."""

from __future__ import annotations

from typing import Any, ClassVar

import torch
from torch import nn

from .base import TemporalHead
from .layers import PredictionGeneration, SingleStage, masked, refine


class MSTCNPlusPlusHead(TemporalHead):
    """MS-TCN++ (Li et al., TPAMI 2020): a dual-dilated prediction-generation stage, then
    ``num_r`` refinement stages, each fed the class softmax of the stage before.

    With the defaults, ``in_dim=2048`` and 10 classes it has 993,768 parameters.
    """

    name = "mstcn++"
    ARCH_DEFAULTS: ClassVar[dict[str, Any]] = {
        "num_layers_pg": 11, "num_layers_r": 10, "num_r": 3, "num_f_maps": 64, "dropout": 0.5}

    def build(self) -> None:
        c = self._config
        kernels = c["kernels"]
        self.pg = PredictionGeneration(self.in_dim, c["num_f_maps"], self.num_classes,
                                       c["num_layers_pg"], c["dropout"], kernels)
        self.refinements = nn.ModuleList(
            SingleStage(self.num_classes, c["num_f_maps"], self.num_classes, c["num_layers_r"],
                        c["dropout"], kernels) for _ in range(c["num_r"]))

    def forward(self, x: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        return torch.stack(refine(self.refinements, self.pg(x, mask), mask))


class MSTCNHead(TemporalHead):
    """MS-TCN (Farha & Gall, CVPR 2019): ``num_stages`` stages of ``num_layers`` dilated
    residual layers; 50 epochs by default, as in its reference code."""

    name = "mstcn"
    ARCH_DEFAULTS: ClassVar[dict[str, Any]] = {
        "num_stages": 4, "num_layers": 10, "num_f_maps": 64, "dropout": 0.5}
    TRAINING_OVERRIDES: ClassVar[dict[str, Any]] = {"epochs": 50}

    def build(self) -> None:
        c = self._config
        kernels = c["kernels"]
        self.stage1 = SingleStage(self.in_dim, c["num_f_maps"], self.num_classes,
                                  c["num_layers"], c["dropout"], kernels)
        self.stages = nn.ModuleList(
            SingleStage(self.num_classes, c["num_f_maps"], self.num_classes, c["num_layers"],
                        c["dropout"], kernels) for _ in range(c["num_stages"] - 1))

    def forward(self, x: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        return torch.stack(refine(self.stages, self.stage1(x, mask), mask))


class LinearHead(TemporalHead):
    """A per-frame linear probe: one 1×1 convolution, no temporal context. Trained with
    cross-entropy only by default (``lambda_smooth=0``)."""

    name = "linear"
    ARCH_DEFAULTS: ClassVar[dict[str, Any]] = {"dropout": 0.0}
    TRAINING_OVERRIDES: ClassVar[dict[str, Any]] = {"lambda_smooth": 0.0}

    def build(self) -> None:
        self.dropout = nn.Dropout(self._config["dropout"])
        self.classifier = nn.Conv1d(self.in_dim, self.num_classes, 1)

    def forward(self, x: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        return masked(self.classifier(self.dropout(x)), mask)[None]
