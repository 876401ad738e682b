"""``numerics: fp16-weights``: the paper code's fp16 CLIP towers, step by step.

Why it matters: the paper's code keeps the CLIP weights in fp16 (the CLIP repository's
``convert_weights``: conv and linear weights and biases, attention projections, and the
``proj`` / ``text_projection`` matrices; layer norms, embeddings and ``logit_scale`` stay fp32).
Before each optimiser step it casts them to fp32, steps, and casts them back to fp16. The fp32
values live only for that step, so an update smaller than half an fp16 ulp of the weight is
rounded away: at the paper's lr of 5e-6, every weight with ``|w| > 2**-6`` ends each Adam step
exactly where it started (and weight decay never acts). ``numerics: mixed`` (the default)
keeps fp32 weights and trains under autocast, so its towers move more than the code's did.

Here the fp16 parameters stay fp16 for the whole run (so DDP, checkpoints and the forward see
what the code's model was) and the optimiser steps persistent fp32 *masters* that are reloaded
from the fp16 values before every step: the same arithmetic as casting there and back.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import torch
from torch import nn

#: Attributes of ``nn.MultiheadAttention`` that ``convert_weights`` casts (on any module).
_ATTENTION = ("in_proj_weight", "q_proj_weight", "k_proj_weight", "v_proj_weight",
              "in_proj_bias", "bias_k", "bias_v")
#: Parameters cast wherever a module holds them under these names.
_PROJECTIONS = ("text_projection", "proj")


def fp16_parameters(model: nn.Module) -> list[nn.Parameter]:
    """The parameters the paper code holds in fp16, each once, in module order."""
    out: dict[int, nn.Parameter] = {}

    def add(p: Any) -> None:
        if isinstance(p, nn.Parameter):
            out.setdefault(id(p), p)

    for module in model.modules():
        if isinstance(module, (nn.Conv1d, nn.Conv2d, nn.Linear)):
            add(module.weight)
            add(module.bias)
        # nn.MultiheadAttention's projections, and those of attention modules that hold them
        # under the same names (open_clip's own ``Attention``)
        for name in _ATTENTION + _PROJECTIONS:
            add(getattr(module, name, None))
    return list(out.values())


class HalfWeights:
    """fp16 parameters with fp32 masters that the optimiser steps.

    Build it before the optimiser and give the optimiser :meth:`param_groups` (the fp16
    parameters replaced by their masters); then call :meth:`zero_grad` with the optimiser's and
    :meth:`step` instead of ``optimizer.step()``.
    """

    def __init__(self, params: Iterable[nn.Parameter]) -> None:
        self.params = list(params)
        for p in self.params:
            p.data = p.data.to(torch.float16)
        self.masters: list[nn.Parameter] = []
        self._master_of: dict[int, nn.Parameter] = {}

    def attach(self) -> None:
        """Make the fp32 masters, where the parameters are now (call after ``.to(device)``)."""
        self.masters = [nn.Parameter(p.detach().float(), requires_grad=p.requires_grad)
                        for p in self.params]
        self._master_of = {id(p): m for p, m in zip(self.params, self.masters, strict=True)}

    def param_groups(self, groups: list[dict[str, Any]]) -> list[dict[str, Any]]:
        """``groups`` with every fp16 parameter replaced by its fp32 master."""
        if not self.masters:
            self.attach()
        return [{**g, "params": [self._master_of.get(id(p), p) for p in g["params"]]}
                for g in groups]

    def zero_grad(self) -> None:
        for p in self.params:
            p.grad = None

    @torch.no_grad()
    def step(self, optimizer: torch.optim.Optimizer) -> None:
        """Cast to fp32, step, round back to fp16: what the paper code did around its step."""
        for p, m in zip(self.params, self.masters, strict=True):
            m.copy_(p)  # exact: what survives of the last step is the fp16 value
            m.grad = None if p.grad is None else p.grad.float()
        optimizer.step()
        for p, m in zip(self.params, self.masters, strict=True):
            p.copy_(m)  # round to the nearest fp16: a sub-half-ulp update is lost here
            m.grad = None

    def release(self) -> None:
        """Back to fp32 parameters (exact), e.g. to encode with the tuned weights."""
        for p in self.params:
            p.data = p.data.float()
        self.masters, self._master_of = [], {}
