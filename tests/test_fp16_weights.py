"""``numerics: fp16-weights``: the paper code's fp16 CLIP towers, whose optimiser step is taken
in fp32 and rounded back, so that an update below half an fp16 ulp is lost."""

from __future__ import annotations

import pytest
import torch
from test_bridge_prompt import FAST, _trainer, make_data  # the tiny Bridge-Prompt kit
from torch import nn

import gesturebench
from gesturebench.errors import GestureBenchError
from gesturebench_bridge_prompt.numerics import HalfWeights, fp16_parameters

LR = 5e-6  #: the paper's learning rate for both towers


def one_adamw_step(numerics: str, value: float, lr: float = LR) -> torch.Tensor:
    """One AdamW step (the paper's betas and eps, no weight decay) on a linear layer whose
    weights are all ``value`` and whose gradient is 1 everywhere: the update is ``lr``."""
    layer = nn.Linear(4, 3, bias=False)
    nn.init.constant_(layer.weight, value)
    half = HalfWeights([layer.weight]) if numerics == "fp16-weights" else None
    groups = [{"params": [layer.weight]}]
    opt = torch.optim.AdamW(half.param_groups(groups) if half else groups, lr=lr,
                            betas=(0.9, 0.98), eps=1e-8, weight_decay=0.0)
    layer.weight.grad = torch.ones_like(layer.weight)
    if half:
        half.step(opt)
    else:
        opt.step()
    return layer.weight.detach()


def test_an_update_below_half_an_fp16_ulp_is_lost_and_kept_without_it() -> None:
    ulp = torch.finfo(torch.float16).eps * 0.5  # the fp16 spacing just above 0.5
    assert ulp / 2 > LR  # the paper's step is below half an ulp of a weight of 0.5
    held = one_adamw_step("fp16-weights", 0.5)
    assert held.dtype == torch.float16 and torch.all(held == 0.5)  # rounded back: lost
    mixed = one_adamw_step("mixed", 0.5)
    assert mixed.dtype == torch.float32
    torch.testing.assert_close(mixed, torch.full_like(mixed, 0.5 - LR), rtol=0, atol=1e-9)
    # the same rule moves a weight when the step is more than half an ulp
    big = one_adamw_step("fp16-weights", 0.5, lr=ulp)
    assert torch.all(big == torch.tensor(0.5 - ulp, dtype=torch.float16))


def test_fp16_parameters_are_those_the_code_converts() -> None:
    enc = gesturebench.create_encoder("bridge-prompt-vit-b16", weights="random", preset="tiny")
    names = {id(p): n for n, p in enc.model.named_parameters()}
    chosen = {names[id(p)] for p in fp16_parameters(enc.model)}
    for name in ("visual.conv1.weight", "visual.proj", "text_projection",
                 "visual.transformer.resblocks.0.attn.in_proj_weight",
                 "visual.transformer.resblocks.0.attn.in_proj_bias",
                 "transformer.resblocks.1.attn.out_proj.weight",
                 "transformer.resblocks.1.mlp.c_fc.bias"):
        assert name in chosen, name
    for name in ("token_embedding.weight", "positional_embedding", "visual.class_embedding",
                 "visual.positional_embedding", "visual.ln_pre.weight", "ln_final.bias",
                 "transformer.resblocks.0.ln_1.weight", "logit_scale"):
        assert name not in chosen, name


def step_once(numerics: str) -> tuple[dict[str, torch.Tensor], dict[str, torch.Tensor], dict]:
    """One training step of a tiny Bridge-Prompt run at the paper's lr; weights before and
    after, for the parameters the code holds in fp16."""
    data, _ = make_data()
    enc = gesturebench.create_encoder("bridge-prompt-vit-b16",
                                      **{**FAST, "amp": "off", "numerics": numerics})
    chosen = {id(p) for p in fp16_parameters(enc.model)}
    trainer = _trainer(enc, data)
    params = {n: p for n, p in trainer.model.clip.named_parameters() if id(p) in chosen}
    before = {n: p.detach().clone() for n, p in params.items()}
    ids = list(range(trainer.batch_size))
    trainer.train_step(torch.stack([trainer.loader.read(i) for i in ids]), ids, epoch=0)
    return before, {n: p.detach().clone() for n, p in params.items()}, trainer.stats(None)


def test_tuning_at_the_paper_lr_leaves_large_fp16_weights_where_they_were() -> None:
    before, after, stats = step_once("fp16-weights")
    assert stats["numerics"] == "fp16-weights" and stats["amp"] == "float16"
    assert all(t.dtype == torch.float16 for t in after.values())
    large = {n: before[n].float().abs() > 2 ** -6 for n in before}  # half an ulp > lr
    assert sum(int(m.sum()) for m in large.values()) > 1000
    assert all(torch.equal(after[n][m], before[n][m]) for n, m in large.items())
    assert any(not torch.equal(after[n][~m], before[n][~m]) for n, m in large.items())

    before, after, stats = step_once("mixed")
    assert stats["numerics"] == "mixed" and all(t.dtype == torch.float32 for t in after.values())
    large = {n: before[n].abs() > 2 ** -6 for n in before}
    moved = sum(int((after[n][m] != before[n][m]).sum()) for n, m in large.items())
    assert moved > 0.9 * sum(int(m.sum()) for m in large.values())  # kept without fp16


def test_a_tuned_fp16_encoder_encodes_in_fp32_and_the_option_is_checked(tmp_path) -> None:
    data, _ = make_data()
    enc = gesturebench.create_encoder("bridge-prompt-vit-b16",
                                      **{**FAST, "epochs": 1, "numerics": "fp16-weights"})
    assert enc.config()["numerics"] == "fp16-weights"
    stats = enc.tune(data, tmp_path / "work")
    assert stats["numerics"] == "fp16-weights"
    assert {p.dtype for p in enc.model.parameters()} == {torch.float32}
    with torch.inference_mode():
        assert torch.isfinite(enc.encode(torch.randn(2, 3, 64, 64))).all()
    with pytest.raises(GestureBenchError, match="numerics"):
        gesturebench.create_encoder("bridge-prompt-vit-b16", **{**FAST, "numerics": "fp8"})
