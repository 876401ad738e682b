"""The Bridge-Prompt fusion module: a transformer over [CNT], ordinal token, [SEP], frames.

It exists only during tuning (the frame encoder is what is kept). For each clip it runs once per
ordinal slot k -- all slots of all clips in one batch of ``B * K`` sequences -- and returns:

- ``z_k``: (B, K, D), the mean over frames of (transformer frame output + the frame embedding);
- ``z_c``: (B, D), the mean of ``z_k`` over k;
- ``z_count``: (B, D), the [CNT] output averaged over the k runs.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn


@dataclass(frozen=True)
class FusionOutput:
    z_k: torch.Tensor
    z_c: torch.Tensor
    z_count: torch.Tensor


def _small_normal_(t: torch.Tensor, std: float = 0.02) -> torch.Tensor:
    """Normal(0, 1) folded into (-2, 2) by fmod, times ``std`` (the reference init)."""
    with torch.no_grad():
        return t.copy_(torch.randn_like(t).fmod_(2.0).mul_(std))


class BridgePromptFusion(nn.Module):
    """``nn.TransformerEncoder`` (post-norm, ReLU, PyTorch defaults) plus a final LayerNorm."""

    def __init__(self, width: int, frames: int, *, layers: int = 6, heads: int = 8,
                 ffn: int = 2048, dropout: float = 0.1) -> None:
        super().__init__()
        if width % heads:
            raise ValueError(f"fusion width {width} is not divisible by {heads} heads")
        self.width = width
        self.frames = frames
        self.cnt_token = nn.Parameter(_small_normal_(torch.empty(1, 1, width)))
        self.sep_token = nn.Parameter(_small_normal_(torch.empty(1, 1, width)))
        self.positional = nn.Parameter(_small_normal_(torch.empty(1, frames + 3, width)))
        layer = nn.TransformerEncoderLayer(width, heads, dim_feedforward=ffn, dropout=dropout,
                                           batch_first=True)
        self.encoder = nn.TransformerEncoder(layer, layers, norm=nn.LayerNorm(width),
                                             enable_nested_tensor=False)

    def forward(self, frames: torch.Tensor, ordinals: torch.Tensor) -> FusionOutput:
        """``frames``: (B, T, D) projected frame embeddings; ``ordinals``: (K, D) embeddings
        of the ordinal prompts, or (B, K, D) when each clip brings its own copy (as the
        reference code encoded them)."""
        b, t, d = frames.shape
        k = ordinals.shape[-2]
        if t != self.frames:
            raise ValueError(f"fusion module built for {self.frames} frames, got {t}")
        ordinals = ordinals.to(frames.dtype)
        seq = torch.cat([
            self.cnt_token.to(frames.dtype).expand(b, k, 1, d),
            (ordinals[:, :, None, :] if ordinals.dim() == 3
             else ordinals[None, :, None, :]).expand(b, k, 1, d),
            self.sep_token.to(frames.dtype).expand(b, k, 1, d),
            frames[:, None].expand(b, k, t, d),
        ], dim=2).reshape(b * k, t + 3, d)
        out = self.encoder(seq + self.positional.to(frames.dtype)).reshape(b, k, t + 3, d)
        z_k = (out[:, :, 3:] + frames[:, None]).mean(dim=2)
        return FusionOutput(z_k=z_k, z_c=z_k.mean(dim=1), z_count=out[:, :, 0].mean(dim=1))
