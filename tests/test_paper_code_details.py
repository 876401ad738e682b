"""The paper's code, down to the details: each test pins a value read off that code's behaviour
(mx-ethan-rao/Robotic_Gesture_Tools and the Bridge-Prompt code it builds on)."""

from __future__ import annotations

import random

import numpy as np
import pytest
import torch

from gesturebench.data.video import native_crop, resize_crop
from gesturebench.interfaces import UNLABELED, Clip, Gesture, TuningData, Vocabulary
from gesturebench_bridge_prompt import augment as aug
from gesturebench_bridge_prompt.loss import same_label
from gesturebench_bridge_prompt.prompts import PromptBuilder, assign_roles, label_sequence
from gesturebench_clip.text import INTEGRATED_TEMPLATES
from gesturebench_jigsaws.gestures import jigsaws_vocabulary


class Picks(random.Random):
    """An RNG whose ``randrange`` returns a given sequence (to pin template choices)."""

    def __init__(self, picks: list[int]) -> None:
        super().__init__(0)
        self.picks = list(picks)

    def randrange(self, n: int, *args, **kwargs) -> int:  # type: ignore[override]
        return self.picks.pop(0) % n


VOCAB = Vocabulary((Gesture("G1", "reaching for needle with right hand", "Gesture 1"),
                    Gesture("G2", "positioning needle", "Gesture 2")),
                   lead_in="Waiting and preparing for the surgery", tail="Finishing the surgery")


# ---- texts ---------------------------------------------------------------------------------


def test_integrated_step_template_has_no_full_stop_and_its_tokens_are_the_codes():
    # text_long_temp[6] of the code's text_prompt.py is f"the step is {{}}" (no full stop)
    assert INTEGRATED_TEMPLATES[6] == "the step is {}"
    builder = PromptBuilder(VOCAB, VOCAB, max_act=2)
    p = builder.build((1,), Picks([0, 6]))  # semantic template 0, integrated template 6
    assert p.integrated == "Firstly, the step is positioning needle"
    open_clip = pytest.importorskip("open_clip")
    tokens = open_clip.get_tokenizer("ViT-B-16")([p.integrated])[0]
    # clip.tokenize of the code's sentence: no "." (269) before the end-of-text token
    assert tokens[:11].tolist() == [49406, 6853, 597, 267, 518, 3348, 533, 30657, 19886, 49407, 0]


def test_g14_is_jigsaws_text_unless_the_paper_is_asked_for():
    full = {g.id: g.description for g in jigsaws_vocabulary().gestures}
    assert full["G14"] == "reaching for suture with right hand"  # MS-TCN2/mapping.txt, line 13
    paper = {g.id: g.description for g in jigsaws_vocabulary(g14_text="paper").gestures}
    assert paper["G14"] == paper["G1"] == "reaching for needle with right hand"


# ---- loss positives ------------------------------------------------------------------------


def _slots(labels: list[int]) -> tuple:
    return assign_roles(label_sequence(labels))


def test_lead_in_gap_and_tail_are_one_label_for_the_loss_as_in_the_code():
    u = UNLABELED
    a = _slots([u, 0, u, 1, u])  # lead-in, G1, gap, G2, tail
    b = _slots([u, 0, u])  # lead-in, G1, tail
    c = _slots([u, 0, u, 1])  # lead-in, G1, gap, G2
    by_label = PromptBuilder(VOCAB, VOCAB, max_act=5)
    keys = [by_label.build(s, random.Random(0)).keys for s in (a, b, c)]
    # the code: list_id rows [0,1,0,2,0], [0,1,0,-1,-1], [0,1,0,2,-1] (SIL = 0, empty = -1);
    # gen_label(list_id[:, 2]) is all ones: the gap of a and c and the tail of b are positives
    assert same_label([k[2] for k in keys]).tolist() == [[1, 1, 1], [1, 1, 1], [1, 1, 1]]
    # slot 4: a's tail (0) against the empty slots (-1) of b and c
    assert same_label([k[4] for k in keys]).tolist() == [[1, 0, 0], [0, 1, 1], [0, 1, 1]]
    # gen_label_4list compares the whole rows: all three differ
    assert same_label([tuple(k) for k in keys]).tolist() == np.eye(3).tolist()

    by_text = PromptBuilder(VOCAB, VOCAB, max_act=5, positives="text")
    text_keys = [by_text.build(s, random.Random(0)).keys for s in (a, b, c)]
    # by text the gap ("SIL") and the tail ("Finishing the surgery") are different things
    assert same_label([k[2] for k in text_keys]).tolist() == [[1, 0, 1], [0, 1, 0], [1, 0, 1]]


def test_g1_and_g14_sharing_a_text_are_positives_only_by_text():
    vocab = jigsaws_vocabulary(["G1", "G14"], g14_text="paper")
    by_label = PromptBuilder(vocab, vocab, max_act=1)
    by_text = PromptBuilder(vocab, vocab, max_act=1, positives="text")
    g1, g14 = (0,), (1,)
    assert same_label([by_label.build(s, random.Random(0)).keys[0]
                       for s in (g1, g14)]).tolist() == [[1, 0], [0, 1]]
    assert same_label([by_text.build(s, random.Random(0)).keys[0]
                       for s in (g1, g14)]).tolist() == [[1, 1], [1, 1]]


# ---- augmentation --------------------------------------------------------------------------


def test_colour_jitter_is_switched_on_per_clip_with_new_factors_every_frame():
    cfg = aug.AugmentConfig(size=16)  # the defaults: the code's GroupRandomColorJitter
    assert (cfg.jitter_per, cfg.jitter_factors, cfg.jitter_p) == ("clip", "frame", 0.8)
    on = []
    for seed in range(400):
        schedule = aug.jitter_schedule(8, cfg, torch.Generator().manual_seed(seed))
        assert schedule.all() or not schedule.any()  # one random() < 0.8 per clip
        on.append(bool(schedule.all()))
    assert 0.74 < np.mean(on) < 0.86
    per_frame = aug.AugmentConfig(size=16, jitter_per="frame")
    partial = [aug.jitter_schedule(8, per_frame, torch.Generator().manual_seed(s))
               for s in range(50)]
    assert any(0 < int(s.sum()) < 8 for s in partial)

    # a clip of 8 identical frames, jitter certain: each frame gets its own ColorJitter draw
    frames = torch.full((8, 16, 16, 3), 128, dtype=torch.uint8)
    frames[..., 0] = 200
    cfg = aug.AugmentConfig(size=16, scales=(1.0,), hflip=False, jitter_p=1.0, grayscale_p=0.0)
    out = aug.augment_clip(frames, cfg, torch.Generator().manual_seed(0))
    assert len({tuple(out[t, :, 0, 0].tolist()) for t in range(8)}) == 8
    shared = aug.AugmentConfig(size=16, scales=(1.0,), hflip=False, jitter_p=1.0,
                               grayscale_p=0.0, jitter_factors="clip")
    out = aug.augment_clip(frames, shared, torch.Generator().manual_seed(0))
    assert len({tuple(out[t, :, 0, 0].tolist()) for t in range(8)}) == 1


def test_multi_scale_crop_sizes_follow_the_code_on_a_full_frame():
    # GroupMultiScaleCrop on 640x480 for input 224: int(480 * s) for 1, .875, .75, .66
    cfg = aug.AugmentConfig(size=224)
    sizes = set()
    for seed in range(300):
        top, left, ch, cw = aug._crop_box(480, 640, cfg, torch.Generator().manual_seed(seed))
        sizes |= {ch, cw}
        assert top + ch <= 480 and left + cw <= 640
    assert sizes == {480, 420, 360, 316}
    # on the 256 square the 0.875 crop (224) is the input size; 0.66 gives 168, snapped no more
    sizes = {aug._crop_box(256, 256, cfg, torch.Generator().manual_seed(s))[2] for s in range(300)}
    assert sizes == {256, 224, 192, 168}
    near = aug.AugmentConfig(size=170)  # int(256 * .66) = 168 is within 3 px: taken as 170
    assert 170 in {aug._crop_box(256, 256, near, torch.Generator().manual_seed(s))[2]
                   for s in range(300)}


# ---- the I3D input -------------------------------------------------------------------------


def coded_frame(h: int, w: int) -> np.ndarray:
    """Each pixel says where it is: R = x mod 256, G = y, B = x // 256."""
    y, x = np.mgrid[0:h, 0:w]
    return np.stack([x % 256, y % 256, x // 256], axis=-1).astype(np.uint8)


def test_i3d_native_crop_sees_the_centre_224_of_a_640x480_frame():
    frame = coded_frame(480, 640)
    out = native_crop(frame, 224)
    # the code's videotransforms.CenterCrop(224): rows 128..351, columns 208..431, unresampled
    assert out.shape == (224, 224, 3)
    assert np.array_equal(out, frame[128:352, 208:432])
    x = out[..., 0].astype(int) + 256 * out[..., 2].astype(int)
    assert (x.min(), x.max()) == (208, 431)
    # resize (``crop: resize``) shows the whole 480 px height: about twice the field of view
    wide = resize_crop(frame, 226)
    xs = wide[..., 0].astype(int) + 256 * wide[..., 2].astype(int)
    assert xs.min() < 85 and xs.max() > 555


def test_native_crop_scales_up_only_a_frame_under_226():
    small = coded_frame(150, 200)  # shorter side 150 < 226: scaled by 226/150 first
    out = native_crop(small, 224)
    assert out.shape == (224, 224, 3)
    big = coded_frame(226, 300)  # 226 is enough: cropped as it is
    assert np.array_equal(native_crop(big, 224), big[1:225, 38:262])


def test_i3d_encoder_defaults_to_the_native_crop_in_extraction_and_tuning(tmp_path):
    import gesturebench
    from gesturebench_papercode.tuning import StepRecipe, batch_inputs
    from gesturebench_pytorchvideo.tuning import TuneInput

    enc = gesturebench.create_encoder("i3d-inception", weights="random", preset="tiny")
    assert enc.spec.frame_crop == "native" and enc.recipe().crop == "native"
    assert "frame_crop" in enc.spec.to_json()
    old = gesturebench.create_encoder("i3d-inception", weights="random", preset="tiny",
                                      crop="resize")
    assert old.spec.frame_crop == "resize" and "frame_crop" not in old.spec.to_json()

    frame = coded_frame(120, 160)
    asked: list = []

    def read_clip(clip: Clip, size: int | None) -> np.ndarray:
        asked.append(size)
        return np.stack([frame] * len(clip.frames))

    clip = Clip("v", tuple(range(4)), (0, 0, 1, 1), 1)
    data = TuningData("d", "t", VOCAB, VOCAB, [clip], "description", ("v",), "0" * 64,
                      read_clip)
    spec = TuneInput(frames_per_clip=4, input_size=64, mean=(0.0,) * 3, std=(1.0,) * 3)
    x, _ = batch_inputs([clip], data, spec, StepRecipe(crop="native"),
                        np.random.default_rng(0))
    assert asked == [None]  # whole frames, at their own resolution
    pixels = (x[0, :, 0] * 255).round().to(torch.int64).permute(1, 2, 0).numpy()
    xs = pixels[..., 0] + 256 * pixels[..., 2]
    # a 64 px window of the 160 px frame, unresampled (perhaps mirrored by the flip)
    assert sorted(set(np.abs(np.diff(xs[0])).tolist())) == [1]
    assert xs.max() - xs.min() == 63 and (pixels[..., 1].max() - pixels[..., 1].min()) == 63


# ---- metrics -------------------------------------------------------------------------------


def test_segment_end_last_frame_is_ms_tcn2s_end_index():
    from gesturebench.metrics import f1_counts_from_segments, score, segments

    target = np.array([1, 1, 1, 2, 2, 3])
    # MS-TCN2 get_labels_start_end_time: labels [1, 2, 3], starts [0, 3, 5], ends [3, 5, 5]
    assert segments(target, segment_end="last-frame") == [(0, 3, 1), (3, 5, 2), (5, 5, 3)]
    assert segments(target)[-1] == (5, 6, 3)
    # its f_score on a perfect prediction: the final 1-frame segment has IoU 0/0 (NaN), so
    # tp 2, fp 1, fn 1 and F1 = 4 / 6
    code = segments(target, segment_end="last-frame")
    assert f1_counts_from_segments(code, code, 0.1) == (2, 1, 1)
    got = score([target], [target], segment_end="last-frame")
    assert got["f1@10"] == pytest.approx(200 / 3) and got["edit"] == 100.0
    assert score([target], [target])["f1@10"] == 100.0


def test_empty_cases_score_0_as_the_codes_nan_to_num_when_asked():
    from gesturebench.metrics import score

    background = np.zeros(4, dtype=np.int64)
    default = score([background], [background], ignore={0})
    code = score([background], [background], ignore={0}, empty=0)
    assert default == {"acc": 100.0, "edit": 100.0, "f1@10": 100.0, "f1@25": 100.0,
                       "f1@50": 100.0}
    assert code == {"acc": 0.0, "edit": 0.0, "f1@10": 0.0, "f1@25": 0.0, "f1@50": 0.0}


def test_class_count_dataset_is_the_codes_15_jigsaws_classes():
    from gesturebench.stages.work import StageWorker
    from gesturebench.suite import ScoringConfig
    from gesturebench_jigsaws.catalogue import jigsaws_catalogue

    catalogue = jigsaws_catalogue()
    vocab, task = StageWorker._n_classes(catalogue, "Suturing")
    assert (len(vocab), task) == (10, 10)  # the task's gestures (the default)
    # MS-TCN2/mapping.txt: 15 classes on every task, G7 included though no task uses it
    _, dataset = StageWorker._n_classes(catalogue, "Suturing", "dataset")
    assert dataset == 15
    assert ScoringConfig().changed() == {}
    assert ScoringConfig(classes="dataset", segment_end="last-frame", empty=0).changed() == {
        "classes": "dataset", "segment_end": "last-frame", "empty": 0}


def test_scoring_settings_reach_the_fit_and_score_stages_and_only_then_their_keys(tmp_path):
    from gesturebench.stages.plan import build_plan
    from gesturebench.suite import load_suite

    text = """\
name: t
dataset: {name: jigsaws, tasks: [Suturing]}
folds: [B]
experiments:
  - name: a
    protocol: within-task
    encoders: [{name: clip-rn50, weights: random}]
"""
    plain = tmp_path / "plain.yaml"
    plain.write_text(text)
    code = tmp_path / "code.yaml"
    code.write_text(text + "    scoring: {classes: dataset, segment_end: last-frame, empty: 0}\n")

    def stages(path):
        plan = build_plan(load_suite(path), allow_catalogue=True, build_encoders=False)
        return {s.kind: s for s in plan.stages.values()}

    a, b = stages(plain), stages(code)
    assert "scoring" not in a["score"].inputs and "classes" not in a["fit"].inputs
    assert b["score"].inputs["scoring"] == {"classes": "dataset", "segment_end": "last-frame",
                                            "empty": 0}
    assert b["fit"].inputs["classes"] == "dataset" and b["score"].spec.scoring.changed()
    assert a["extract"].id == b["extract"].id and a["fit"].id != b["fit"].id


def test_bridge_prompt_crop_area_frame_reads_whole_frames():
    from gesturebench_bridge_prompt.options import BridgePromptOptions
    from gesturebench_bridge_prompt.samples import make_samples
    from gesturebench_bridge_prompt.train import SampleLoader

    frame = coded_frame(48, 64)
    asked: list = []

    def read_clip(clip: Clip, size: int | None) -> np.ndarray:
        asked.append(size)
        if size is None:
            return np.stack([frame] * len(clip.frames))
        return np.stack([resize_crop(frame, size)] * len(clip.frames))

    clip = Clip("v", tuple(range(4)), (0, 0, 1, 1), 1)
    data = TuningData("d", "t", VOCAB, VOCAB, [clip], "description", ("v",), "0" * 64,
                      read_clip)
    samples = make_samples([clip], VOCAB, VOCAB, frames=4, max_act=3).samples
    for area, want in (("frame", (4, 48, 64, 3)), ("square", (4, 37, 37, 3))):
        opts = BridgePromptOptions(crop_area=area).resolve(embed_dim=8, text_width=8,
                                                           input_size=32)
        loader = SampleLoader(data, samples, opts, 32, (0.0,) * 3, (1.0,) * 3, seed=0)
        raw = loader.read(0)
        assert tuple(raw.shape) == want
        assert tuple(loader.augment(raw[None], [0], 0).shape) == (1, 4, 3, 32, 32)
    assert asked == [None, 37]
