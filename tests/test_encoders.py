"""The CLIP and pytorchvideo encoders: specs, features, weights resolution, tuning."""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path

import numpy as np
import pytest
import torch

from gesturebench import create_encoder
from gesturebench.cache import file_sha256
from gesturebench.errors import GestureBenchError, WeightsNotFoundError
from gesturebench.interfaces import UNLABELED, Clip, Gesture, TuningData, Vocabulary
from gesturebench.testing import check_encoder_contract, check_plugin_is_lazy
from gesturebench.weights import random_sha256, weights_kind

NAMES = ("clip-vit-b16", "clip-rn50", "i3d-r50", "resnet3d")
TINY_DIMS = {"clip-vit-b16": 64, "clip-rn50": 64, "i3d-r50": 256, "resnet3d": 256}


@pytest.fixture(autouse=True)
def _offline(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """No test may reach for the network or a user's weights cache."""
    monkeypatch.setenv("GESTUREBENCH_OFFLINE", "1")
    monkeypatch.setenv("GESTUREBENCH_WEIGHTS", str(tmp_path / "weights"))
    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "torch"))
    monkeypatch.setenv("HF_HOME", str(tmp_path / "hf"))


@functools.cache
def tiny(name: str, **options: object):
    return create_encoder(name, weights="random", preset="tiny", **options)


def batch_for(spec, n: int = 2, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    side = spec.input_size
    shape = ((n, 3, side, side) if spec.frames_per_clip == 1
             else (n, 3, spec.frames_per_clip, side, side))
    return torch.randn(shape, generator=g)


@pytest.mark.parametrize("module", ["gesturebench_clip", "gesturebench_pytorchvideo"])
def test_plugins_register_lazily(module: str) -> None:
    registered = check_plugin_is_lazy(module)
    expected = {"gesturebench_clip": ["clip-vit-b16", "clip-rn50"],
                "gesturebench_pytorchvideo": ["i3d-r50", "resnet3d"]}[module]
    assert registered["encoders"] == expected


@pytest.mark.parametrize("name", NAMES)
def test_tiny_encoders_keep_the_contract_and_their_spec(name: str) -> None:
    encoder = check_encoder_contract(
        functools.partial(create_encoder, name, weights="random", preset="tiny"), n_frames=3)
    spec = encoder.spec
    assert spec.name == name
    assert spec.feature_dim == TINY_DIMS[name]
    assert spec.input_size == 64
    assert spec.weights == "random"
    assert spec.channels_last is (name != "clip-vit-b16")
    if name.startswith("clip"):
        assert spec.frames_per_clip == 1
        assert spec.mean == pytest.approx((0.48145466, 0.4578275, 0.40821073))
    else:
        assert (spec.frames_per_clip, spec.clip_stride) == (4, 2)  # tiny defaults
        assert spec.mean == (0.45, 0.45, 0.45)
    assert encoder.weights_sha256() == random_sha256(0)


@pytest.mark.parametrize("name", NAMES)
def test_random_init_is_seeded(name: str) -> None:
    a, b = tiny(name), create_encoder(name, weights="random", preset="tiny", seed=1)
    x = batch_for(a.spec)
    with torch.inference_mode():
        assert not torch.allclose(a.encode(x), b.encode(x))
    assert a.weights_sha256() != b.weights_sha256()
    assert a.config()["seed"] == 0 and b.config()["seed"] == 1


def test_vit_pre_proj_is_the_cls_token_before_the_projection() -> None:
    from gesturebench_clip.models import image_features

    pre, proj = tiny("clip-vit-b16"), tiny("clip-vit-b16", feature="proj")
    x = batch_for(pre.spec, 3)
    with torch.inference_mode():
        p = image_features(pre.model, x, "pre_proj")
        visual = pre.model.visual
        manual = visual.ln_post(visual.transformer(visual._embeds(x)))[:, 0]
        torch.testing.assert_close(p, manual)
        torch.testing.assert_close(p @ visual.proj, pre.model.encode_image(x))
        assert proj.encode(x).shape == (3, 64)
    assert pre.config()["feature"] == "pre_proj" and proj.config()["feature"] == "proj"


def test_rn50_ignores_feature_for_the_cache_key() -> None:
    a, b = tiny("clip-rn50"), tiny("clip-rn50", feature="proj")
    assert a.config() == b.config()
    assert a.config()["feature"] == "attnpool"


@pytest.mark.parametrize("temporal, fed", [("window", 4), ("single", 1), ("repeat", 4)])
def test_video_temporal_modes(temporal: str, fed: int) -> None:
    enc = tiny("i3d-r50", temporal=temporal)
    assert enc.spec.frames_per_clip == (4 if temporal == "window" else 1)
    x = batch_for(enc.spec, 2)
    seen = []
    hook = enc.net.blocks[0].register_forward_hook(lambda m, i, o: seen.append(i[0].shape[2]))
    try:
        with torch.inference_mode():
            assert enc.encode(x).shape == (2, 256)
    finally:
        hook.remove()
    assert seen == [fed]  # T the network really saw


def test_repeat_mode_equals_a_clip_of_one_frame_repeated() -> None:
    rep, win = tiny("resnet3d", temporal="repeat"), tiny("resnet3d")
    frame = batch_for(rep.spec, 1)
    clip = frame.unsqueeze(2).repeat(1, 1, 4, 1, 1)
    with torch.inference_mode():
        torch.testing.assert_close(rep.encode(frame), win.encode(clip), rtol=1e-4, atol=1e-5)


def test_options_are_checked() -> None:
    with pytest.raises(GestureBenchError, match="unknown option.*colour"):
        create_encoder("clip-vit-b16", weights="random", preset="tiny", colour=1)
    with pytest.raises(GestureBenchError, match="unknown option.*wieghts"):
        create_encoder("i3d-r50", wieghts="random")
    with pytest.raises(GestureBenchError, match="temporal"):
        create_encoder("resnet3d", weights="random", preset="tiny", temporal="sideways")
    with pytest.raises(GestureBenchError, match="feature"):
        create_encoder("clip-rn50", weights="random", preset="tiny", feature="logits")
    with pytest.raises(GestureBenchError, match="no pretrained weights"):
        create_encoder("clip-rn50", weights="openai", preset="tiny")


# ---- weights ---------------------------------------------------------------------------------


def test_weights_kind() -> None:
    assert weights_kind("random") == "random"
    assert weights_kind("openai") == "tag"
    assert weights_kind("kinetics400") == "tag"
    assert weights_kind("model.pt") == "path"
    assert weights_kind("/x/y") == "path"


@pytest.mark.parametrize("name, file", [("clip-vit-b16", "ViT-B-16-openai.safetensors"),
                                        ("clip-rn50", "RN50-openai.safetensors"),
                                        ("i3d-r50", "I3D_8x8_R50.pyth"),
                                        ("resnet3d", "SLOW_8x8_R50.pyth")])
def test_missing_tagged_weights_fail_in_one_line_naming_the_file(name: str, file: str,
                                                                 tmp_path: Path) -> None:
    with pytest.raises(WeightsNotFoundError) as info:
        create_encoder(name)  # the default tag
    message = str(info.value)
    assert "\n" not in message
    assert file in message
    folder = (tmp_path / "weights" / "open_clip" if name.startswith("clip")
              else tmp_path / "torch" / "hub" / "checkpoints")
    assert f"{folder}/" in message
    assert "https://" in message


def test_missing_weights_file_names_it(tmp_path: Path) -> None:
    with pytest.raises(WeightsNotFoundError, match="nope.pt"):
        create_encoder("clip-rn50", weights=str(tmp_path / "nope.pt"), preset="tiny")


def test_tag_resolves_to_the_file_put_where_the_error_said(tmp_path: Path) -> None:
    from gesturebench_clip.models import resolve_clip_weights
    from gesturebench_pytorchvideo.models import resolve_video_weights

    clip_file = tmp_path / "weights" / "open_clip" / "ViT-B-16-openai.safetensors"
    video_file = tmp_path / "torch" / "hub" / "checkpoints" / "I3D_8x8_R50.pyth"
    for f in (clip_file, video_file):
        f.parent.mkdir(parents=True)
        f.write_bytes(b"not really weights")
    r = resolve_clip_weights("ViT-B-16", "openai")
    assert r.path == clip_file and r.sha256() == hashlib.sha256(b"not really weights").hexdigest()
    assert resolve_video_weights("i3d_r50", "kinetics400").path == video_file


@pytest.mark.parametrize("suffix, wrap", [(".pt", None), (".pt", "state_dict"),
                                          (".pt", "module"), (".safetensors", None)])
def test_clip_weights_from_a_path_load_exactly_with_quick_gelu(tmp_path: Path, suffix: str,
                                                               wrap: str | None) -> None:
    from open_clip.transformer import QuickGELU
    from safetensors.torch import save_file

    source = create_encoder("clip-vit-b16", weights="random", preset="tiny", seed=7)
    state = {k: v.contiguous() for k, v in source.model.state_dict().items()}
    path = tmp_path / f"tuned{suffix}"
    if suffix == ".safetensors":
        save_file(state, str(path))
    elif wrap == "state_dict":
        torch.save({"state_dict": state, "epoch": 3}, path)
    elif wrap == "module":
        torch.save({f"module.{k}": v for k, v in state.items()}, path)
    else:
        torch.save(state, path)
    loaded = create_encoder("clip-vit-b16", weights=str(path), preset="tiny")
    x = batch_for(loaded.spec)
    with torch.inference_mode():
        torch.testing.assert_close(loaded.encode(x), source.encode(x))
    assert loaded.weights_sha256() == file_sha256(path)
    assert loaded.config()["weights"] == "file" and loaded.config()["quick_gelu"] is True
    acts = [m for m in loaded.model.visual.modules() if isinstance(m, QuickGELU)]
    assert acts, "OpenAI-style weights from a path must run with QuickGELU"
    gelu = create_encoder("clip-vit-b16", weights=str(path), preset="tiny", quick_gelu=False)
    assert not [m for m in gelu.model.visual.modules() if isinstance(m, QuickGELU)]


def test_weights_of_another_architecture_fail_in_one_line(tmp_path: Path) -> None:
    path = tmp_path / "rn.pt"
    torch.save(tiny("clip-rn50").model.state_dict(), path)
    with pytest.raises(GestureBenchError) as info:
        create_encoder("clip-vit-b16", weights=str(path), preset="tiny")
    assert "\n" not in str(info.value) and "rn.pt" in str(info.value)
    with pytest.raises(GestureBenchError, match="do not fit"):
        create_encoder("i3d-r50", weights=str(path), preset="tiny")


def test_video_weights_from_a_zoo_style_checkpoint(tmp_path: Path) -> None:
    source = create_encoder("resnet3d", weights="random", preset="tiny", seed=3)
    path = tmp_path / "SLOW.pyth"
    torch.save({"model_state": source.net.state_dict(), "epoch": 196}, path)
    loaded = create_encoder("resnet3d", weights=str(path), preset="tiny")
    x = batch_for(loaded.spec)
    with torch.inference_mode():
        torch.testing.assert_close(loaded.encode(x), source.encode(x))
    assert loaded.weights_sha256() == file_sha256(path)


@pytest.mark.slow
def test_full_architectures_build_with_random_weights() -> None:
    expected = {("clip-vit-b16", "pre_proj"): 768, ("clip-vit-b16", "proj"): 512,
                ("clip-rn50", "pre_proj"): 1024, ("i3d-r50", None): 2048,
                ("resnet3d", None): 2048}
    for (name, feature), dim in expected.items():
        options = {"feature": feature} if feature else {"temporal": "single"}
        enc = create_encoder(name, weights="random", **options)
        assert enc.spec.feature_dim == dim and enc.spec.input_size == 224
        side = 224 if name.startswith("clip") else 64  # 3D ResNets pool globally
        with torch.inference_mode():
            out = enc.encode(torch.randn(1, 3, side, side))
        assert out.shape == (1, dim), name


# ---- supervised tuning -----------------------------------------------------------------------


def test_majority_label() -> None:
    from gesturebench_pytorchvideo.tuning import majority_label

    assert majority_label([2, 2, 1, UNLABELED, UNLABELED, UNLABELED]) == 2
    assert majority_label([UNLABELED] * 3) is None
    assert majority_label([3, 1, 1, 3]) == 1  # ties: the smallest


def tuning_data(n_clips: int = 3) -> TuningData:
    vocab = Vocabulary((Gesture("G1", "reach", "Gesture 1"), Gesture("G2", "push", "Gesture 2"),
                        Gesture("G3", "pull", "Gesture 3")))
    rng = np.random.default_rng(0)
    clips = [Clip("v", tuple(range(i * 4, i * 4 + 4)), (i % 3, i % 3, UNLABELED, i % 3), 1)
             for i in range(n_clips)]
    clips.append(Clip("v", (0, 1, 2, 3), (UNLABELED,) * 4, 1))  # no labelled frame: skipped
    frames = rng.integers(0, 255, (64, 80, 80, 3), dtype=np.uint8)

    def read_clip(clip: Clip, size: int) -> np.ndarray:
        return np.stack([frames[i][:size, :size] for i in clip.frames])

    return TuningData(dataset="fake", task="T", vocabulary=vocab, full_vocabulary=vocab,
                      clips=clips, label_text="description", video_ids=("v",),
                      split_hash="abc", read_clip=read_clip)


def tunable(**options: object):
    return create_encoder("i3d-r50", weights="random", preset="tiny", tuning="supervised",
                          tune_batch_size=2, lr=0.01, lr_milestones=[3], **options)


def test_supervised_tuning_trains_checkpoints_resumes_and_saves(tmp_path: Path) -> None:
    from gesturebench_pytorchvideo.encoder import state_sha256

    data = tuning_data()
    x = batch_for(tiny("i3d-r50").spec)
    enc = tunable(epochs=1)
    assert enc.spec.tuning == "supervised" and enc.config()["tune"]["epochs"] == 1
    before = enc.weights_sha256()
    stats = enc.tune(data, tmp_path / "a")
    assert stats["clips"] == 3 and stats["skipped_clips"] == 1 and stats["steps"] == 2
    assert len(stats["losses"]) == 1 and np.isfinite(stats["losses"]).all()
    assert (tmp_path / "a" / "supervised_tune.pt").is_file()
    assert enc.weights_sha256() != before

    more = tunable(epochs=2)  # resumes the 1-epoch checkpoint, runs epoch 2 only
    resumed = more.tune(data, tmp_path / "a")
    assert resumed["resumed_from_epoch"] == 1 and resumed["steps"] == 4
    fresh = tunable(epochs=2)
    fresh.tune(data, tmp_path / "b")
    assert state_sha256(more.net) == state_sha256(fresh.net)  # resuming changes nothing

    path = tmp_path / "tuned.pt"
    more.save_tuned(path)
    other = tunable(epochs=2)
    other.load_tuned(path)
    assert other.weights_sha256() == file_sha256(path)
    with torch.inference_mode():
        torch.testing.assert_close(other.encode(x), more.encode(x))
        assert not torch.allclose(other.encode(x), tiny("i3d-r50").encode(x))


def test_tuning_needs_labelled_clips_and_supervised_mode(tmp_path: Path) -> None:
    data = tuning_data(0)
    with pytest.raises(GestureBenchError, match="no tuning clip"):
        tunable(epochs=1).tune(data, tmp_path)
    with pytest.raises(GestureBenchError, match="tuning=supervised"):
        tiny("resnet3d").tune(tuning_data(), tmp_path)
