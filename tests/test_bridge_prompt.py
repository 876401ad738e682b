"""Bridge-Prompt prompt tuning: prompts, fusion, loss, augmentation, training, the encoder.

Everything runs on tiny random CLIP towers (``preset="tiny"``, 64 px) and synthetic clips.
"""

from __future__ import annotations

import functools
import math
import random

import numpy as np
import pytest
import torch
import torch.nn.functional as F

import gesturebench
from gesturebench.errors import DataError, GestureBenchError
from gesturebench.interfaces import UNLABELED, Clip, Gesture, TuningData, Vocabulary
from gesturebench.testing import check_encoder_contract, check_plugin_is_lazy
from gesturebench_bridge_prompt import augment as aug
from gesturebench_bridge_prompt.encoder import BridgePromptEncoder
from gesturebench_bridge_prompt.fusion import BridgePromptFusion
from gesturebench_bridge_prompt.loss import bridge_prompt_loss, contrastive_kl, same_label
from gesturebench_bridge_prompt.options import BridgePromptOptions
from gesturebench_bridge_prompt.prompts import (
    GAP,
    LEAD_IN,
    TAIL,
    PromptBuilder,
    assign_roles,
    count_prompt,
    label_sequence,
    ordinal_prompts,
)
from gesturebench_bridge_prompt.samples import make_samples
from gesturebench_bridge_prompt.text import dedupe, encode_text
from gesturebench_bridge_prompt.train import BridgePromptTrainer, WarmupCosine, step_text

DESCRIPTIONS = ["reaching for needle with right hand", "positioning needle",
                "pushing needle through tissue", "transferring needle from left to right",
                "moving to center with needle in grip"]
VOCAB = Vocabulary(tuple(Gesture(f"G{i + 1}", d, f"Gesture {i + 1}")
                         for i, d in enumerate(DESCRIPTIONS)),
                   lead_in="Waiting and preparing for the surgery", tail="Finishing the surgery")
#: Options that keep tiny tunes fast and every random path exercised.
FAST = dict(weights="random", preset="tiny", frames=6, batch_size=4, warmup_epochs=0,
            workers=0)


class FixedChoices(random.Random):
    """An RNG whose ``randrange`` returns a given sequence (to pin template choices)."""

    def __init__(self, picks: list[int]) -> None:
        super().__init__(0)
        self.picks = list(picks)

    def randrange(self, n: int, *args, **kwargs) -> int:  # type: ignore[override]
        return self.picks.pop(0) % n


# ---- synthetic tuning data ---------------------------------------------------------------


def video_labels(seed: int, n: int = 60, n_labels: int = 5) -> np.ndarray:
    """Lead-in, gesture segments of 6-14 frames, tail."""
    rng = np.random.default_rng(seed)
    labels = np.full(n, UNLABELED)
    pos = int(rng.integers(3, 8))
    end = n - int(rng.integers(3, 8))
    while pos < end:
        length = int(rng.integers(6, 15))
        labels[pos:min(pos + length, end)] = int(rng.integers(0, n_labels))
        pos += length
    return labels


def frame_pixels(video: str, frame: int, label: int, size: int) -> np.ndarray:
    """A frame whose colour says its label (learnable) plus a little per-frame noise."""
    rng = np.random.default_rng([len(video), frame])
    base = np.array([40 + 40 * (label % 5), 200 - 30 * (label % 5), 120], dtype=np.float64)
    img = base + rng.normal(0, 12, (size, size, 3))
    return np.clip(img, 0, 255).astype(np.uint8)


def make_data(n_videos: int = 2, *, frames: int = 6, stride: int = 4, exclude: tuple[str, ...] = (),
              label_text: str = "description", log: list | None = None) -> tuple[TuningData, dict]:
    """TuningData the way the sampler makes it: excluded gestures' frames removed from the
    sequence, windows over what is left. ``log`` collects every (video, frame) decoded."""
    truth = {f"vid{v}": video_labels(v) for v in range(n_videos)}
    excluded = {VOCAB.index(g) for g in exclude}
    clips = []
    for vid, labels in truth.items():
        kept = [i for i in range(len(labels)) if labels[i] not in excluded]
        for start in range(0, len(kept) - frames * stride + 1, frames * stride):
            idx = [kept[start + k * stride] for k in range(frames)]
            clips.append(Clip(vid, tuple(idx), tuple(int(labels[i]) for i in idx), stride))

    def read_clip(clip: Clip, size: int) -> np.ndarray:
        if log is not None:
            log.extend((clip.video_id, f) for f in clip.frames)
        return np.stack([frame_pixels(clip.video_id, f, int(truth[clip.video_id][f]), size)
                         for f in clip.frames])

    vocab = VOCAB.subset([g for g in VOCAB.ids if g not in exclude])
    data = TuningData("synthetic", "Suturing", vocab, VOCAB, clips, label_text,
                      tuple(truth), "0" * 64, read_clip, seed=0)
    return data, truth


def tiny_encoder(arch: str = "vit", **options) -> BridgePromptEncoder:
    name = "bridge-prompt-vit-b16" if arch == "vit" else "bridge-prompt-rn50"
    return gesturebench.create_encoder(name, **{**FAST, **options})


# ---- prompts -------------------------------------------------------------------------------


def test_label_sequence_and_roles():
    labels = [UNLABELED, UNLABELED, 0, 0, 2, UNLABELED, 3, 3, UNLABELED]
    runs = label_sequence(labels)
    assert runs == (UNLABELED, 0, 2, UNLABELED, 3, UNLABELED)
    assert assign_roles(runs) == (LEAD_IN, 0, 2, GAP, 3, TAIL)
    assert assign_roles((UNLABELED,)) == (LEAD_IN,)  # a clip that is all lead-in


def test_fixed_prompt_strings_description():
    builder = PromptBuilder(VOCAB, VOCAB, label_text="description", max_act=6)
    slots = assign_roles(label_sequence([UNLABELED, 0, 0, 2, 2, UNLABELED]))
    # semantic templates 1, 11, 0, 12 then integrated long templates 5, 0, 8, 2
    p = builder.build(slots, FixedChoices([1, 11, 0, 12, 5, 0, 8, 2]))
    assert p.count == "This clip contains four actions,"
    assert p.semantic == (
        "Firstly, the person is performing the action of Waiting and preparing for the surgery.",
        "Secondly, the step is reaching for needle with right hand",
        "Thirdly, the person is pushing needle through tissue.",
        "Fourthly, the action is Finishing the surgery.",
        "The fifth action does not exist.",
        "The sixth action does not exist.",
    )
    assert p.integrated == (
        "Firstly, Waiting and preparing for the surgery is being done. "
        "Secondly, the person is reaching for needle with right hand. "
        "Thirdly, the action step is pushing needle through tissue. "
        "Fourthly, he or she is Finishing the surgery.")
    assert p.keys == (UNLABELED, 0, 2, UNLABELED, None, None)  # label ids, as the code's
    by_text = PromptBuilder(VOCAB, VOCAB, max_act=6, positives="text")
    assert by_text.build(slots, random.Random(0)).keys == (
        "Waiting and preparing for the surgery", DESCRIPTIONS[0], DESCRIPTIONS[2],
        "Finishing the surgery", None, None)
    assert p.n_actions == 4


def test_fixed_prompt_strings_index_and_options():
    slots = assign_roles(label_sequence([UNLABELED, 2, 2, UNLABELED, 4]))
    index = PromptBuilder(VOCAB, VOCAB, label_text="index", max_act=4)
    p = index.build(slots, FixedChoices([0] * 8))
    assert p.semantic == ("Firstly, the person is Gesture 0.", "Secondly, the person is Gesture 3.",
                          "Thirdly, the person is Gesture 0.", "Fourthly, the person is Gesture 5.")
    assert p.integrated.startswith("Firstly, the person is Gesture 0. Secondly, the person is "
                                   "Gesture 3.")
    bare = PromptBuilder(VOCAB, VOCAB, label_text="index", max_act=4, index_phrase="bare")
    assert bare.build(slots, FixedChoices([0] * 8)).semantic[1] == "Secondly, the person is 3."
    code = PromptBuilder(VOCAB, VOCAB, max_act=4, sil_text="bridge-prompt")
    sem = code.build(slots, FixedChoices([0] * 8)).semantic
    assert sem[0] == "Firstly, the person is waiting and preparing."
    assert sem[2] == "Thirdly, the person is SIL."  # a gap in the middle
    tail = code.build(assign_roles((1, UNLABELED)), FixedChoices([0] * 4)).semantic[1]
    assert tail == "Secondly, the person is finishing and waiting."
    shared = Vocabulary(VOCAB.gestures, lead_in="other", tail="other")  # RARP-45 style
    assert PromptBuilder(shared, shared).slot_text(GAP) == "other"


def test_count_and_ordinal_prompts():
    assert [count_prompt(n) for n in range(4)] == [
        "This clip contains no actions.", "This clip contains only one action,",
        "This clip contains two actions,", "This clip contains three actions,"]
    assert ordinal_prompts(6) == [f"this is the {w} action." for w in
                                  ("first", "second", "third", "fourth", "fifth", "sixth")]


def test_templates_are_seeded_and_drawn_per_slot():
    builder = PromptBuilder(VOCAB, VOCAB)
    slots = (0, 1, 2, 3, 4, 0)
    a = builder.build(slots, random.Random(7))
    assert a == builder.build(slots, random.Random(7))
    draws = {builder.build(slots, random.Random(s)).semantic for s in range(5)}
    assert len(draws) == 5
    assert len({s.split(", ", 1)[1].split(DESCRIPTIONS[0])[0] for d in draws for s in d[:1]}) > 1


def test_overflow_is_split_or_dropped_never_an_index_error():
    labels = (UNLABELED, 0, 1, 2, 3, 4, 0, 1, UNLABELED)  # 9 actions > max_act
    clip = Clip("v", tuple(range(9)), labels, 1)
    dropped = make_samples([clip], VOCAB, VOCAB, frames=9, max_act=6, overflow="drop")
    assert dropped.samples == [] and dropped.dropped == 1
    split = make_samples([clip], VOCAB, VOCAB, frames=9, max_act=6, overflow="split")
    assert split.split == 1 and [s.slots for s in split.samples] == [
        (LEAD_IN, 0, 1, 2, 3, 4), (0, 1, TAIL)]  # roles come from the whole clip
    assert all(len(s.index) == 9 for s in split.samples)
    with pytest.raises(GestureBenchError, match="max_act"):
        PromptBuilder(VOCAB, VOCAB).build(tuple(range(5)) * 2, random.Random(0))


def test_excluded_gesture_cannot_be_named():
    subset = VOCAB.subset(["G1", "G2"])
    with pytest.raises(DataError, match="G3"):
        PromptBuilder(subset, VOCAB).slot_text(2)
    with pytest.raises(DataError, match="G3"):
        make_samples([Clip("v", (0, 1), (0, 2), 1)], subset, VOCAB, frames=2, max_act=6)


# ---- fusion, loss, text --------------------------------------------------------------------


def test_fusion_shapes_and_pooling():
    torch.manual_seed(0)
    fusion = BridgePromptFusion(16, 5, layers=2, heads=2, ffn=32).eval()
    frames, ordinals = torch.randn(3, 5, 16), torch.randn(4, 16)
    out = fusion(frames, ordinals)
    assert out.z_k.shape == (3, 4, 16) and out.z_c.shape == (3, 16)
    assert out.z_count.shape == (3, 16)
    torch.testing.assert_close(out.z_c, out.z_k.mean(dim=1))
    assert not torch.allclose(out.z_k[:, 0], out.z_k[:, 1])  # the ordinal token matters
    alone = fusion(frames[:1], ordinals[1:2])  # one run = one ordinal, same result
    torch.testing.assert_close(alone.z_k[:, 0], out.z_k[:1, 1], rtol=1e-5, atol=1e-5)
    assert isinstance(fusion.encoder.layers[0], torch.nn.TransformerEncoderLayer)
    assert not fusion.encoder.layers[0].norm_first and fusion.encoder.norm is not None


def _direct_kl(a, b, g, scale):
    """KL(softmax(10 G) || softmax(logits)) per row, summed and divided by B; both ways."""
    a = a / np.linalg.norm(a, axis=1, keepdims=True)
    b = b / np.linalg.norm(b, axis=1, keepdims=True)
    logits = scale * a @ b.T

    def one(lg, gg):
        t = np.exp(10 * gg) / np.exp(10 * gg).sum(1, keepdims=True)
        p = np.exp(lg) / np.exp(lg).sum(1, keepdims=True)
        return (t * np.log(t / p)).sum() / len(lg)

    return (one(logits, g) + one(logits.T, g.T)) / 2


def test_loss_matches_direct_computation_and_prefers_identity():
    a = np.array([[1.0, 0.1, 0.0], [0.0, 1.0, 0.2], [0.1, 0.0, 1.0]])
    g = np.eye(3)
    scale = torch.tensor(math.log(20.0))
    identity = contrastive_kl(torch.tensor(a), torch.tensor(a), torch.tensor(g), scale)
    shuffled = contrastive_kl(torch.tensor(a), torch.tensor(a[[1, 2, 0]]), torch.tensor(g), scale)
    assert float(identity) < float(shuffled)
    assert float(identity) == pytest.approx(_direct_kl(a, a, g, 20.0), rel=1e-3)
    assert float(shuffled) == pytest.approx(_direct_kl(a, a[[1, 2, 0]], g, 20.0), rel=1e-5)
    # A 0/1 target with 2 positives: same value as the formula with that G.
    g2 = np.array([[1, 1, 0], [1, 1, 0], [0, 0, 1.0]])
    assert float(contrastive_kl(torch.tensor(a), torch.tensor(a), torch.tensor(g2), scale)) == \
        pytest.approx(_direct_kl(a, a, g2, 20.0), rel=1e-5)


def test_same_label_rules_and_total():
    assert same_label([("x", None), ("x", None), ("y", None)]).tolist() == [
        [1, 1, 0], [1, 1, 0], [0, 0, 1]]
    assert same_label([None, "a", None]).tolist() == [[1, 0, 1], [0, 1, 0], [1, 0, 1]]
    torch.manual_seed(0)
    b, k, d = 3, 2, 4
    z_k, sem = torch.randn(b, k, d), torch.randn(b, k, d)
    z_c, z_cnt, t_int, t_cnt = (torch.randn(b, d) for _ in range(4))
    keys = [("a", None), ("a", "b"), ("c", None)]
    counts = [1, 2, 1]
    scale = torch.tensor(2.0)
    terms = bridge_prompt_loss(z_k, z_c, z_cnt, sem, t_int, t_cnt, keys, counts, scale)
    expect_int = contrastive_kl(z_c, t_int, torch.eye(3), scale)
    expect_k0 = contrastive_kl(z_k[:, 0], sem[:, 0], same_label(["a", "a", "c"]), scale)
    expect_k1 = contrastive_kl(z_k[:, 1], sem[:, 1], same_label([None, "b", None]), scale)
    expect_cnt = contrastive_kl(z_cnt, t_cnt, same_label([1, 2, 1]), scale)
    torch.testing.assert_close(terms.total, expect_int + expect_k0 + expect_k1 + expect_cnt)


def test_text_dedupe_and_trimmed_encoding_match_the_reference():
    enc = tiny_encoder()
    import open_clip

    tok = open_clip.get_tokenizer("ViT-B-16")
    strings, inverse = dedupe(["b", "a", "b", "c", "a"])
    assert strings == ["b", "a", "c"] and inverse == [0, 1, 0, 2, 1]
    prompts = ["this is the first action.", "Firstly, the person is positioning needle.",
               " ".join(["Secondly, the person is pushing needle through tissue."] * 4)]
    tokens = tok(prompts)
    with torch.no_grad():
        full = enc.model.encode_text(tokens)
        trimmed = encode_text(enc.model, tokens, bucket=8)
    torch.testing.assert_close(trimmed, full, rtol=1e-4, atol=1e-5)
    text = step_text(["o1", "o2"], [
        PromptBuilder(VOCAB, VOCAB, max_act=2).build((0,), random.Random(0)),
        PromptBuilder(VOCAB, VOCAB, max_act=2).build((0, 1), random.Random(1))])
    assert [text.strings[i] for i in text.ordinal_rows] == ["o1", "o2"]
    assert text.strings[text.semantic_rows[0][1]] == "The second action does not exist."
    assert len(set(text.strings)) == len(text.strings)


# ---- augmentation --------------------------------------------------------------------------


def test_vectorised_colour_jitter_matches_torchvision():
    from torchvision.transforms.v2 import functional as TF

    x = torch.rand(5, 3, 12, 12)
    x[0, :, :3] = 0.5  # grey pixels
    hue = torch.tensor([-0.1, 0.05, 0.0, 0.1, -0.03])
    ref = torch.stack([TF.adjust_hue(x[i], float(hue[i])) for i in range(5)])
    torch.testing.assert_close(aug._hue(x, hue), ref, rtol=0, atol=1e-5)
    f = torch.tensor([0.6, 1.4, 1.0, 0.8, 1.2])
    for op, fn in ((0, TF.adjust_brightness), (1, TF.adjust_contrast),
                   (2, TF.adjust_saturation)):
        ref = torch.stack([fn(x[i], float(f[i])) for i in range(5)])
        torch.testing.assert_close(aug._ADJUST[op](x, f.view(-1, 1, 1, 1)), ref)


def test_augment_is_seeded_and_optional():
    frames = torch.randint(0, 256, (4, 20, 20, 3), dtype=torch.uint8)
    cfg = aug.AugmentConfig(size=16)
    one = aug.augment_clip(frames, cfg, torch.Generator().manual_seed(3))
    assert one.shape == (4, 3, 16, 16) and float(one.min()) >= 0 and float(one.max()) <= 1
    torch.testing.assert_close(one, aug.augment_clip(frames, cfg,
                                                     torch.Generator().manual_seed(3)))
    plain = aug.AugmentConfig(size=20, scales=(1.0,), hflip=False, jitter_p=0, grayscale_p=0)
    out = aug.augment_clip(frames, plain, torch.Generator().manual_seed(0))
    torch.testing.assert_close(out, frames.permute(0, 3, 1, 2).float() / 255)
    flipped = aug.AugmentConfig(size=20, scales=(1.0,), hflip_p=1.0, jitter_p=0, grayscale_p=0)
    out = aug.augment_clip(frames, flipped, torch.Generator().manual_seed(0))
    torch.testing.assert_close(out, frames.permute(0, 3, 1, 2).float().flip(-1) / 255)


# ---- schedule, options, encoder ------------------------------------------------------------


def test_warmup_cosine_schedule():
    f = WarmupCosine(steps_per_epoch=10, epochs=50, warmup=5, every=10)
    assert f(0) == 0 and f(9) == 0  # updated every 10 iterations, as the reference
    assert f(10) == pytest.approx(0.2) and f(50) == pytest.approx(1.0)
    assert f(275) == pytest.approx(0.5, abs=0.02) and f(500) == pytest.approx(0.0, abs=1e-12)


def test_options_are_validated_and_in_config():
    with pytest.raises(GestureBenchError, match="unknown bridge-prompt option"):
        tiny_encoder(lerning_rate=1)
    with pytest.raises(GestureBenchError, match="overflow"):
        BridgePromptOptions(overflow="truncate")
    enc = tiny_encoder(tuning_users="paper", hflip=False)
    cfg = enc.config()
    for key in ("epochs", "batch_size", "lr", "fusion_lr", "warmup_epochs", "max_act",
                "overflow", "frames", "hflip", "tuning_users", "seed", "fusion_layers"):
        assert key in cfg
    assert cfg["tuning_users"] == "paper" and cfg["hflip"] is False
    assert "label_text" not in cfg  # it comes with the tuning data
    assert enc.spec.tuning == "bridge-prompt"


@pytest.mark.parametrize("name", ["bridge-prompt-vit-b16", "bridge-prompt-rn50"])
def test_encoder_contract_and_base_weights(name):
    factory = functools.partial(gesturebench.create_encoder, name, weights="random",
                                preset="tiny")
    enc = check_encoder_contract(factory)
    clip_name = name.replace("bridge-prompt", "clip")
    base = gesturebench.create_encoder(clip_name, weights="random", preset="tiny")
    x = torch.randn(2, 3, enc.spec.input_size, enc.spec.input_size)
    with torch.inference_mode():
        torch.testing.assert_close(enc.encode(x), base.encode(x))  # untuned = base CLIP
    assert enc.spec.feature_dim == base.spec.feature_dim


def test_plugin_registration_is_lazy():
    check_plugin_is_lazy("gesturebench_bridge_prompt")


# ---- training ------------------------------------------------------------------------------


def _trainer(enc: BridgePromptEncoder, data: TuningData) -> BridgePromptTrainer:
    import open_clip

    size, mean, std = enc.spec.input_size, enc.spec.mean, enc.spec.std
    return BridgePromptTrainer(enc.model, open_clip.get_tokenizer(enc.arch), data, enc.options,
                               input_size=size, mean=mean, std=std)


def test_gradients_reach_both_towers_and_fusion():
    data, _ = make_data()
    enc = tiny_encoder(lr=1e-4)
    trainer = _trainer(enc, data)
    ids = list(range(trainer.batch_size))
    raw = torch.stack([trainer.loader.read(i) for i in ids])
    trainer.train_step(raw, ids, epoch=0)

    def reached(module):
        return any(p.grad is not None and float(p.grad.abs().sum()) > 0
                   for p in module.parameters())

    clip = trainer.model.clip
    assert reached(clip.visual)
    assert reached(clip.transformer) and clip.token_embedding.weight.grad is not None
    assert reached(trainer.model.fusion)
    assert clip.logit_scale.grad is not None


def test_a_few_steps_lower_the_loss():
    data, _ = make_data(n_videos=2)
    enc = tiny_encoder(lr=2e-4, fusion_lr=1e-3, fusion_dropout=0.0, jitter_p=0.0,
                       grayscale_p=0.0, hflip=False, scales=(1.0,), amp="off")
    trainer = _trainer(enc, data)
    ids = list(range(trainer.batch_size))
    raw = torch.stack([trainer.loader.read(i) for i in ids])
    with torch.no_grad():
        before = float(trainer.batch_loss(raw, ids, epoch=0)[0].total)
    for _ in range(6):
        trainer.train_step(raw, ids, epoch=0)
    with torch.no_grad():
        after = float(trainer.batch_loss(raw, ids, epoch=0)[0].total)
    assert after < before - 0.05, (before, after)


def test_tune_reports_stats_and_saves_both_towers_not_the_fusion(tmp_path):
    from rich.progress import Progress

    data, _ = make_data()
    enc = tiny_encoder(epochs=2)
    with Progress(disable=True) as progress:
        stats = enc.tune(data, tmp_path / "work", progress=progress)
        assert progress.tasks[0].completed == stats["steps"]
    assert stats["finished"] and stats["epochs_done"] == 2 and len(stats["loss"]) == 2
    assert stats["steps"] == 2 * stats["steps_per_epoch"] > 0
    assert 0 < stats["text_forwards_per_step"] < 6 + 4 * 6 + 4 + 4  # dedupe saved some
    assert stats["dropped_clips"] == 0 and stats["tuning_users"] == "fold"
    assert (tmp_path / "work" / "checkpoint.pt").is_file()
    before = tiny_encoder().weights_sha256()
    assert enc.weights_sha256() != before

    enc.save_tuned(tmp_path / "tuned.pt")
    saved = torch.load(tmp_path / "tuned.pt", weights_only=True)
    assert set(saved) == {"format", "arch", "preset", "visual", "text", "sha256"}
    assert set(saved["visual"]) == set(enc.model.visual.state_dict())
    # the tuned text tower is kept (label texts for text matching); the fusion module is not
    assert set(saved["text"]) == {k for k in enc.model.state_dict() if not k.startswith(
        "visual.")}
    fresh = tiny_encoder()
    fresh.load_tuned(tmp_path / "tuned.pt")
    x = torch.randn(3, 3, 64, 64)
    with torch.inference_mode():
        torch.testing.assert_close(fresh.encode(x), enc.encode(x))
    assert fresh.weights_sha256() == enc.weights_sha256()
    with pytest.raises(GestureBenchError, match="tuned weights are for"):
        tiny_encoder("rn50").load_tuned(tmp_path / "tuned.pt")


def test_excluded_gestures_never_reach_image_tower_or_text(tmp_path, monkeypatch):
    log: list = []
    data, truth = make_data(n_videos=2, exclude=("G3",), log=log)
    assert "G3" not in data.vocabulary.ids and data.clips
    texts: list[str] = []
    real_call = __import__("gesturebench_bridge_prompt.text", fromlist=["PromptTokens"]
                           ).PromptTokens.__call__

    def spy(self, strings):
        texts.extend(strings)
        return real_call(self, strings)

    monkeypatch.setattr("gesturebench_bridge_prompt.text.PromptTokens.__call__", spy)
    enc = tiny_encoder(epochs=1, batch_size=2)
    enc.tune(data, tmp_path / "work")
    assert log and texts
    g3 = VOCAB.index("G3")
    assert sum(int((labels == g3).sum()) for labels in truth.values()) > 10  # G3 is there
    assert all(truth[v][f] != g3 for v, f in log), "a G3 frame was decoded"
    assert not any(DESCRIPTIONS[2] in t for t in texts)
    assert any(DESCRIPTIONS[0] in t or DESCRIPTIONS[1] in t for t in texts)

    # A clip that still holds a G3 frame is refused before anything is decoded.
    log.clear()
    bad = Clip("vid0", (0, 1), (0, g3), 1)
    data.clips = [bad] + data.clips
    with pytest.raises(DataError, match="G3"):
        tiny_encoder(epochs=1).tune(data, tmp_path / "other")
    assert log == []


def test_killed_run_resumes_bit_identical(tmp_path):
    data, _ = make_data()
    opts = dict(epochs=2, lr=1e-4)  # default dropout, augmentation and amp: the real path
    straight = tiny_encoder(**opts)
    full = straight.tune(data, tmp_path / "a")

    first = tiny_encoder(**opts)
    part = first.tune(data, tmp_path / "b", stop_after_epoch=1)
    assert not part["finished"] and part["epochs_done"] == 1
    del first  # "killed": a new object picks the checkpoint up
    second = tiny_encoder(**opts)
    rest = second.tune(data, tmp_path / "b")
    assert rest["resumed_from_epoch"] == 1 and rest["finished"]
    assert rest["loss"] == full["loss"]
    a, b = straight.model.state_dict(), second.model.state_dict()
    assert a.keys() == b.keys()
    assert all(torch.equal(a[k], b[k]) for k in a)

    with pytest.raises(GestureBenchError, match="another tuning run"):
        tiny_encoder(epochs=3).tune(data, tmp_path / "b")


def test_same_label_uses_the_slot_text_not_the_template():
    # Two clips naming the same gestures are positives for the integrated prompt even though
    # their templates differ.
    builder = PromptBuilder(VOCAB, VOCAB, max_act=3)
    a = builder.build((0, 1), random.Random(1))
    b = builder.build((0, 1), random.Random(2))
    assert a.integrated != b.integrated or a.semantic != b.semantic
    assert same_label([a.keys, b.keys]).tolist() == [[1, 1], [1, 1]]


def test_cosine_logits_use_logit_scale():
    a = torch.randn(4, 8)
    g = torch.eye(4)
    low = contrastive_kl(a, a, g, torch.tensor(0.0))
    high = contrastive_kl(a, a, g, torch.tensor(math.log(100.0)))
    assert float(high) < float(low)
    scaled = contrastive_kl(a * 5, a * 3, g, torch.tensor(0.0))  # cosine: norms do not matter
    torch.testing.assert_close(scaled, low)
    assert F.normalize(a, dim=-1).shape == a.shape


DDP_SCRIPT = """
import json, sys, torch
sys.path.insert(0, {tests!r})
from test_bridge_prompt import make_data, tiny_encoder
data, _ = make_data()
enc = tiny_encoder(**{opts!r})
stats = enc.tune(data, {work!r})
if torch.distributed.get_rank() == 0:
    torch.save(enc.model.state_dict(), {out!r})
    print(json.dumps({{"loss": stats["loss"], "world": stats["world_size"]}}))
"""


@pytest.mark.slow
def test_torchrun_ddp_matches_one_process(tmp_path):
    """Two CPU ranks (gloo) under torchrun train the same model as one process: the loss is
    computed on the all-gathered global batch and each sample's randomness is its own."""
    import io
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path

    from gesturebench.cache import read_checkpoint

    opts = dict(epochs=2, lr=1e-4, fusion_dropout=0.0, amp="off")
    script = tmp_path / "ddp.py"
    script.write_text(DDP_SCRIPT.format(tests=str(Path(__file__).parent), opts=opts,
                                        work=str(tmp_path / "ddp"), out=str(tmp_path / "ddp.pt")))
    torchrun = Path(sys.executable).with_name("torchrun")
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    done = subprocess.run([str(torchrun), "--standalone", "--nproc_per_node", "2", str(script)],
                          capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    report = json.loads(done.stdout.strip().splitlines()[-1])
    assert report["world"] == 2
    # only rank 0 writes: the checkpoint and the one before it (kept in case it is damaged)
    assert sorted(p.name for p in (tmp_path / "ddp").iterdir()) == ["checkpoint.pt",
                                                                    "checkpoint.pt.prev"]

    data, _ = make_data()
    single = tiny_encoder(**opts)
    stats = single.tune(data, tmp_path / "one")
    assert report["loss"] == pytest.approx(stats["loss"], rel=1e-4)
    ddp = torch.load(tmp_path / "ddp.pt", weights_only=True)
    # Adam moves a weight by about lr per step whatever its gradient, so where the true
    # gradient is zero (an attention key bias) float noise of either sign moves it +-lr.
    for key, value in single.model.state_dict().items():
        torch.testing.assert_close(ddp[key], value, rtol=1e-3, atol=2 * 2 * 1e-4)
    # Adam's moments scale with the gradient: they prove the gradients (not only the
    # updates) of the global batch agree.
    moments = [torch.load(io.BytesIO(read_checkpoint(tmp_path / d / "checkpoint.pt")),
                          weights_only=True)["optimizer"]["state"] for d in ("ddp", "one")]
    for index, state in moments[1].items():
        for name in ("exp_avg", "exp_avg_sq"):
            ref = state[name]
            torch.testing.assert_close(moments[0][index][name], ref, rtol=1e-2,
                                       atol=1e-3 * float(ref.abs().max()) + 1e-12)


def test_tunes_on_the_real_sampler_without_the_held_out_user(tiny_jigsaws_root, tmp_path):
    """The sampler's TuningData (decoded video, a gesture subset) goes straight in."""
    from gesturebench.data.clips import make_tuning_data
    from gesturebench.interfaces import TuningPlan

    dataset = gesturebench.create_dataset("jigsaws", root=tiny_jigsaws_root, tasks=["Suturing"])
    fold = dataset.folds("Suturing")[0]
    task_vocab = dataset.vocabulary("Suturing")
    keep = task_vocab.ids[:4]
    plan = TuningPlan("Suturing", fold.train, keep, "index", held_out=fold.test)
    enc = tiny_encoder(epochs=1, frames=6)
    data = make_tuning_data(dataset, plan, frames=6, strides=(4,), size=64)
    decoded: list[str] = []
    real = data.read_clip
    data.read_clip = lambda clip, size: decoded.append(clip.video_id) or real(clip, size)
    stats = enc.tune(data, tmp_path / "work")
    assert stats["finished"] and stats["steps"] >= 1
    assert stats["split_hash"] == plan.split_hash
    assert decoded and not set(decoded) & set(fold.test)
