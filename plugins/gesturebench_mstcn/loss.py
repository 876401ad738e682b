"""The MS-TCN / MS-TCN++ training loss (notes/mstcn_metrics.md §2, §6.8–9).

Per stage: cross-entropy plus ``lambda_smooth`` × the truncated MSE of adjacent-frame
log-probabilities, ``mean(clamp((log p_t - detach(log p_{t-1}))², 0, clamp))``; stages summed.

Deviation for batches (recorded, invisible at batch size 1): each video's cross-entropy is
averaged over its own frames and its T-MSE over its own ``C·(T_i − 1)`` valid elements, then the
batch loss is the mean over videos. The reference pools the cross-entropy over the batch's
frames and keeps padding in the T-MSE denominator; with this normalisation a padded batch's
loss equals the mean of its videos' losses, and at batch size 1 it is the reference loss.
"""

from __future__ import annotations

import torch


def segmentation_loss(logits: torch.Tensor, targets: torch.Tensor,
                      mask: torch.Tensor | None = None, *, lambda_smooth: float = 0.15,
                      clamp: float = 16.0) -> torch.Tensor:
    """Loss of stacked stage logits ``(S, B, C, T)`` against ``targets`` ``(B, T)``.

    ``mask`` is ``(B, T)`` (or ``(B, 1, T)``), 1 on real frames; ``None`` means all real. A
    video of one frame has no adjacent pair and contributes no smoothing term.
    """
    stages, batch, classes, frames = logits.shape
    if logits.dtype in (torch.float16, torch.bfloat16):
        logits = logits.float()  # the loss is always computed in at least float32
    logp = torch.log_softmax(logits, dim=2)
    if mask is None:
        valid = logp.new_ones(batch, frames)
    else:
        valid = mask.reshape(batch, frames).to(logp.dtype)
    index = targets.clamp_min(0).long()[None, :, None, :].expand(stages, batch, 1, frames)
    nll = -logp.gather(2, index).squeeze(2)  # (S, B, T)
    n_frames = valid.sum(dim=1)  # (B,)
    ce = (nll * valid).sum(dim=-1) / n_frames.clamp_min(1)
    loss = ce
    if lambda_smooth:
        step = (logp[..., 1:] - logp[..., :-1].detach()) ** 2
        pairs = valid[:, 1:] * valid[:, :-1]  # (B, T - 1)
        tmse = (step.clamp(0, clamp) * pairs[None, :, None, :]).sum(dim=(2, 3))
        tmse = tmse / (classes * pairs.sum(dim=1)).clamp_min(1)
        loss = ce + lambda_smooth * tmse
    return loss.sum(dim=0).mean()
