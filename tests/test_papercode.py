"""The paper-code baselines ``i3d-inception`` and ``r3d-50``: architectures pinned to their
published layer tables, the weights they load, the code's recipe, the clip-encoder input
contract, a tiny suite end to end, and ``suites/paper-code.yaml``."""

from __future__ import annotations

import functools
import json
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from gesturebench import create_encoder
from gesturebench.cache import file_sha256
from gesturebench.cli import main
from gesturebench.errors import GestureBenchError, WeightsNotFoundError
from gesturebench.interfaces import UNLABELED, Clip, Gesture, TuningData, Vocabulary
from gesturebench.testing import check_encoder_contract, check_plugin_is_lazy
from gesturebench.weights import random_sha256

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True)
def _offline(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """No test may reach for the network or a user's weights or cache."""
    monkeypatch.setenv("GESTUREBENCH_OFFLINE", "1")
    monkeypatch.setenv("GESTUREBENCH_WEIGHTS", str(tmp_path / "weights"))
    monkeypatch.setenv("GESTUREBENCH_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "torch"))


@functools.cache
def tiny(name: str, **options: object):
    return create_encoder(name, weights="random", preset="tiny", **options)


def n_params(module: torch.nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


# ---- independent parameter counts, from the published layer tables --------------------------
#
# Inception-v1 (Szegedy et al. 2015, Table 1) inflated to 3D by Carreira & Zisserman (2017,
# Fig. 3): every convolution is followed by batch norm (2 affine parameters per channel) and
# has no bias; the "5x5" branch is a 3x3x3 convolution (as TF-slim's InceptionV1); the logits
# are a 1x1x1 convolution with a bias.
I3D_STEM = [(3, 64, 7), (64, 64, 1), (64, 192, 3)]  # (in, out, kernel)
I3D_MIXED = [  # #1x1, #3x3 reduce, #3x3, #5x5 reduce, #5x5, pool proj
    ("Mixed_3b", 64, 96, 128, 16, 32, 32), ("Mixed_3c", 128, 128, 192, 32, 96, 64),
    ("Mixed_4b", 192, 96, 208, 16, 48, 64), ("Mixed_4c", 160, 112, 224, 24, 64, 64),
    ("Mixed_4d", 128, 128, 256, 24, 64, 64), ("Mixed_4e", 112, 144, 288, 32, 64, 64),
    ("Mixed_4f", 256, 160, 320, 32, 128, 128), ("Mixed_5b", 256, 160, 320, 32, 128, 128),
    ("Mixed_5c", 384, 192, 384, 48, 128, 128),
]
# 3D-ResNet-50 (Hara et al. 2018, Table 1; He et al. 2016): a 7x7x7 stem of 64 channels,
# bottleneck stages of 3, 4, 6, 3 blocks on 64..512 planes (x4 out), projection shortcuts
# (type B) on the first block of each stage, batch norm after every convolution, fc + bias.
R3D_PLANES, R3D_BLOCKS = (64, 128, 256, 512), (3, 4, 6, 3)


def unit(cin: int, cout: int, k: int) -> int:
    return cin * cout * k ** 3 + 2 * cout


def i3d_table(scale: float = 1.0) -> tuple[list[tuple[int, int, int]], list[tuple[int, ...]]]:
    """The table with every channel count but the 3 input colours scaled."""
    stem = [(cin if cin == 3 else int(cin * scale), int(cout * scale), k)
            for cin, cout, k in I3D_STEM]
    return stem, [tuple(int(c * scale) for c in row[1:]) for row in I3D_MIXED]


def i3d_count(classes: int, scale: float = 1.0) -> tuple[int, int]:
    """(parameters, feature width) of I3D from the table."""
    stem, mixed = i3d_table(scale)
    total = sum(unit(*row) for row in stem)
    cin = stem[-1][1]
    for c0, c1a, c1b, c2a, c2b, c3 in mixed:
        total += (unit(cin, c0, 1) + unit(cin, c1a, 1) + unit(c1a, c1b, 3)
                  + unit(cin, c2a, 1) + unit(c2a, c2b, 3) + unit(cin, c3, 1))
        cin = c0 + c1b + c2b + c3
    return total + cin * classes + classes, cin


def r3d_count(classes: int, planes=R3D_PLANES, blocks=R3D_BLOCKS) -> tuple[int, int]:
    stem = planes[0]
    total = unit(3, stem, 7)
    cin = stem
    for p, n in zip(planes, blocks, strict=True):
        for j in range(n):
            total += unit(cin, p, 1) + unit(p, p, 3) + unit(p, 4 * p, 1)
            if j == 0:
                total += unit(cin, 4 * p, 1)
            cin = 4 * p
    return total + cin * classes + classes, cin


def test_full_architectures_match_their_published_layer_tables() -> None:
    i3d = create_encoder("i3d-inception", weights="random")
    assert i3d.spec.feature_dim == 1024
    assert (n_params(i3d.net), i3d.spec.feature_dim) == i3d_count(400)  # rgb_imagenet's logits
    r3d = create_encoder("r3d-50")
    assert (n_params(r3d.net), r3d.spec.feature_dim) == r3d_count(16)  # 15 gestures + background
    assert r3d.spec.feature_dim == 2048 and r3d.weights_sha256() == random_sha256(0)
    # the extraction the paper's code ran: I3D one frame at 224 px, the ResNet 16 copies of it
    assert (i3d.spec.frames_per_clip, i3d.spec.input_size, i3d.spec.mean) == (1, 224, (.5,) * 3)
    with torch.inference_mode():
        assert i3d.encode(torch.randn(1, 3, 224, 224)).shape == (1, 1024)


def test_tiny_presets_are_the_same_tables_at_one_eighth_width() -> None:
    assert n_params(tiny("i3d-inception").net) == i3d_count(400, 1 / 8)[0]
    assert n_params(tiny("r3d-50").net) == r3d_count(16, tuple(p // 8 for p in R3D_PLANES),
                                                     (1, 1, 1, 1))[0]


# ---- contract and input ------------------------------------------------------------------


def test_plugin_registers_lazily() -> None:
    assert check_plugin_is_lazy("gesturebench_papercode") == {
        "encoders": ["i3d-inception", "r3d-50"]}


@pytest.mark.parametrize("name", ["i3d-inception", "r3d-50"])
@pytest.mark.parametrize("temporal", ["single", "repeat", "window"])
def test_tiny_presets_keep_the_contract(name: str, temporal: str) -> None:
    enc = check_encoder_contract(functools.partial(
        create_encoder, name, weights="random", preset="tiny", temporal=temporal), n_frames=3)
    assert enc.spec.frames_per_clip == (4 if temporal == "window" else 1)
    assert enc.spec.tuning == "supervised" and enc.spec.input_size == 64


@pytest.mark.parametrize("name", ["i3d-inception", "r3d-50"])
@pytest.mark.parametrize("temporal, fed", [("window", 4), ("single", 1), ("repeat", 4)])
def test_temporal_modes_feed_what_they_say(name: str, temporal: str, fed: int) -> None:
    enc = tiny(name, temporal=temporal)
    first = enc.net.Conv3d_1a_7x7 if name == "i3d-inception" else enc.net.conv1
    seen: list[int] = []
    hook = first.register_forward_hook(lambda m, i, o: seen.append(i[0].shape[2]))
    side = enc.spec.input_size
    shape = (2, 3, 4, side, side) if temporal == "window" else (2, 3, side, side)
    try:
        with torch.inference_mode():
            out = enc.encode(torch.randn(shape))
    finally:
        hook.remove()
    assert out.shape == (2, enc.spec.feature_dim) and seen == [fed]


def test_repeat_equals_a_clip_of_one_frame_repeated() -> None:
    rep, win = tiny("r3d-50"), tiny("r3d-50", temporal="window")
    x = torch.randn(2, 3, 64, 64)
    with torch.inference_mode():
        torch.testing.assert_close(rep.encode(x), win.encode(x[:, :, None].expand(-1, -1, 4,
                                                                                     -1, -1)))


def test_options_are_checked_in_one_line() -> None:
    with pytest.raises(GestureBenchError, match="stpes"):
        create_encoder("i3d-inception", weights="random", stpes=3)
    with pytest.raises(GestureBenchError, match="loss"):
        create_encoder("r3d-50", loss="mse")
    with pytest.raises(GestureBenchError, match="tiny"):
        create_encoder("i3d-inception", preset="tiny")  # the tag has no tiny file
    with pytest.raises(GestureBenchError, match="rgb-imagenet"):
        create_encoder("r3d-50", weights="rgb-imagenet")


# ---- weights -------------------------------------------------------------------------------


def pytorch_i3d_state(seed: int = 0) -> dict[str, torch.Tensor]:
    """A state dict in pytorch-i3d's ``rgb_imagenet.pt`` layout, written from the table and
    that file's naming (``<endpoint>.conv3d`` / ``.bn``, branches ``b0 b1a b1b b2a b2b b3b``,
    400-class ``logits`` with a bias), random values, and no ``num_batches_tracked`` (the file
    predates them)."""
    g = torch.Generator().manual_seed(seed)
    state: dict[str, torch.Tensor] = {}

    def put(name: str, cin: int, cout: int, k: int) -> None:
        state[f"{name}.conv3d.weight"] = torch.randn(cout, cin, k, k, k, generator=g) * 0.05
        state[f"{name}.bn.weight"] = 1 + 0.1 * torch.randn(cout, generator=g)
        state[f"{name}.bn.bias"] = 0.1 * torch.randn(cout, generator=g)
        state[f"{name}.bn.running_mean"] = 0.1 * torch.randn(cout, generator=g)
        state[f"{name}.bn.running_var"] = 1 + torch.rand(cout, generator=g)

    for name, row in zip(("Conv3d_1a_7x7", "Conv3d_2b_1x1", "Conv3d_2c_3x3"), I3D_STEM,
                         strict=True):
        put(name, *row)
    cin = 192
    for name, c0, c1a, c1b, c2a, c2b, c3 in I3D_MIXED:
        for branch, i, o, k in (("b0", cin, c0, 1), ("b1a", cin, c1a, 1), ("b1b", c1a, c1b, 3),
                                ("b2a", cin, c2a, 1), ("b2b", c2a, c2b, 3),
                                ("b3b", cin, c3, 1)):
            put(f"{name}.{branch}", i, o, k)
        cin = c0 + c1b + c2b + c3
    state["logits.conv3d.weight"] = torch.randn(400, cin, 1, 1, 1, generator=g) * 0.01
    state["logits.conv3d.bias"] = torch.zeros(400)
    return state


def test_rgb_imagenet_loads_from_the_tag_file_and_keys_follow_it(tmp_path: Path) -> None:
    from gesturebench.stages.extract import encoder_key

    with pytest.raises(WeightsNotFoundError) as info:
        create_encoder("i3d-inception")  # the default tag, not on this machine
    message = str(info.value)
    assert "\n" not in message and "rgb_imagenet.pt" in message
    assert f"{tmp_path / 'weights' / 'i3d'}/" in message and "pytorch-i3d" in message

    target = tmp_path / "weights" / "i3d" / "rgb_imagenet.pt"
    target.parent.mkdir(parents=True)
    torch.save(pytorch_i3d_state(0), target)
    loaded = create_encoder("i3d-inception")
    assert loaded.config()["weights"] == "rgb-imagenet"
    assert loaded.weights_sha256() == file_sha256(target)
    assert torch.equal(loaded.net.Mixed_4c.b1b.conv3d.weight,
                       pytorch_i3d_state(0)["Mixed_4c.b1b.conv3d.weight"])
    x = torch.randn(1, 3, 224, 224)
    with torch.inference_mode():
        first = loaded.encode(x)
    key = encoder_key(loaded)

    torch.save(pytorch_i3d_state(1), target)  # other weights under the same tag
    again = create_encoder("i3d-inception")
    with torch.inference_mode():
        assert not torch.allclose(again.encode(x), first)
    assert again.weights_sha256() == file_sha256(target) != loaded.weights_sha256()
    assert encoder_key(again) != key


def test_a_file_that_does_not_fit_names_the_first_bad_key(tmp_path: Path) -> None:
    state = tiny("r3d-50").net.state_dict()
    path = tmp_path / "r3d.pt"
    bad = dict(state)
    bad["layer2.0.conv9.weight"] = bad.pop("layer2.0.conv1.weight")
    torch.save(bad, path)
    with pytest.raises(GestureBenchError) as info:
        create_encoder("r3d-50", weights=str(path), preset="tiny")
    assert "\n" not in str(info.value) and "r3d.pt" in str(info.value)
    assert "layer2.0.conv9.weight" in str(info.value)
    # the code's own checkpoints are module.-prefixed or plain, with any class count
    torch.save({f"module.{k}": v for k, v in state.items()}, path)
    assert create_encoder("r3d-50", weights=str(path), preset="tiny").weights_sha256() == \
        file_sha256(path)


# ---- the recipe ----------------------------------------------------------------------------


def tuning_data(n_clips: int = 6, *, frames: int = 8) -> TuningData:
    vocab = Vocabulary(tuple(Gesture(f"G{i}", f"gesture {i}", f"Gesture {i}")
                             for i in range(1, 4)))
    rng = np.random.default_rng(0)
    clips = []
    for i in range(n_clips):
        labels = [i % 3] * (frames - 2) + [UNLABELED, (i + 1) % 3]
        clips.append(Clip("v", tuple(range(i, i + frames)), tuple(labels), 1))
    clips.append(Clip("v", tuple(range(frames)), (UNLABELED,) * frames, 1))
    video = rng.integers(0, 255, (n_clips + frames, 80, 80, 3), dtype=np.uint8)

    def read_clip(clip: Clip, size: int) -> np.ndarray:
        return np.stack([video[f][:size, :size] for f in clip.frames])

    return TuningData(dataset="fake", task="T", vocabulary=vocab, full_vocabulary=vocab,
                      clips=clips, label_text="description", video_ids=("v",),
                      split_hash="0" * 64, read_clip=read_clip)


def test_code_recipes_are_the_defaults() -> None:
    i3d, r3d = tiny("i3d-inception").config()["tune"], tiny("r3d-50").config()["tune"]
    for cfg in (i3d, r3d):
        assert (cfg["steps"], cfg["clip_batch"], cfg["accumulation"], cfg["lr"],
                cfg["momentum"], cfg["weight_decay"], cfg["lr_milestones"]) == \
            (2500, 40, 4, 0.1, 0.9, 1e-7, [300, 1000])
        assert cfg["tuning_users"] == "fold"
    assert (i3d["loss"], i3d["background_class"], i3d["accumulate"]) == ("bce", False, "mean")
    assert (r3d["loss"], r3d["background_class"], r3d["accumulate"]) == ("ce", True, "sum")


def test_frame_targets_and_majority_follow_the_code() -> None:
    from gesturebench_papercode.tuning import StepRecipe, frame_targets, majority

    labels = [UNLABELED, UNLABELED, UNLABELED, 2, 2, 0]
    with_bg = frame_targets(labels, StepRecipe(background_class=True))
    assert with_bg.tolist() == [0, 0, 0, 3, 3, 1] and majority(with_bg) == 0  # background wins
    without = frame_targets(labels, StepRecipe())
    assert without.tolist() == [-1, -1, -1, 2, 2, 0] and majority(without) == 2
    assert majority(np.array([1, 3, 3, 1])) == 1  # ties: the smallest, as bincount().argmax()
    assert majority(np.array([-1, -1])) == -1


def test_bce_is_the_codes_loss_over_labelled_frames() -> None:
    import torch.nn.functional as F

    from gesturebench_papercode.tuning import StepRecipe, recipe_loss

    g = torch.Generator().manual_seed(0)
    logits = torch.randn(2, 3, 2, generator=g)  # (N, C, T') at half the clip length
    targets = torch.tensor([[0, 0, 1, 1], [2, 2, 2, 0]])
    loss = recipe_loss(lambda x: logits, torch.empty(0), targets, 3, StepRecipe())
    up = F.interpolate(logits, 4, mode="linear")
    onehot = F.one_hot(targets, 3).permute(0, 2, 1).float()
    expected = 0.5 * F.binary_cross_entropy_with_logits(up, onehot) + \
        0.5 * F.binary_cross_entropy_with_logits(up.max(2).values, onehot.max(2).values)
    torch.testing.assert_close(loss, expected)
    # a frame left out (unlabeled, no background class) changes neither term's targets
    left_out = torch.tensor([[0, 0, 1, -1], [2, 2, 2, 0]])
    partial = recipe_loss(lambda x: logits, torch.empty(0), left_out, 3, StepRecipe())
    keep = torch.tensor([[1, 1, 1, 0], [1, 1, 1, 1]], dtype=torch.bool)
    loc = F.binary_cross_entropy_with_logits(up.permute(0, 2, 1)[keep],
                                             onehot.permute(0, 2, 1)[keep])
    onehot_kept = onehot * keep[:, None, :]
    cls = F.binary_cross_entropy_with_logits(
        up.masked_fill(~keep[:, None, :], float("-inf")).max(2).values,
        onehot_kept.max(2).values)
    torch.testing.assert_close(partial, 0.5 * loc + 0.5 * cls)


def tuned(name: str, workdir: Path, **options: object):
    enc = create_encoder(name, weights="random", preset="tiny", clip_batch=2, accumulation=2,
                         lr=0.01, lr_milestones=[2], checkpoint_every=2, **options)
    stats = enc.tune(tuning_data(), workdir)
    return enc, stats


@pytest.mark.parametrize("name, classes", [("i3d-inception", 3), ("r3d-50", 4)])
def test_tuning_runs_the_recipe_resumes_and_saves(name: str, classes: int,
                                                  tmp_path: Path) -> None:
    from gesturebench_pytorchvideo.encoder import state_sha256

    before = tiny(name).weights_sha256()
    enc, stats = tuned(name, tmp_path / "a", steps=3)
    assert stats["steps"] == 3 and len(stats["losses"]) == 3 and np.isfinite(stats["losses"]).all()
    assert stats["num_classes"] == classes  # r3d-50: the gestures plus background
    assert stats["clips"] == (6 if name == "i3d-inception" else 7)  # all-unlabeled clip: bg
    assert enc.weights_sha256() != before and stats["tuning_users"] == "fold"

    part, _ = tuned(name, tmp_path / "b", steps=2)  # killed after step 2 ...
    more, resumed = tuned(name, tmp_path / "b", steps=3)  # ... and resumed
    assert resumed["resumed_from_step"] == 2 and resumed["steps"] == 3
    assert state_sha256(more.net) == state_sha256(enc.net)  # as if it never stopped

    path = tmp_path / "tuned.pt"
    enc.save_tuned(path)
    fresh = tiny(name, tuning="none")
    loaded = create_encoder(name, weights="random", preset="tiny")
    loaded.load_tuned(path)
    assert loaded.weights_sha256() == file_sha256(path)
    x = torch.randn(2, 3, 64, 64)
    with torch.inference_mode():
        torch.testing.assert_close(loaded.encode(x), enc.encode(x))
        assert not torch.allclose(loaded.encode(x), fresh.encode(x))
    as_weights = create_encoder(name, weights=str(path), preset="tiny")  # a tuned file loads
    with torch.inference_mode():
        torch.testing.assert_close(as_weights.encode(x), enc.encode(x))


def test_accumulated_loss_is_divided_for_i3d_and_summed_for_the_resnet(tmp_path: Path) -> None:
    def delta(accumulate: str) -> torch.Tensor:
        enc = create_encoder("r3d-50", weights="random", preset="tiny", steps=1, clip_batch=2,
                             accumulation=3, lr=0.01, momentum=0.0, weight_decay=0.0,
                             accumulate=accumulate, tune_precision="fp32")
        start = enc.net.conv1.weight.detach().clone()
        enc.tune(tuning_data(), tmp_path / accumulate)
        return enc.net.conv1.weight.detach() - start

    torch.testing.assert_close(delta("sum"), 3 * delta("mean"), rtol=1e-4, atol=1e-7)


def test_tuning_needs_a_labelled_clip(tmp_path: Path) -> None:
    data = tuning_data(0)  # only the all-unlabeled clip
    with pytest.raises(GestureBenchError, match="no tuning clip"):
        tiny("i3d-inception", steps=1).tune(data, tmp_path)
    with pytest.raises(GestureBenchError, match="tuning=supervised"):
        tiny("r3d-50", tuning="none").tune(data, tmp_path)


# ---- suites ----------------------------------------------------------------------------------


def test_both_run_end_to_end_in_a_suite(tmp_path: Path) -> None:
    recipe = {"weights": "random", "preset": "tiny", "steps": 2, "clip_batch": 4,
              "accumulation": 1, "lr": 0.01}
    suite = {
        "name": "papercode-tiny",
        "dataset": {"name": "synthetic", "root": "auto", "users": 3, "trials": 1,
                    "min_seconds": 5, "max_seconds": 6, "width": 64, "height": 48,
                    "tasks": ["Suturing"]},
        "folds": ["B"], "seeds": [0],
        "head": {"name": "mstcn++", "epochs": 1, "num_f_maps": 8, "num_layers_pg": 3,
                 "num_layers_r": 2, "num_r": 1},
        "extract": {"stride": 3},
        "experiments": [{"name": "baselines", "protocol": "within-task", "encoders": [
            {"name": "i3d-inception", **recipe, "label": "I3D"},
            {"name": "r3d-50", **recipe, "label": "3DResNet"}]}],
    }
    path = tmp_path / "suite.yaml"
    path.write_text(yaml.safe_dump(suite))
    out = tmp_path / "run"
    assert main(["run", str(path), "--out", str(out), "--no-progress"]) == 0
    docs = [json.loads(p.read_text()) for p in sorted((out / "results").rglob("result.json"))]
    assert sorted(d["cell"]["encoder"] for d in docs) == ["i3d-inception", "r3d-50"]
    for doc in docs:
        assert doc["status"] == "ok", doc.get("error")
        assert doc["tuning"]["stats"]["steps"] == 2
        assert "B" not in doc["tuning"]["users"]  # fold B's test user never tuned on


def test_paper_code_suite_has_every_table_of_the_paper_suite() -> None:
    paper = yaml.safe_load((ROOT / "suites" / "paper.yaml").read_text())
    code = yaml.safe_load((ROOT / "suites" / "paper-code.yaml").read_text())
    def readings(e: dict) -> list[dict]:  # the ActionCLIP reading of the weights question
        return [enc for enc in e["encoders"] if not enc.get("label", "").endswith("(OpenAI)")]

    def shape(e: dict) -> tuple:
        options = {**e.get("options", {}), "tuning_users": "paper"} if e.get("options") else {}
        return (e["name"], e["table"], e["protocol"], e.get("grid"), e.get("dataset"),
                len(readings(e)), options)

    for e in code["experiments"][:2]:  # Tables 1 and 2: the OpenAI reading too
        by_label = {enc["label"]: enc for enc in e["encoders"]}
        for label in ("CLIP-ViT", "BP-ViT"):
            openai = by_label[f"{label} (OpenAI)"]
            assert openai["weights"] == "openai"
            assert {**openai, "weights": "actionclip-k400", "label": label} == by_label[label]

    assert [shape(e) for e in code["experiments"]] == [shape(e) for e in paper["experiments"]]
    assert all(e["options"]["tuning_users"] == "paper" for e in code["experiments"]
               if "options" in e)
    encoders = [enc for e in code["experiments"] for enc in e["encoders"]]
    names = {enc["name"] for enc in encoders}
    assert {"r3d-50", "i3d-inception"} <= names and not {"i3d-r50", "resnet3d"} & names
    for enc in encoders:
        if enc["name"].endswith("vit-b16") and not enc["label"].endswith("(OpenAI)"):
            assert enc["weights"] == "actionclip-k400"
        if enc["name"].startswith("bridge-prompt"):
            assert enc["numerics"] == "fp16-weights"
        if enc["name"].startswith(("bridge-prompt", "r3d", "i3d")):
            assert enc["tuning_users"] == "paper"


def test_paper_code_dry_run_needs_no_data_and_names_the_weights_files(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture) -> None:
    monkeypatch.delenv("JIGSAWS_ROOT", raising=False)
    monkeypatch.delenv("RARP45_ROOT", raising=False)
    suite = str(ROOT / "suites" / "paper-code.yaml")
    assert main(["run", suite, "--dry-run", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    weights = tmp_path / "weights"
    assert [(f["path"], f["present"]) for f in info["weights_files"]] == [
        (str(weights / "actionclip" / "vit-b-16-32f.pt"), False),
        (str(weights / "i3d" / "rgb_imagenet.pt"), False),
        (str(weights / "open_clip" / "RN50-openai.safetensors"), False),  # the (OpenAI) rows
        (str(weights / "open_clip" / "ViT-B-16-openai.safetensors"), False)]
    assert "ActionCLIP" in info["weights_files"][0]["note"]
    cells = [c["cell"] for c in info["cells"]]
    for table in ("table1-jigsaws-encoders/I3D/", "table1-jigsaws-encoders/3DResNet/",
                  "table1-jigsaws-encoders/BP-ViT/", "table2-rarp45-encoders/I3D/",
                  "table3-gesture-subsets/BP-ViT/", "table3-all-gestures/BP-ViT/",
                  "table3-cross-task/BP-ViT/", "table3-no-gestures/CLIP-ViT/",
                  "table4-rarp45-zero-shot/BP-ViT/", "table4-rarp45-reference/BP-ViT/",
                  "table4-rarp45-no-gestures/CLIP-ViT/"):
        assert any(c.startswith(table) for c in cells), table

    target = weights / "i3d" / "rgb_imagenet.pt"
    target.parent.mkdir(parents=True)
    target.write_bytes(b"x")
    monkeypatch.setenv("COLUMNS", "400")
    assert main(["run", suite, "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "weights files a real run reads: 4" in out
    assert f"missing {weights / 'actionclip' / 'vit-b-16-32f.pt'}" in out
    assert f"present {target}" in out
