"""Masked temporal building blocks of MS-TCN and MS-TCN++ (notes/mstcn_metrics.md §1).

Tensors are ``(B, channels, T)``. ``mask`` is ``(B, 1, T)`` with 1 on real frames and 0 on
padding, or ``None`` when every frame is real (batch size 1). Every activation is multiplied by
the mask before it reaches a kernel-3 convolution, so padded frames are exactly zero there, as
the zero padding of a single video is: a padded batch computes what its videos compute one by
one. (ms-tcn masks after each residual layer; masking after the 1×1 input convolution too
closes the one leak it leaves, the bias at padded frames.)

Each layer computes either through ``nn.Conv1d`` / ``nn.Dropout`` (``impl="reference"``,
the plain PyTorch formulation of the reference code) or through :mod:`.kernels` (``fused`` and
its variants, the default): the same parameters and the same maths, a fit faster on a CPU
(BENCHMARKS.md). Where the kernels' route is the compiled layer or oneDNN, a stage's 1×1 in
writes its activations time-major, ``(B, T, C)``, and every layer runs so
(:meth:`time_major`, told the route).
"""

from __future__ import annotations

from collections.abc import Callable

import torch
import torch.nn.functional as F
from torch import nn

from . import kernels


def masked(x: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
    return x if mask is None else x * mask


class DualDilatedLayer(nn.Module):
    """MS-TCN++ prediction-generation layer: two dilated kernel-3 convs, fused by a 1×1."""

    def __init__(self, channels: int, dilation_a: int, dilation_b: int, dropout: float,
                 impl: str = "fused") -> None:
        super().__init__()
        self.fused = impl != "reference"
        self.conv_a = nn.Conv1d(channels, channels, 3, padding=dilation_a, dilation=dilation_a)
        self.conv_b = nn.Conv1d(channels, channels, 3, padding=dilation_b, dilation=dilation_b)
        self.fuse = nn.Conv1d(2 * channels, channels, 1)
        self.dropout = nn.Dropout(dropout)

    def forward(self, x: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
        if self.fused and kernels.stacks_taps(x):
            taps, bias, shifts = kernels.dual_conv_taps(self.conv_a, self.conv_b, self.fuse)
            return masked(kernels.residual_layer(x, taps, bias, shifts, None, self.dropout.p,
                                                 self.training), mask)
        if self.fused:
            out = kernels.fused_dual_conv(x, self.conv_a, self.conv_b, self.fuse)
            return masked(x + kernels.dropout(F.relu(out), self.dropout.p, self.training),
                          mask)
        out = self.fuse(torch.cat([self.conv_a(x), self.conv_b(x)], dim=1))
        return masked(x + self.dropout(F.relu(out)), mask)

    def time_major(self, x: torch.Tensor, mask: torch.Tensor | None, route: str = "onednn"
                   ) -> torch.Tensor:
        """The layer on time-major ``x`` ``(B, T, C)`` (``mask`` ``(B, T, 1)``) by
        ``route`` (:func:`~kernels.gemm_route`)."""
        return masked(kernels.time_major_layer(
            x, self.tap_parts(kernels.runs_compiled(x, route)), route), mask)

    def tap_parts(self, compiled: bool) -> kernels.TapParts:
        """The layer as one convolution of five taps (three when the dilations are equal),
        folded in C where ``compiled``."""
        taps, bias, shifts = kernels.dual_conv_taps(self.conv_a, self.conv_b, self.fuse,
                                                    compiled)
        return kernels.TapParts(taps, bias, shifts, None, _rate(self.dropout))


class DilatedResidualLayer(nn.Module):
    """MS-TCN layer: dilated kernel-3 conv, ReLU, 1×1 conv, dropout, residual."""

    def __init__(self, channels: int, dilation: int, dropout: float,
                 impl: str = "fused") -> None:
        super().__init__()
        self.fused = impl != "reference"
        self.conv_dilated = nn.Conv1d(channels, channels, 3, padding=dilation, dilation=dilation)
        self.conv_1x1 = nn.Conv1d(channels, channels, 1)
        self.dropout = nn.Dropout(dropout)

    def forward(self, x: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
        if self.fused and kernels.stacks_taps(x):
            parts = self.tap_parts()
            return masked(kernels.residual_layer(x, parts.stacked(), parts.bias, parts.shifts,
                                                 self.conv_1x1, self.dropout.p,
                                                 self.training), mask)
        if self.fused:
            hidden = F.relu(kernels.dilated_conv(x, self.conv_dilated))
            out = kernels.dropout(kernels.pointwise(hidden, self.conv_1x1), self.dropout.p,
                                  self.training)
            return masked(x + out, mask)
        out = self.dropout(self.conv_1x1(F.relu(self.conv_dilated(x))))
        return masked(x + out, mask)

    def time_major(self, x: torch.Tensor, mask: torch.Tensor | None, route: str = "onednn"
                   ) -> torch.Tensor:
        """The layer on time-major ``x`` ``(B, T, C)`` (``mask`` ``(B, T, 1)``) by
        ``route`` (:func:`~kernels.gemm_route`)."""
        return masked(kernels.time_major_layer(x, self.tap_parts(), route), mask)

    def tap_parts(self, compiled: bool = False) -> kernels.TapParts:
        """The layer as :mod:`.kernels` takes it: the dilated conv's own weight as its taps,
        whether ``compiled`` or not (there is nothing to fold)."""
        d = self.conv_dilated.dilation[0]
        return kernels.TapParts(self.conv_dilated.weight, self.conv_dilated.bias, (-d, 0, d),
                                self.conv_1x1, _rate(self.dropout))


def _rate(dropout: nn.Dropout) -> float:
    """The dropout rate in effect: ``p`` while training, else 0."""
    return dropout.p if dropout.training else 0.0


class PredictionGeneration(nn.Module):
    """MS-TCN++ first stage: 1×1 in, layer ``i`` with dilations ``2**(L-1-i)`` and ``2**i``,
    1×1 out to class logits."""

    def __init__(self, in_dim: int, num_f_maps: int, num_classes: int, num_layers: int,
                 dropout: float, impl: str = "fused") -> None:
        super().__init__()
        self.impl = impl
        self.conv_in = nn.Conv1d(in_dim, num_f_maps, 1)
        self.layers = nn.ModuleList(
            DualDilatedLayer(num_f_maps, 2 ** (num_layers - 1 - i), 2 ** i, dropout, impl)
            for i in range(num_layers))
        self.conv_out = nn.Conv1d(num_f_maps, num_classes, 1)

    def forward(self, x: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
        return run_stage(self, x, mask)


class SingleStage(nn.Module):
    """A stack of dilated residual layers (dilation ``2**i``) between two 1×1 convs: an MS-TCN
    stage, and an MS-TCN++ refinement stage."""

    def __init__(self, in_dim: int, num_f_maps: int, num_classes: int, num_layers: int,
                 dropout: float, impl: str = "fused") -> None:
        super().__init__()
        self.impl = impl
        self.conv_in = nn.Conv1d(in_dim, num_f_maps, 1)
        self.layers = nn.ModuleList(DilatedResidualLayer(num_f_maps, 2 ** i, dropout, impl)
                                    for i in range(num_layers))
        self.conv_out = nn.Conv1d(num_f_maps, num_classes, 1)

    def forward(self, x: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
        return run_stage(self, x, mask)


def run_stage(stage: PredictionGeneration | SingleStage, x: torch.Tensor,
              mask: torch.Tensor | None) -> torch.Tensor:
    """1×1 in, the stage's layers, 1×1 out to class logits, masked between."""
    channels = stage.conv_in.out_channels
    if kernels.runs_time_major(x, stage.impl, channels):
        return _run_stage_time_major(stage, x, mask,
                                     kernels.gemm_route(stage.impl, x.device, channels))
    conv: Callable[[torch.Tensor, nn.Conv1d], torch.Tensor] = (
        (lambda t, c: c(t)) if stage.impl == "reference" else kernels.pointwise)
    f = masked(conv(x, stage.conv_in), mask)
    for layer in stage.layers:
        f = layer(f, mask)
    return masked(conv(f, stage.conv_out), mask)


def _run_stage_time_major(stage: PredictionGeneration | SingleStage, x: torch.Tensor,
                          mask: torch.Tensor | None, route: str) -> torch.Tensor:
    """:func:`run_stage` with the layers time-major: the 1×1 in writes ``(B, T, C)`` rows
    straight from the ``(B, D, T)`` input (:class:`~kernels.TimeMajorInput` for one video),
    and the 1×1 out reads them back to ``(B, K, T)`` logits (BLAS takes the transposed
    operands, so neither end copies the activations)."""
    mask_t = None if mask is None else mask.transpose(1, 2)
    w_in, b_in = stage.conv_in.weight[:, :, 0], stage.conv_in.bias
    if x.shape[0] == 1:
        f = kernels.TimeMajorInput.apply(x, w_in, b_in)
    else:
        f = torch.matmul(x.transpose(1, 2), w_in.t()) + b_in
    f = masked(f, mask_t)
    if mask is None and f.shape[0] == 1 and kernels.runs_compiled(f, route):
        f = kernels.compiled_stage(f, [layer.tap_parts(True) for layer in stage.layers])
    else:
        for layer in stage.layers:
            f = layer.time_major(f, mask_t, route)
    w_out, b_out = stage.conv_out.weight[:, :, 0], stage.conv_out.bias[:, None]
    if f.shape[0] == 1:
        logits = torch.addmm(b_out, w_out, f[0].t())[None]
    else:
        logits = torch.matmul(w_out, f.transpose(1, 2)) + b_out
    return masked(logits, mask)


def refine(stages: nn.ModuleList, logits: torch.Tensor, mask: torch.Tensor | None
           ) -> list[torch.Tensor]:
    """Run refinement ``stages``, each on the masked class softmax of the stage before."""
    outputs = [logits]
    for stage in stages:
        logits = stage(masked(F.softmax(logits, dim=1), mask), mask)
        outputs.append(logits)
    return outputs
