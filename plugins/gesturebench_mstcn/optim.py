"""The fit's optimiser: Adam's fused kernel over one buffer that holds every parameter.

Why: MS-TCN++ has about 100 parameter tensors. Torch's fused Adam still pays a few µs for
each (its step counters, its grouping by device), ``zero_grad`` walks them all and autograd
hands each gradient over on its own: about 2.7 ms of a CPU step, whatever the video's length
(BENCHMARKS.md). While a fit trains, every parameter is a view into one flat tensor and its
gradient a view into one flat gradient, which backward accumulates into in place: one tensor
for Adam, one fill to zero the gradients. The update rule is Adam's; float rounding may differ
only where Adam's kernel splits the one buffer between threads differently from the many.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import torch
from torch import nn


class FlatAdam:
    """Adam (fused kernel) over ``params`` held in one flat buffer (:func:`flat_adam`)."""

    def __init__(self, params: list[nn.Parameter], *, lr: float, weight_decay: float) -> None:
        self.params = params
        self.flat = nn.Parameter(torch.cat([p.detach().reshape(-1) for p in params]))
        self.flat.grad = torch.zeros_like(self.flat)
        start = 0
        for p in params:
            end = start + p.numel()
            p.data = self.flat.data[start:end].view_as(p)
            p.grad = self.flat.grad[start:end].view_as(p)
            start = end
        self.adam = torch.optim.Adam([self.flat], lr=lr, weight_decay=weight_decay,
                                     fused=True)

    def zero_grad(self) -> None:
        """Zero every gradient in place (``None`` would cut the views off the buffer)."""
        self.flat.grad.zero_()

    def step(self) -> None:
        self.adam.step()

    def release(self) -> None:
        """Give each parameter its own storage again, without a gradient."""
        for p in self.params:
            p.data = p.data.clone()
            p.grad = None


@contextmanager
def flat_adam(module: nn.Module, *, lr: float, weight_decay: float
              ) -> Iterator[FlatAdam]:
    """Adam for ``module``'s parameters, held in one buffer until the block ends; they must
    share a device and a dtype (a head's do)."""
    params = [p for p in module.parameters() if p.requires_grad]
    kinds = {(p.device, p.dtype) for p in params}
    if len(kinds) != 1:
        raise ValueError(f"flat_adam: parameters of {len(kinds)} devices or dtypes: {kinds}")
    optimiser = FlatAdam(params, lr=lr, weight_decay=weight_decay)
    try:
        yield optimiser
    finally:
        optimiser.release()
