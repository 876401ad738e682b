"""The fit's Adam over one flat buffer (optim.py) updates as Adam over each tensor does, and
hands the parameters back as they were."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from gesturebench_mstcn.optim import flat_adam


def _model(seed: int) -> nn.Module:
    torch.manual_seed(seed)
    return nn.Sequential(nn.Conv1d(5, 16, 3, padding=1), nn.ReLU(), nn.Conv1d(16, 4, 1))


def _loss(model: nn.Module, step: int) -> torch.Tensor:
    torch.manual_seed(100 + step)
    x = torch.randn(1, 5, 37)
    return model(x).square().mean() + model[0].weight.abs().sum() * 1e-3


@pytest.mark.parametrize("weight_decay", [0.0, 0.01])
def test_flat_adam_updates_as_adam_over_each_tensor(weight_decay):
    mine, theirs = _model(0), _model(0)
    adam = torch.optim.Adam(theirs.parameters(), lr=1e-2, weight_decay=weight_decay,
                            fused=True)
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with flat_adam(mine, lr=1e-2, weight_decay=weight_decay) as optimiser:
            for step in range(5):
                optimiser.zero_grad()
                _loss(mine, step).backward()
                optimiser.step()
                adam.zero_grad(set_to_none=True)
                _loss(theirs, step).backward()
                adam.step()
                for a, b in zip(mine.parameters(), theirs.parameters(), strict=True):
                    torch.testing.assert_close(a.grad, b.grad, rtol=0, atol=0)
                    torch.testing.assert_close(a, b, rtol=1e-6, atol=1e-7)
    finally:
        torch.set_num_threads(previous)
    moved = [(a - p).abs().max().item() for a, p in zip(mine.parameters(),
                                                         _model(0).parameters(), strict=True)]
    assert min(moved) > 1e-3  # five steps of lr 1e-2 moved every tensor


def test_the_parameters_share_one_buffer_while_training_and_own_theirs_after():
    model = _model(1)
    before = {n: p.detach().clone() for n, p in model.named_parameters()}
    with flat_adam(model, lr=1e-3, weight_decay=0.0) as optimiser:
        ptrs = [p.data_ptr() for p in model.parameters()]
        assert ptrs[0] == optimiser.flat.data_ptr()
        assert all(p.grad is not None and not p.grad.any() for p in model.parameters())
        _loss(model, 0).backward()
        assert optimiser.flat.grad.abs().sum() > 0  # backward accumulated into the buffer
        optimiser.step()
        flat = optimiser.flat.detach().clone()
    params = list(model.parameters())
    assert all(p.grad is None for p in params)
    assert len({p.untyped_storage().data_ptr() for p in params}) == len(params)
    assert torch.equal(torch.cat([p.detach().reshape(-1) for p in params]), flat)
    assert any(not torch.equal(p, before[n]) for n, p in model.named_parameters())
    state = model.state_dict()  # a checkpoint holds each tensor alone
    assert all(t.untyped_storage().nbytes() == t.numel() * 4 for t in state.values())


def test_parameters_of_two_dtypes_are_refused():
    model = _model(2)
    model[2].double()
    with pytest.raises(ValueError, match="2 devices or dtypes"), \
            flat_adam(model, lr=1e-3, weight_decay=0.0):
        pass
