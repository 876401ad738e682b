"""Open-vocabulary recognition (issue 17): text-matching heads, their decoders, the protocol
that hides unseen gestures' labels from every trained part, encoders' label texts, the suite
and its tables.

The end-to-end checks run on colour videos whose image-to-text geometry is known
(``tests/openvocab_kit.py``): text matching must name gestures no trained part saw labelled,
and must fall to chance when the geometry is scrambled.
"""

from __future__ import annotations

import contextlib
import io
import itertools
import json
from pathlib import Path

import numpy as np
import pytest

from gesturebench import create_dataset, create_head, create_protocol
from gesturebench.cache import Cache
from gesturebench.cli import main
from gesturebench.data.clips import make_tuning_data
from gesturebench.errors import DataError, GestureBenchError, GestureBenchWarning
from gesturebench.interfaces import UNLABELED, Gesture, LabelTexts
from gesturebench.results import load_results
from gesturebench.runner import plan_suite, run_plan
from gesturebench_openvocab.decode import (
    duration_prior,
    log_posteriors,
    moving_average,
    segment_lengths,
    viterbi,
)
from gesturebench_openvocab.heads import stacked_gamma
from tests.fakes import FakeDataset
from tests.openvocab_kit import COLOURS, kit_host, write_colour_jigsaws

ROOT = Path(__file__).resolve().parents[1]
SEEN = ("G1", "G2", "G3", "G4")
UNSEEN = tuple(g for g in COLOURS if g not in SEEN)


# ---- decoding -------------------------------------------------------------------------------


def _path_score(scores: np.ndarray, states: list[tuple[int, int]], n: int, stay: float) -> float:
    """The HMM's log score of one state path, written out transition by transition."""
    c_count = scores.shape[1]
    total = scores[0, states[0][0]] - np.log(c_count * n)
    for (c0, k0), (c1, k1) in itertools.pairwise(states):
        if (c1, k1) == (c0, k0):
            total += np.log(stay)
        elif c1 == c0 and k1 == k0 + 1:
            total += np.log1p(-stay)
        elif k0 == n - 1 and k1 == 0 and c1 != c0:
            total += np.log1p(-stay) - np.log(c_count - 1)
        else:
            return -np.inf
    return total + sum(scores[t, c] for t, (c, _) in enumerate(states) if t > 0)


@pytest.mark.parametrize("classes,n,stay", [(3, 2, 0.6), (2, 1, 0.8), (3, 3, 0.3)])
def test_viterbi_is_the_best_path_of_the_duration_hmm(classes, n, stay):
    rng = np.random.default_rng(classes * 10 + n)
    scores = np.log(rng.dirichlet(np.ones(classes), size=5))
    states = [(c, k) for c in range(classes) for k in range(n)]
    best = max(itertools.product(states, repeat=len(scores)),
               key=lambda path: _path_score(scores, list(path), n, stay))
    assert viterbi(scores, n, stay).tolist() == [c for c, _ in best]


def test_duration_prior_reads_visible_segment_lengths_only():
    y = np.array([UNLABELED] * 3 + [0] * 10 + [2] * 30 + [UNLABELED] * 5 + [1] * 20)
    assert segment_lengths([y]).tolist() == [10, 30, 20]
    prior = duration_prior([y])
    assert prior.segments == 3 and prior.mean == pytest.approx(20.0)
    # a negative-binomial duration with this shape and stay has the segments' mean
    assert prior.states / (1 - prior.stay) == pytest.approx(20.0)
    assert 1 <= prior.states <= 20
    none = duration_prior([np.full(8, UNLABELED)])
    assert none.mean is None and none.stay_for(100, 4) == pytest.approx(0.96)


def test_smooth_and_viterbi_remove_flicker_that_argmax_keeps():
    truth = np.repeat([0, 1, 2], 40)
    rng = np.random.default_rng(0)
    probs = np.full((truth.size, 3), 0.2)
    probs[np.arange(truth.size), truth] = 0.6
    flicker = rng.choice(truth.size, 15, replace=False)
    probs[flicker] = probs[flicker][:, ::-1]  # single wrong frames
    logp = np.log(probs / probs.sum(axis=1, keepdims=True))
    argmax = logp.argmax(axis=1)
    assert (argmax != truth).sum() >= 10
    assert (moving_average(logp, 9).argmax(axis=1) != truth).sum() <= 4
    prior = duration_prior([truth])
    assert (viterbi(logp, prior.states, prior.stay) != truth).sum() <= 4


def test_log_posteriors_are_scaled_cosines():
    f = np.array([[2.0, 0.0], [0.0, 3.0]])
    e = np.array([[1.0, 0.0], [0.0, 1.0]])
    lp = log_posteriors(f, e, 10.0)
    assert np.allclose(np.exp(lp).sum(axis=1), 1)
    assert lp[0, 0] - lp[0, 1] == pytest.approx(10.0)


def _texts(n: int, dim: int, seen: tuple[bool, ...] | None = None) -> LabelTexts:
    emb = np.eye(n, dim, dtype=np.float32)
    return LabelTexts(emb, tuple(f"G{i + 1}" for i in range(n)), seen or (True,) * n)


def _videos(rng: np.random.Generator, n_classes: int, dim: int, count: int = 3):
    feats, labels = [], []
    for _ in range(count):
        y = np.repeat(rng.permutation(n_classes), rng.integers(8, 20, n_classes))
        feats.append((np.eye(n_classes, dim)[y] + 0.3 * rng.normal(size=(y.size, dim)))
                     .astype(np.float32))
        labels.append(y)
    return feats, labels


def test_text_match_reads_no_label_identity():
    """Relabelling the training segments (same lengths, other classes) changes nothing."""
    rng = np.random.default_rng(1)
    feats, labels = _videos(rng, 4, 6)
    outs = []
    for relabel in (np.arange(4), np.array([2, 3, 0, 1])):
        head = create_head("text-match", in_dim=6, num_classes=4)
        head.use_label_texts(_texts(4, 6))
        stats = head.fit(feats, [relabel[y] for y in labels], seed=0)
        assert stats["trained_parameters"] == 0
        outs.append(head.predict(feats))
    for a, b in zip(*outs, strict=True):
        assert np.array_equal(a, b)
    assert np.mean(np.concatenate(outs[0]) == np.concatenate(labels)) > 0.9


def test_text_match_state_round_trips_and_checks_its_texts(tmp_path):
    rng = np.random.default_rng(2)
    feats, labels = _videos(rng, 3, 5)
    head = create_head("text-match", in_dim=5, num_classes=3, decode="smooth")
    head.use_label_texts(_texts(3, 5))
    head.fit(feats, labels)
    head.save(tmp_path / "h")
    fresh = create_head("text-match", in_dim=5, num_classes=3, decode="smooth")
    fresh.use_label_texts(_texts(3, 5))
    fresh.load(tmp_path / "h")
    assert all(np.array_equal(a, b) for a, b in zip(head.predict(feats), fresh.predict(feats),
                                                    strict=True))
    other = create_head("text-match", in_dim=5, num_classes=3, decode="smooth")
    other.use_label_texts(LabelTexts(np.eye(3, 5, k=1, dtype=np.float32), ("a", "b", "c"),
                                     (True,) * 3))
    with pytest.raises(GestureBenchError, match="other label texts"):
        other.load(tmp_path / "h")
    with pytest.raises(GestureBenchError, match="feature: proj"):
        create_head("text-match", in_dim=7, num_classes=3).use_label_texts(_texts(3, 5))


def test_stacking_constant_balances_seen_and_unseen_recall():
    rng = np.random.default_rng(3)
    truth = np.repeat([0, 1, 2, 3], 250)  # 0, 1 seen; 2, 3 unseen
    unseen = truth >= 2
    margins = np.where(unseen, rng.normal(1, 0.5, 1000), rng.normal(-1, 0.5, 1000))
    gamma, found = stacked_gamma(margins, np.where(unseen, truth, 2), np.where(unseen, 0, truth),
                                 truth, seen=[0, 1], unseen=[2, 3])
    assert -0.5 < gamma < 0.5 and found["H"] > 90
    assert found["H"] == pytest.approx(2 * found["S"] * found["U"] / (found["S"] + found["U"]))


def _gzsl(n_classes: int, dim: int, seen: tuple[bool, ...]):
    head = create_head("gzsl", in_dim=dim, num_classes=n_classes,
                       seen_head={"name": "linear", "epochs": 1})
    head.use_label_texts(_texts(n_classes, dim, seen=seen))
    return head


def test_gzsl_refuses_a_label_of_an_unseen_gesture_and_calibrates_on_a_held_out_user():
    rng = np.random.default_rng(4)
    feats, labels = _videos(rng, 5, 6, count=4)
    head = _gzsl(5, 6, (True, True, True, False, False))
    with pytest.raises(Exception, match="unseen gesture"):
        head.fit(feats, labels)
    visible = [np.where(y >= 3, UNLABELED, y) for y in labels]
    kept = [(f[y != UNLABELED], y[y != UNLABELED]) for f, y in zip(feats, visible, strict=True)]
    head.use_video_users(["A", "A", "B", "B"])
    stats = head.fit([f for f, _ in kept], [y for _, y in kept])
    calibration = stats["calibration"]
    assert stats["labels_given"] == [0, 1, 2] and calibration["calibrated"]
    (split,) = calibration["splits"]
    assert split["held_out_user"] in ("A", "B") and len(split["pseudo_unseen"]) == 1
    assert set(split["pseudo_unseen"]) <= {"G1", "G2", "G3"}  # never a real unseen one
    preds = np.concatenate(head.predict(feats))
    assert (preds == 3).any() and (preds == 4).any()  # the unseen gestures, by their texts


def test_gzsl_without_an_unseen_gesture_skips_calibration_and_says_so(recwarn):
    rng = np.random.default_rng(5)
    feats, labels = _videos(rng, 3, 5, count=2)
    head = _gzsl(3, 5, (True, True, True))
    with pytest.warns(GestureBenchWarning, match="no unseen gesture"):
        stats = head.fit(feats, labels)
    assert stats["gamma"] is None and stats["calibration"]["calibrated"] is False
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]
    inner = head.inner.predict(feats)
    assert all(np.array_equal(a, b) for a, b in zip(head.predict(feats), inner, strict=True))


@pytest.mark.parametrize("name", ["text-match", "gzsl"])
def test_text_heads_refuse_empty_label_texts_and_warn_of_shared_ones(name):
    options = {"seen_head": {"name": "linear", "epochs": 1}} if name == "gzsl" else {}
    head = create_head(name, in_dim=4, num_classes=3, **options)
    emb = np.eye(3, 4, dtype=np.float32)
    ids = ("G1", "G2", "G3")
    with pytest.raises(DataError, match=r"empty label text for G2$|empty label text for G2 "):
        head.use_label_texts(LabelTexts(emb, ids, (True,) * 3, texts=("a", " ", "c")))
    with pytest.warns(GestureBenchWarning, match="G1 and G3 share the label text 'cut'"):
        head.use_label_texts(LabelTexts(emb, ids, (True,) * 3, texts=("cut", "b", "Cut ")))
    head.use_label_texts(LabelTexts(emb, ids, (True,) * 3, texts=("a", "b", "c")))


# ---- the protocol ---------------------------------------------------------------------------


def test_open_vocabulary_hides_unseen_labels_from_the_head_and_tunes_as_zero_shot():
    ds = FakeDataset()
    ov, zs = create_protocol("open-vocabulary"), create_protocol("zero-shot")
    options = {"gestures": "G1-G5", "label_text": "description"}
    for tunes in (True, False):
        plans = ov.plan(ds, tasks=["Suturing"], folds=None, tunes=tunes, options=options)
        zero = zs.plan(ds, tasks=["Suturing"], folds=None, tunes=tunes, options=options)
        for p, z in zip(plans, zero, strict=True):
            assert p.tuning == z.tuning  # the same tune stage
            assert p.head_gestures == ("G1", "G2", "G3", "G4", "G5")
            assert p.unseen == ("G6", "G8", "G9", "G10", "G11")  # tuned or not
            assert z.head_gestures is None  # zero-shot's head sees every label
    (kt,) = ov.plan(ds, tasks=["Knot_Tying"], folds=["B"], tunes=True, options=options)
    assert kt.head_gestures == ("G1",) and kt.unseen == ("G11", "G12", "G13", "G14", "G15")
    (none,) = ov.plan(ds, tasks=["Knot_Tying"], folds=["B"], tunes=True,
                      options={"gestures": "none"})
    assert none.tuning is None and none.head_gestures == () and len(none.unseen) == 6
    (everything,) = ov.plan(ds, tasks=["Knot_Tying"], folds=["B"], tunes=True,
                            options={"gestures": "all"})
    assert everything.head_gestures is None and everything.unseen == ()


@pytest.mark.parametrize("texts,message", [
    ({"G3": ""}, "empty label text for G3"),
    ({"G4": "Text of  G2"}, "G2 and G4 share the label text 'text of G2'"),
])
def test_open_vocabulary_refuses_label_texts_that_cannot_be_told_apart(texts, message):
    from gesturebench.interfaces import Vocabulary

    class Texts(FakeDataset):
        def vocabulary(self, task):
            vocab = super().vocabulary(task)
            return Vocabulary(tuple(Gesture(g.id, texts.get(g.id, g.description),
                                            g.index_text) for g in vocab.gestures))

    with pytest.raises(DataError, match=message) as info:
        create_protocol("open-vocabulary").plan(Texts(), tasks=["Suturing"], folds=["B"],
                                                tunes=False, options={"gestures": "G1-G5"})
    assert "\n" not in str(info.value) and "Suturing" in str(info.value)
    if "share" in message:  # the suite may allow it, knowingly
        create_protocol("open-vocabulary").plan(
            Texts(), tasks=["Suturing"], folds=["B"], tunes=False,
            options={"gestures": "G1-G5", "shared_texts": "allow"})


# ---- encoders' label texts ------------------------------------------------------------------


def test_clip_label_texts_are_a_normalised_template_ensemble():
    import open_clip
    import torch

    from gesturebench import create_encoder
    from gesturebench_clip.text import TEMPLATES

    enc = create_encoder("clip-vit-b16", weights="random", preset="tiny", feature="proj")
    gestures = [Gesture("G1", "reaching for needle", "Gesture 1"),
                Gesture("G2", "positioning needle", "Gesture 2")]
    emb = enc.embed_texts(gestures)
    assert emb.shape == (2, enc.spec.feature_dim) and emb.dtype == np.float32
    assert np.allclose(np.linalg.norm(emb, axis=1), 1, atol=1e-5)
    tokens = open_clip.get_tokenizer("ViT-B-16")([t.format("positioning needle")
                                                  for t in TEMPLATES])
    with torch.inference_mode():
        rows = torch.nn.functional.normalize(enc.model.encode_text(tokens), dim=-1).mean(0)
    assert np.allclose(emb[1], (rows / rows.norm()).numpy(), atol=1e-5)
    index = enc.embed_texts(gestures, label_text="index")
    assert not np.allclose(index, emb)
    with pytest.raises(GestureBenchError, match="feature: proj"):
        create_encoder("clip-vit-b16", weights="random", preset="tiny").embed_texts(gestures)


def test_clip_reads_the_templates_bridge_prompt_tunes_with():
    from gesturebench_bridge_prompt.prompts import (
        INTEGRATED_TEMPLATES,
        ORDINAL_ADVERBS,
        SEMANTIC_TEMPLATES,
    )
    from gesturebench_clip.text import TEMPLATES

    assert list(TEMPLATES) == [f"{ORDINAL_ADVERBS[0]}, {t}" for t in
                               dict.fromkeys(SEMANTIC_TEMPLATES + INTEGRATED_TEMPLATES)]


def test_bridge_prompt_keeps_its_tuned_text_tower(tmp_path):
    import torch

    from gesturebench import create_encoder

    def tiny():
        return create_encoder("bridge-prompt-vit-b16", weights="random", preset="tiny",
                              feature="proj")

    enc = tiny()
    gestures = [Gesture("G1", "reaching for needle", "Gesture 1")]
    before, sha = enc.embed_texts(gestures), enc.weights_sha256()
    with torch.no_grad():  # what tuning does to the text tower
        enc.model.token_embedding.weight.add_(0.5)
    enc._tuned_sha = "tuned"
    enc.save_tuned(tmp_path / "tuned.pt")
    fresh = tiny()
    fresh.load_tuned(tmp_path / "tuned.pt")
    assert np.allclose(fresh.embed_texts(gestures), enc.embed_texts(gestures), atol=1e-6)
    assert not np.allclose(fresh.embed_texts(gestures), before)
    assert fresh.weights_sha256() != sha  # the key follows both towers
    # a file of the image tower alone (the old format) loads, but cannot embed texts
    payload = torch.load(tmp_path / "tuned.pt", weights_only=True)
    old = {k: v for k, v in payload.items() if k != "text"}
    old["format"] = "gesturebench-bridge-prompt-image-tower/1"
    torch.save(old, tmp_path / "old.pt")
    legacy = tiny()
    legacy.load_tuned(tmp_path / "old.pt")
    with pytest.raises(GestureBenchError, match="text tower"):
        legacy.embed_texts(gestures)


# ---- end to end on colour videos (known geometry) -------------------------------------------


@pytest.fixture(scope="module")
def colour(tmp_path_factory):
    root = tmp_path_factory.mktemp("colour")
    data = write_colour_jigsaws(root / "JIGSAWS")
    gen = kit_host()
    next(gen)
    yield root, data
    with contextlib.suppress(StopIteration):
        next(gen)


def _suite(root: Path, data: Path, name: str, experiments: str) -> Path:
    path = root / f"{name}.yaml"
    path.write_text(f"""\
name: {name}
dataset: {{name: jigsaws, root: "{data}", tasks: [Suturing]}}
folds: [B, C]
head: {{name: text-match}}
extract: {{stride: 1}}
experiments:
{experiments}""")
    return path


def _run(root: Path, suite: Path) -> tuple[Path, object]:
    _, plan = plan_suite(suite, device="cpu")
    run_dir = root / f"run-{suite.stem}"
    assert run_plan(plan, run_dir=run_dir, cache=Cache(root / "cache"), device="cpu",
                    progress=False) == 0
    return run_dir, plan


def _unseen_scores(run_dir: Path) -> tuple[list[float], list[float]]:
    f1, acc = [], []
    for doc in load_results(run_dir):
        assert doc["gestures"]["unseen"] == list(UNSEEN)
        f1 += [doc["metrics"]["per_gesture_f1@10"][g] or 0.0 for g in UNSEEN]
        acc.append(doc["metrics"]["pooled"]["acc"])
    return f1, acc


CHANCE = 100 / len(COLOURS)


@pytest.fixture(scope="module")
def aligned(colour):
    root, data = colour
    suite = _suite(root, data, "aligned", """\
  - name: ov
    protocol: open-vocabulary
    encoders: [{name: colour-text}]
    grid: {gestures: [G1-G4]}
""")
    return _run(root, suite)


def test_text_match_recognises_gestures_no_trained_part_saw_labelled(aligned):
    run_dir, plan = aligned
    f1, acc = _unseen_scores(run_dir)
    assert min(f1) >= 80 > 3 * CHANCE and min(acc) >= 80
    for stage in plan.stages.values():  # the head saw labels of the seen gestures only
        if stage.kind == "fit":
            assert stage.inputs["head_gestures"] == list(SEEN)


#: how far the control's mean may be from the computed chance level, in points: only ties
#: between equal scores (which a decoder breaks by class order) can move it at all
CONTROL_TOLERANCE = 0.5


def test_text_match_falls_to_the_computed_chance_when_the_texts_are_shuffled(colour):
    """The control: the texts shuffled among the gestures, once per shift of one drawn
    permutation (C shuffles, C label texts; the kit's ``geometry: shuffled``). Each frame is
    right under exactly one of them, so their mean is the chance level 100 / C: accuracy and
    U must land within CONTROL_TOLERANCE of it, while each shuffle alone may not."""
    root, data = colour
    shuffles = len(COLOURS)
    encoders = ", ".join(f"{{name: colour-text, geometry: shuffled, seed: 3, shift: {k}, "
                         f"label: shift{k}}}" for k in range(shuffles))
    suite = _suite(root, data, "shuffled", f"""\
  - name: ov
    protocol: open-vocabulary
    encoders: [{encoders}]
    grid: {{gestures: [G1-G4]}}
""")
    run_dir, _ = _run(root, suite)
    docs = load_results(run_dir)
    assert len(docs) == 2 * shuffles  # folds B and C
    chance = 100 / len(COLOURS)  # every gesture of the task has a text
    for metric in (lambda d: d["metrics"]["pooled"]["acc"],
                   lambda d: d["metrics"]["seen_unseen"]["U"]):
        by_fold: dict[str, list[float]] = {}
        for d in docs:
            by_fold.setdefault(d["cell"]["fold"], []).append(metric(d))
        for values in by_fold.values():
            assert abs(np.mean(values) - chance) <= CONTROL_TOLERANCE, values
            assert max(values) > chance + 10  # one shuffle alone is far from chance


def test_no_label_of_an_unseen_gesture_reaches_a_trained_part(colour):
    """Through the stage inputs: the tuning data, and what every head's fit is given."""
    root, data = colour
    bp = ("{name: bridge-prompt-vit-b16, weights: random, preset: tiny, feature: proj, "
          "epochs: 1, batch_size: 2, overflow: split, warmup_epochs: 0}")
    inner = "{name: mstcn++, epochs: 1, num_f_maps: 8, num_layers_pg: 3, num_layers_r: 2, num_r: 1}"
    suite = _suite(root, data, "leak", f"""\
  - name: text
    protocol: open-vocabulary
    encoders: [{bp}, {{name: colour-text}}]
    grid: {{gestures: [G1-G4]}}
  - name: gzsl
    protocol: open-vocabulary
    head: {{name: gzsl, seen_head: {inner}}}
    encoders: [{{name: colour-text}}]
    grid: {{gestures: [G1-G4]}}
  - name: spy
    protocol: open-vocabulary
    head: {{name: spy}}
    encoders: [{bp}]
    grid: {{gestures: [G1-G4]}}
""")
    run_dir, plan = _run(root, suite)
    ds = create_dataset("jigsaws", root=str(data), tasks=["Suturing"])
    vocab = ds.vocabulary("Suturing")
    seen_values = {vocab.index(g) for g in SEEN}
    cache = Cache(root / "cache")
    kinds = {s.kind for s in plan.stages.values()}
    assert {"tune", "fit"} <= kinds
    for stage in plan.stages.values():
        if stage.kind == "tune":
            tp = stage.spec.plan
            tuning = make_tuning_data(ds, tp, size=16, seed=0)
            assert set(tuning.vocabulary.ids) <= set(SEEN)
            given = {v for clip in tuning.clips for v in clip.labels}
            assert given and given <= seen_values | {UNLABELED}
        elif stage.kind == "fit":
            meta = cache.meta("heads", stage.id)
            assert meta["head_gestures"] == list(SEEN)
            assert set(meta["labels_given"]) <= seen_values
            stats = meta["stats"]
            received = stats.get("labels_received", stats.get("labels_given"))
            assert received is not None and set(received) <= seen_values
    heads = {s.spec.head.name for s in plan.stages.values() if s.kind == "fit"}
    assert heads == {"text-match", "gzsl", "spy"}
    # the test fold is still scored on every gesture, the unseen ones included
    for doc in load_results(run_dir):
        assert set(UNSEEN) <= set(doc["metrics"]["per_gesture_frame_f1"])


def test_a_text_head_needs_an_encoder_that_embeds_texts(colour, tmp_path):
    root, data = colour
    suite = _suite(tmp_path, data, "notext", """\
  - name: ov
    protocol: open-vocabulary
    encoders: [{name: colour}]
    grid: {gestures: [G1-G4]}
""")
    _, plan = plan_suite(suite, dry_run=True)
    errors = {s.error for s in plan.stages.values() if s.kind == "fit"}
    assert len(errors) == 1 and "capability 'text'" in errors.pop()


def test_the_report_puts_the_papers_rows_beside_the_run(aligned):
    from gesturebench.report import build_tables
    from gesturebench.report import load_report_results as load_report

    run_dir, _ = aligned
    tables = {t.id: t for t in build_tables(load_report(run_dir))}
    per_gesture = tables["openvocab-jigsaws-frame"]
    assert [c.gesture for c in per_gesture.columns] == ["G6", "G8", "G11"]  # Table 5's
    quoted = [r for r in per_gesture.rows if r.role == "quoted"]
    assert "paper: 5 gestures (quoted)" in {r.label for r in quoted}
    five = next(r for r in quoted if r.label == "paper: 5 gestures (quoted)")
    assert five.cells["Suturing/frame/G6"].mean == pytest.approx(79.07)
    ours = [r for r in per_gesture.rows if r.computed]
    assert ours and ours[0].label == "colour-text, 4 gestures: text-match (viterbi)"
    assert ours[0].cells["Suturing/frame/G8"].mean > 80
    assert "openvocab-jigsaws" in tables and "openvocab-jigsaws-f1at10" in tables
    summary = tables["openvocab-jigsaws"]
    assert [c.metric for c in summary.columns[:3]] == ["S", "U", "H"]
    (row,) = [r for r in summary.rows if r.computed]
    s, u, h = (row.cells[f"Suturing/{m}"].mean for m in ("S", "U", "H"))
    assert u > 80 and h == pytest.approx(2 * s * u / (s + u), rel=0.2)  # folds averaged


def test_results_carry_per_class_recall_and_seen_unseen_harmonic(aligned):
    run_dir, _ = aligned
    for doc in load_results(run_dir):
        recall, found = doc["metrics"]["per_gesture_recall"], doc["metrics"]["seen_unseen"]
        assert set(recall) == set(COLOURS)
        s = np.mean([recall[g] for g in SEEN if recall[g] is not None])
        u = np.mean([recall[g] for g in UNSEEN if recall[g] is not None])
        assert found["S"] == pytest.approx(s) and found["U"] == pytest.approx(u)
        assert found["H"] == pytest.approx(2 * s * u / (s + u))


# ---- suites ---------------------------------------------------------------------------------


def test_open_vocabulary_suite_plans_every_cell_without_data(monkeypatch):
    monkeypatch.delenv("JIGSAWS_ROOT", raising=False)
    monkeypatch.delenv("RARP45_ROOT", raising=False)
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["run", str(ROOT / "suites" / "open-vocabulary.yaml"), "--dry-run",
                     "--json"]) == 0
    info = json.loads(buf.getvalue())
    assert info["data_available"] is False
    errors = [v["error"] for v in info["key_inputs"].values() if "error" in v]
    assert errors == []
    cells = [c["cell"] for c in info["cells"]]
    for task in ("Knot_Tying", "Suturing", "RARP"):
        assert any(f"/{task}/" in c for c in cells), task
    for subset in ("gestures=G1-G5", "gestures=G1-G10"):
        assert any(subset in c for c in cells)
    experiments = {c.split("/")[0] for c in cells}
    assert len(experiments) >= 6
    stages = {v["kind"] for v in info["key_inputs"].values()}
    assert stages == {"tune", "extract", "fit", "score"}
    labels = " ".join(v["label"] for v in info["key_inputs"].values())
    assert "fit text-match" in labels and "fit gzsl" in labels and "fit mstcn++" in labels
    # the paper's head and the open-vocabulary heads share one tuning; the fits differ, and
    # the restriction to the seen gestures is part of the open-vocabulary fit's key
    stages = {c["cell"].split("/")[0]: c["stages"] for c in info["cells"]
              if "/BP-ViT/gestures=G1-G5/" in c["cell"] and "/Suturing/B/" in c["cell"]}
    gzsl, supervised = stages["jigsaws-gzsl"], stages["jigsaws-supervised"]
    assert gzsl["tune"] == supervised["tune"] is not None
    assert gzsl["fit"] != supervised["fit"]
    fit_inputs = info["key_inputs"][gzsl["fit"]]["inputs"]
    assert fit_inputs["head_gestures"] == ["G1", "G2", "G3", "G4", "G5"]
    assert "head_gestures" not in info["key_inputs"][supervised["fit"]]["inputs"]


def test_demo_has_an_open_vocabulary_experiment():
    from gesturebench.suite import load_suite

    suite = load_suite(ROOT / "suites" / "demo.yaml")
    assert any(e.protocol == "open-vocabulary" for e in suite.config.experiments)


def test_unlabeled_class_policy_gets_a_text_for_its_extra_class(colour, tmp_path):
    root, data = colour
    suite = tmp_path / "classes.yaml"
    suite.write_text(f"""\
name: classes
dataset: {{name: jigsaws, root: "{data}", tasks: [Suturing], unlabeled: class}}
folds: [B]
head: {{name: text-match, decode: argmax}}
experiments:
  - name: ov
    protocol: open-vocabulary
    encoders: [{{name: colour-text}}]
    grid: {{gestures: [G1-G4]}}
""")
    _, plan = plan_suite(suite, device="cpu")
    cache = Cache(root / "cache")
    assert run_plan(plan, run_dir=tmp_path / "run", cache=cache, device="cpu",
                    progress=False) == 0
    (extract,) = [s for s in plan.stages.values() if s.kind == "extract"]
    texts = extract.spec.texts
    assert [g[0] for g in texts.gestures] == [*COLOURS, "unlabeled"]
    assert cache.get_array("texts", texts.key).shape == (len(COLOURS) + 1, 16)


def test_head_options_are_checked_at_their_line(tmp_path, capsys):
    suite = tmp_path / "typo.yaml"
    suite.write_text("""\
name: typo
dataset: {name: synthetic, root: auto}
head: {name: gzsl, seen_head: {name: mstcn++, epoch: 3}}
experiments:
  - name: ov
    protocol: open-vocabulary
    head: {name: text-match, decode: viterby}
    encoders: [{name: clip-vit-b16, weights: random, preset: tiny, feature: proj}]
    grid: {gestures: [G1-G5]}
""")
    assert main(["validate", str(suite)]) == 2
    err = capsys.readouterr().err
    assert f"{suite}:3:" in err and "'epochs'" in err
    assert f"{suite}:7:" in err and "viterbi" in err


def test_the_plugin_registers_lazily():
    from gesturebench.testing import check_plugin_is_lazy

    assert check_plugin_is_lazy("gesturebench_openvocab") == {
        "heads": ["text-match", "gzsl"], "protocols": ["open-vocabulary"],
        "tables": ["open-vocabulary"]}


def _saved_state(path: Path) -> dict[str, bytes]:
    """A saved head's content, member by member (the zip's timestamps aside)."""
    with np.load(path, allow_pickle=False) as arrays:
        return {k: arrays[k].tobytes() for k in arrays.files}


@pytest.mark.slow
def test_the_unseen_frames_of_training_videos_change_no_open_vocabulary_head(colour, tmp_path):
    """Moving, deleting or relabelling the unseen gestures' frames of the training users
    leaves every open-vocabulary head's saved state as it was, bit for bit: no fit reads
    where (or whether) an unseen gesture happened."""
    from tests.openvocab_kit import write_colour_variant

    inner = ("{name: mstcn++, epochs: 2, num_f_maps: 8, num_layers_pg: 3, num_layers_r: 2, "
             "num_r: 1}")
    states: dict[str, dict[str, dict[str, bytes]]] = {}
    for variant in ("same", "moved", "deleted", "relabelled"):
        data = write_colour_variant(tmp_path / variant / "JIGSAWS", UNSEEN, variant)
        suite = tmp_path / f"{variant}.yaml"
        suite.write_text(f"""\
name: unseen-{variant}
dataset: {{name: jigsaws, root: "{data}", tasks: [Suturing]}}
folds: [B]
extract: {{stride: 1}}
experiments:
  - name: text
    protocol: open-vocabulary
    head: {{name: text-match}}
    encoders: [{{name: colour-text}}]
    grid: {{gestures: [G1-G4]}}
  - name: gzsl
    protocol: open-vocabulary
    head: {{name: gzsl, seen_head: {inner}}}
    encoders: [{{name: colour-text}}]
    grid: {{gestures: [G1-G4]}}
""")
        _, plan = plan_suite(suite, device="cpu")
        cache = Cache(tmp_path / "cache")
        assert run_plan(plan, run_dir=tmp_path / f"run-{variant}", cache=cache, device="cpu",
                        progress=False) == 0
        states[variant] = {
            s.spec.head.name: _saved_state(cache.get("heads", s.id) / "head.pt")
            for s in plan.stages.values() if s.kind == "fit"}
    assert set(states["same"]) == {"text-match", "gzsl"}
    meta = json.loads(states["same"]["gzsl"]["meta"].decode())
    assert meta["gamma"] is not None  # calibrated, so the test can see a change of γ
    for variant in ("moved", "deleted", "relabelled"):
        for head, state in states["same"].items():
            assert states[variant][head] == state, (variant, head)


def test_hidden_gestures_never_join_the_unlabeled_class():
    """Under ``unlabeled: class`` a hidden gesture's frames are dropped, not sent to the
    unlabeled class (which would tell the head where they are)."""
    from gesturebench.stages.work import visible_labels

    y = np.array([UNLABELED, 0, 0, 2, 2, 1, UNLABELED])
    assert visible_labels(y, {0, 1}, "class", 3).tolist() == [3, 0, 0, UNLABELED, UNLABELED,
                                                              1, 3]
    assert visible_labels(y, {0, 1}, "drop", 3).tolist() == [UNLABELED, 0, 0, UNLABELED,
                                                             UNLABELED, 1, UNLABELED]
    assert visible_labels(y, None, "class", 3).tolist() == [3, 0, 0, 2, 2, 1, 3]


def test_fully_zero_shot_text_matching_fits_on_no_frame(colour, tmp_path):
    """``gestures: none``: no head sees a label, so text-match is fitted on nothing (no
    frame reaches the fit) and still names every gesture by its text."""
    root, data = colour
    suite = _suite(tmp_path, data, "none", """\
  - name: ov
    protocol: open-vocabulary
    encoders: [{name: colour-text}]
    grid: {gestures: [none]}
""")
    run_dir, plan = _run(tmp_path, suite)
    cache = Cache(tmp_path / "cache")
    for stage in plan.stages.values():
        if stage.kind == "fit":
            meta = cache.meta("heads", stage.id)
            assert meta["train"] == [] and meta["stats"]["prior"]["segments"] == 0
    assert min(d["metrics"]["pooled"]["acc"] for d in load_results(run_dir)) > 60
