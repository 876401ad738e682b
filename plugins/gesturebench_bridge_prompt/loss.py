"""The Bridge-Prompt contrastive loss: KL to a soft "same label" target, both directions.

For one pair of embedding sets (clips ``a``, texts ``b``, both (B, D)):

- logits = ``logit_scale.exp()`` x cosine similarity, (B, B);
- target = row-softmax(10 x G), G[i, j] = 1 when clips i and j carry the same label;
- per direction, KL(target || softmax(logits)) summed over the batch and divided by B (the
  reference's ``KLDivLoss(reduction="mean") * B``); image->text and text->image are averaged.

The total is the integrated term + the sum (not the mean) over ordinal slots + the count term.
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence
from dataclasses import dataclass

import torch
import torch.nn.functional as F

#: The reference's sharpness of the soft target.
TARGET_SHARPNESS = 10.0


def same_label(keys: Sequence[Hashable], device: torch.device | str | None = None) -> torch.Tensor:
    """(B, B) float 0/1 matrix: 1 where ``keys[i] == keys[j]`` (``None`` matches ``None``)."""
    codes: dict[Hashable, int] = {}
    ids = torch.tensor([codes.setdefault(k, len(codes)) for k in keys], device=device)
    return (ids[:, None] == ids[None, :]).float()


def soft_target(g: torch.Tensor, sharpness: float = TARGET_SHARPNESS) -> torch.Tensor:
    return torch.softmax(sharpness * g, dim=1)


def contrastive_kl(a: torch.Tensor, b: torch.Tensor, g: torch.Tensor,
                   logit_scale: torch.Tensor, sharpness: float = TARGET_SHARPNESS
                   ) -> torch.Tensor:
    """Symmetric KL loss between clip embeddings ``a`` and text embeddings ``b``."""
    a = F.normalize(a.float(), dim=-1)
    b = F.normalize(b.float(), dim=-1)
    logits = logit_scale.float().exp() * a @ b.t()
    i2t = F.kl_div(F.log_softmax(logits, dim=1), soft_target(g.float(), sharpness),
                   reduction="batchmean")
    t2i = F.kl_div(F.log_softmax(logits.t(), dim=1), soft_target(g.float().t(), sharpness),
                   reduction="batchmean")
    return (i2t + t2i) / 2


@dataclass(frozen=True)
class LossTerms:
    total: torch.Tensor
    integrated: torch.Tensor
    ordinal: torch.Tensor  #: (K,) one term per slot
    count: torch.Tensor


def bridge_prompt_loss(z_k: torch.Tensor, z_c: torch.Tensor, z_count: torch.Tensor,
                       text_sem: torch.Tensor, text_int: torch.Tensor, text_cnt: torch.Tensor,
                       slot_keys: Sequence[Sequence[Hashable]], counts: Sequence[int],
                       logit_scale: torch.Tensor, sharpness: float = TARGET_SHARPNESS
                       ) -> LossTerms:
    """``z_k``/``text_sem``: (B, K, D); the rest (B, D). ``slot_keys[i][k]`` names what slot k
    of clip i is (``None`` if empty); the integrated target compares whole key tuples."""
    device = z_c.device
    k = z_k.shape[1]
    g_int = same_label([tuple(keys) for keys in slot_keys], device)
    loss_int = contrastive_kl(z_c, text_int, g_int, logit_scale, sharpness)
    ordinal = torch.stack([
        contrastive_kl(z_k[:, j], text_sem[:, j],
                       same_label([keys[j] for keys in slot_keys], device), logit_scale,
                       sharpness)
        for j in range(k)])
    loss_cnt = contrastive_kl(z_count, text_cnt, same_label(list(counts), device), logit_scale,
                              sharpness)
    return LossTerms(total=loss_int + ordinal.sum() + loss_cnt, integrated=loss_int,
                     ordinal=ordinal, count=loss_cnt)
