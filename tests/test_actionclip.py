"""The ``actionclip-k400`` weights tag: ActionCLIP's Kinetics-400 ViT-B/16 checkpoint, in the
layout the paper's code loads, for ``clip-vit-b16`` and ``bridge-prompt-vit-b16``."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from gesturebench import create_encoder
from gesturebench.cache import file_sha256
from gesturebench.errors import GestureBenchError, WeightsNotFoundError
from gesturebench.stages.extract import encoder_key


@pytest.fixture(autouse=True)
def _offline(monkeypatch: pytest.MonkeyPatch, tmp_path_factory: pytest.TempPathFactory) -> None:
    monkeypatch.setenv("GESTUREBENCH_OFFLINE", "1")
    monkeypatch.setenv("HF_HOME", str(tmp_path_factory.getbasetemp() / "hf"))


def openai_vit_b16_layout() -> dict[str, tuple[int, ...]]:
    """OpenAI CLIP ViT-B/16's state-dict keys and shapes (Radford et al. 2021: 224 px, patch
    16, 12 x 768-wide vision layers, 12 x 512-wide text layers, 77 tokens of a 49408-word
    vocabulary, a 512-D joint space), written out from that architecture."""
    layout: dict[str, tuple[int, ...]] = {
        "positional_embedding": (77, 512), "text_projection": (512, 512), "logit_scale": (),
        "visual.class_embedding": (768,), "visual.positional_embedding": (197, 768),
        "visual.proj": (768, 512), "visual.conv1.weight": (768, 3, 16, 16),
        "visual.ln_pre.weight": (768,), "visual.ln_pre.bias": (768,),
        "visual.ln_post.weight": (768,), "visual.ln_post.bias": (768,),
        "token_embedding.weight": (49408, 512), "ln_final.weight": (512,),
        "ln_final.bias": (512,),
    }
    for tower, width in (("visual.transformer", 768), ("transformer", 512)):
        for i in range(12):
            block = f"{tower}.resblocks.{i}"
            layout.update({
                f"{block}.attn.in_proj_weight": (3 * width, width),
                f"{block}.attn.in_proj_bias": (3 * width,),
                f"{block}.attn.out_proj.weight": (width, width),
                f"{block}.attn.out_proj.bias": (width,),
                f"{block}.ln_1.weight": (width,), f"{block}.ln_1.bias": (width,),
                f"{block}.mlp.c_fc.weight": (4 * width, width),
                f"{block}.mlp.c_fc.bias": (4 * width,),
                f"{block}.mlp.c_proj.weight": (width, 4 * width),
                f"{block}.mlp.c_proj.bias": (width,),
                f"{block}.ln_2.weight": (width,), f"{block}.ln_2.bias": (width,),
            })
    return layout


def actionclip_checkpoint(clip_state: dict[str, torch.Tensor]) -> dict[str, object]:
    """ActionCLIP's training checkpoint: fp16 CLIP tensors under ``model_state_dict``
    (DataParallel ``module.`` prefixes), next to its fusion module, optimiser and epoch."""
    return {
        "epoch": 49,
        "model_state_dict": {f"module.{k}": v.half() for k, v in clip_state.items()},
        "fusion_model_state_dict": {"module.frame_position_embeddings.weight":
                                    torch.zeros(77, 512),
                                    "module.transformer.resblocks.0.attn.in_proj_weight":
                                    torch.zeros(1536, 512)},
        "optimizer_state_dict": {"state": {}, "param_groups": []},
    }


def random_state(layout: dict[str, tuple[int, ...]], seed: int) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return {k: torch.empty(shape, dtype=torch.float16).uniform_(-0.04, 0.04, generator=g)
            for k, shape in layout.items()}


def test_the_tag_loads_a_fabricated_full_size_checkpoint_with_every_key(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("GESTUREBENCH_WEIGHTS", str(tmp_path))
    target = tmp_path / "actionclip" / "vit-b-16-32f.pt"
    target.parent.mkdir()
    checkpoint = actionclip_checkpoint(random_state(openai_vit_b16_layout(), 0))
    torch.save(checkpoint, target)
    clip = create_encoder("clip-vit-b16", weights="actionclip-k400")  # strict: every key fits
    loaded = clip.model.state_dict()
    assert set(loaded) == set(openai_vit_b16_layout())  # no missing, no unexpected key
    saved = checkpoint["model_state_dict"]
    assert all(torch.equal(v, saved[f"module.{k}"].float()) for k, v in loaded.items())
    assert clip.config()["weights"] == "actionclip-k400" and clip.config()["quick_gelu"]
    assert clip.weights_sha256() == file_sha256(target)
    assert clip.spec.feature_dim == 768 and clip.spec.input_size == 224


def test_a_missing_tag_file_is_one_line_naming_it_and_the_model_zoo(tmp_path: Path,
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("GESTUREBENCH_WEIGHTS", str(tmp_path / "weights"))
    for name in ("clip-vit-b16", "bridge-prompt-vit-b16"):
        with pytest.raises(WeightsNotFoundError) as info:
            create_encoder(name, weights="actionclip-k400")
        message = str(info.value)
        assert "\n" not in message and "vit-b-16-32f.pt" in message
        assert f"{tmp_path / 'weights' / 'actionclip'}/" in message
        assert "ActionCLIP project's model zoo" in message
    with pytest.raises(GestureBenchError, match="ViT-B/16"):
        create_encoder("clip-rn50", weights="actionclip-k400")


def tiny_checkpoint(path: Path, seed: int, arch: str = "clip-vit-b16") -> dict:
    source = create_encoder(arch, weights="random", preset="tiny", seed=seed)
    checkpoint = actionclip_checkpoint(source.model.state_dict())
    torch.save(checkpoint, path)
    return checkpoint


def test_the_layout_from_a_path_features_follow_the_weights_and_keys_the_file(
        tmp_path: Path) -> None:
    a, b = tmp_path / "a.pt", tmp_path / "b.pt"
    tiny_checkpoint(a, seed=1)
    tiny_checkpoint(b, seed=2)
    enc_a = create_encoder("clip-vit-b16", weights=str(a), preset="tiny")
    enc_b = create_encoder("clip-vit-b16", weights=str(b), preset="tiny")
    bp_a = create_encoder("bridge-prompt-vit-b16", weights=str(a), preset="tiny")
    assert bp_a.config()["base_weights_sha256"] == file_sha256(a)
    rounded = create_encoder("clip-vit-b16", weights="random", preset="tiny", seed=1)
    rounded.model.load_state_dict({k: v.half().float() for k, v in
                                   rounded.model.state_dict().items()})
    x = torch.randn(2, 3, 64, 64)
    with torch.inference_mode():
        torch.testing.assert_close(enc_a.encode(x), rounded.encode(x))  # the fp16 values, all
        torch.testing.assert_close(bp_a.encode(x), enc_a.encode(x))  # BP starts from them
        assert not torch.allclose(enc_a.encode(x), enc_b.encode(x))
    assert enc_a.weights_sha256() == file_sha256(a) != enc_b.weights_sha256() == file_sha256(b)
    assert encoder_key(enc_a) != encoder_key(enc_b)
    key = encoder_key(enc_a)
    tiny_checkpoint(a, seed=3)  # the same path, other bytes: a new encoder keys differently
    assert encoder_key(create_encoder("clip-vit-b16", weights=str(a), preset="tiny")) != key
    assert encoder_key(enc_a) == key  # what was loaded keeps its identity


def test_a_wrong_architecture_fails_in_one_line_naming_the_first_bad_key(tmp_path: Path) -> None:
    path = tmp_path / "rn50.pt"
    checkpoint = tiny_checkpoint(path, seed=0, arch="clip-rn50")
    vit_keys = set(create_encoder("clip-vit-b16", weights="random", preset="tiny")
                   .model.state_dict())
    vit_shapes = create_encoder("clip-vit-b16", weights="random", preset="tiny")\
        .model.state_dict()
    first = next(k[len("module."):] for k, v in checkpoint["model_state_dict"].items()
                 if k[len("module."):] not in vit_keys
                 or vit_shapes[k[len("module."):]].shape != v.shape)
    with pytest.raises(GestureBenchError) as info:
        create_encoder("clip-vit-b16", weights=str(path), preset="tiny")
    message = str(info.value)
    assert "\n" not in message and "rn50.pt" in message and repr(first) in message


def test_dry_run_names_the_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from gesturebench.plugins import registry

    monkeypatch.setenv("GESTUREBENCH_WEIGHTS", str(tmp_path))
    want = [(str(tmp_path / "actionclip" / "vit-b-16-32f.pt"),)]
    for name in ("clip-vit-b16", "bridge-prompt-vit-b16"):  # declared at registration
        entry = registry("encoders").get(name)
        files = entry.needed_files({"weights": "actionclip-k400"})
        assert [f[:1] for f in files] == want and "ActionCLIP" in files[0][1]
        assert entry.needed_files({"weights": "random"}) == []
