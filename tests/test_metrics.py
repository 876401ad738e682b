"""gesturebench.metrics against hand-worked cases and a slow, obviously-correct reference."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gesturebench.metrics import (
    edit_score,
    f1_counts,
    levenshtein,
    per_class_f1,
    per_class_frame_f1,
    score,
    segments,
)

A, B, BG = 1, 2, 0


def arr(*values: int) -> np.ndarray:
    return np.array(values, dtype=np.int64)


def runs(*pairs: tuple[int, int]) -> np.ndarray:
    """Label array from (label, length) pairs."""
    return np.concatenate([np.full(n, label, dtype=np.int64) for label, n in pairs])


# --------------------------------------------------------------------------------------------
# The slow reference: pure Python loops, written from the definitions.
# --------------------------------------------------------------------------------------------


def ref_segments(labels, ignore=()):
    segs = []
    for i, label in enumerate(labels):
        if i == 0 or labels[i - 1] != label:
            segs.append([i, i + 1, label])
        else:
            segs[-1][1] = i + 1
    return [tuple(s) for s in segs if s[2] not in ignore]


def ref_levenshtein(a, b):
    d = [[0] * (len(b) + 1) for _ in range(len(a) + 1)]
    for i in range(len(a) + 1):
        d[i][0] = i
    for j in range(len(b) + 1):
        d[0][j] = j
    for i in range(1, len(a) + 1):
        for j in range(1, len(b) + 1):
            d[i][j] = min(d[i - 1][j] + 1, d[i][j - 1] + 1,
                          d[i - 1][j - 1] + (a[i - 1] != b[j - 1]))
    return d[len(a)][len(b)]


def ref_edit(p, t, ignore=()):
    ps = [s[2] for s in ref_segments(p, ignore)]
    ts = [s[2] for s in ref_segments(t, ignore)]
    if not ps and not ts:
        return 100.0
    return (1 - ref_levenshtein(ps, ts) / max(len(ps), len(ts))) * 100


def ref_counts(p_segs, t_segs, k):
    hit = [False] * len(t_segs)
    tp = fp = 0
    for ps, pe, pl in p_segs:
        best, best_iou = None, -math.inf
        for g, (ts, te, tl) in enumerate(t_segs):
            inter = min(pe, te) - max(ps, ts)
            union = max(pe, te) - min(ps, ts)
            iou = inter / union if pl == tl else 0.0
            if iou > best_iou:
                best, best_iou = g, iou
        if best is not None and best_iou >= k and not hit[best]:
            tp += 1
            hit[best] = True
        else:
            fp += 1
    return tp, fp, hit.count(False)


def ref_f1(tp, fp, fn):
    if tp + fp + fn == 0:
        return 100.0
    precision = tp / (tp + fp) if tp + fp else 0.0
    recall = tp / (tp + fn) if tp + fn else 0.0
    return 0.0 if precision + recall == 0 else 200 * precision * recall / (precision + recall)


def ref_acc(p, t, ignore=()):
    correct = scored = 0
    for a, b in zip(p, t, strict=True):
        if b in ignore:
            continue
        scored += 1
        correct += a == b
    return correct, scored


def ref_score(preds, targets, pooling, ignore=()):
    keys = {"f1@10": 0.10, "f1@25": 0.25, "f1@50": 0.50}
    accs, edits = [], []
    per = {key: [] for key in keys}
    summed = {key: [0, 0, 0] for key in keys}
    correct = scored = 0
    for p, t in zip(preds, targets, strict=True):
        p, t = list(map(int, p)), list(map(int, t))
        c, n = ref_acc(p, t, ignore)
        correct += c
        scored += n
        accs.append(100.0 * c / n if n else 100.0)
        edits.append(ref_edit(p, t, ignore))
        for key, k in keys.items():
            counts = ref_counts(ref_segments(p, ignore), ref_segments(t, ignore), k)
            per[key].append(ref_f1(*counts))
            summed[key] = [x + y for x, y in zip(summed[key], counts, strict=True)]

    def mean(xs):
        return sum(xs) / len(xs) if xs else 100.0

    if pooling == "per_video":
        out = {"acc": mean(accs), "edit": mean(edits)}
        out.update({key: mean(v) for key, v in per.items()})
        return out
    out = {"acc": 100.0 * correct / scored if scored else 100.0, "edit": mean(edits)}
    out.update({key: ref_f1(*c) for key, c in summed.items()})
    return out


def ref_per_class(preds, targets, k, ignore=()):
    enc = [(ref_segments(list(map(int, p)), ignore), ref_segments(list(map(int, t)), ignore))
           for p, t in zip(preds, targets, strict=True)]
    classes = sorted({s[2] for ps, ts in enc for s in ps + ts})
    out = {}
    for c in classes:
        total = [0, 0, 0]
        for ps, ts in enc:
            counts = ref_counts([s for s in ps if s[2] == c], [s for s in ts if s[2] == c], k)
            total = [x + y for x, y in zip(total, counts, strict=True)]
        out[c] = ref_f1(*total)
    return out


def assert_close(got: dict, want: dict) -> None:
    assert set(got) == set(want)
    for key in want:
        assert not math.isnan(got[key]), key
        assert got[key] == pytest.approx(want[key], abs=1e-9), (key, got, want)


# --------------------------------------------------------------------------------------------
# Hand-worked examples
# --------------------------------------------------------------------------------------------


def test_segments_half_open_with_fixed_end():
    assert segments(arr(1, 1, 2, 2, 2, 3)) == [(0, 2, 1), (2, 5, 2), (5, 6, 3)]
    assert segments(arr()) == []
    assert segments(arr(4)) == [(0, 1, 4)]


def test_ignore_drops_segments_after_run_length_encoding():
    # A·bg·A is two A segments, not one.
    assert segments(arr(A, A, BG, A, A), ignore={BG}) == [(0, 2, A), (3, 5, A)]
    assert segments(arr(A, A, BG, A, A), ignore=BG) == [(0, 2, A), (3, 5, A)]


def test_correct_one_frame_final_segment_is_a_true_positive():
    target = arr(A, A, A, B)
    # With the old end index (len - 1) this segment had IoU 0/0 and counted as FP + FN.
    assert f1_counts(target, target, 0.5) == (2, 0, 0)
    assert score([target], [target]) == {"acc": 100.0, "edit": 100.0, "f1@10": 100.0,
                                         "f1@25": 100.0, "f1@50": 100.0}


def test_three_frame_final_segment_iou_uses_len_as_end():
    # Final GT segment [2, 5), predicted [3, 5): IoU 2/3 (the old convention gave 1/2, which
    # would fail k = 0.6). The first segments also have IoU 2/3.
    target, prediction = arr(A, A, B, B, B), arr(A, A, A, B, B)
    assert f1_counts(prediction, target, 0.6) == (2, 0, 0)
    assert f1_counts(prediction, target, 0.7) == (0, 2, 2)


def test_a_bg_a_with_and_without_ignore():
    target, prediction = arr(A, A, BG, A, A), arr(A, A, A, A, A)
    # ignore: target A[0,2), A[3,5); prediction A[0,5) has IoU 2/5 with both, takes the first.
    got = score([prediction], [target], ignore={BG})
    want = {"acc": 100.0,  # the background frame is not scored
            "edit": 50.0,  # [A] vs [A, A]
            "f1@10": 100 * 2 / 3, "f1@25": 100 * 2 / 3,  # TP 1, FP 0, FN 1
            "f1@50": 0.0}  # TP 0, FP 1, FN 2
    assert_close(got, want)
    # Without ignore the background segment is an ordinary label.
    got = score([prediction], [target])
    want = {"acc": 80.0, "edit": 100 * (1 - 2 / 3),
            "f1@10": 100 * 2 / 4, "f1@25": 100 * 2 / 4, "f1@50": 0.0}
    assert_close(got, want)


def test_greedy_argmax_only_matching_has_no_fallback():
    # GT A[0,10) B[10,11) A[11,15); prediction A[0,3) B[3,4) A[4,15).
    target = runs((A, 10), (B, 1), (A, 4))
    prediction = runs((A, 3), (B, 1), (A, 11))
    # pred A[0,3): IoU .3 with GT A[0,10) -> TP.  pred B: disjoint from GT B -> FP.
    # pred A[4,15): IoU .4 with GT A[0,10) (taken) beats .364 with GT A[11,15) -> FP, no
    # second choice even though .364 >= .1.
    assert f1_counts(prediction, target, 0.10) == (1, 2, 2)


@pytest.mark.parametrize(("n_pred", "n_target", "k"), [(1, 10, 0.10), (1, 4, 0.25),
                                                        (2, 4, 0.50)])
def test_threshold_is_inclusive(n_pred, n_target, k):
    target = runs((A, n_target))
    prediction = runs((A, n_pred), (B, n_target - n_pred))
    assert f1_counts(prediction, target, k) == (1, 1, 0)
    assert f1_counts(prediction, target, k + 1e-9) == (0, 2, 1)


def test_edit_score_hand_cases():
    assert edit_score(arr(A, A, B, B), arr(A, B, B, B)) == 100.0  # same segment sequence
    assert edit_score(arr(A, B, A), arr(A, A, A)) == pytest.approx(100 * (1 - 2 / 3))
    assert levenshtein([1, 2, 3], [2, 3, 4]) == 2
    assert levenshtein([], [1, 2]) == 2


def test_poolings_differ_when_lengths_differ():
    # Video 1: 10 frames, two segments, all correct.  Video 2: 2 frames, all wrong.
    preds = [runs((A, 5), (B, 5)), runs((A, 2))]
    targets = [runs((A, 5), (B, 5)), runs((B, 2))]
    pooled = score(preds, targets, pooling="pooled")
    per_video = score(preds, targets, pooling="per_video")
    assert_close(pooled, {"acc": 100 * 10 / 12, "edit": 50.0, "f1@10": 100 * 4 / 6,
                          "f1@25": 100 * 4 / 6, "f1@50": 100 * 4 / 6})
    assert_close(per_video, {"acc": 50.0, "edit": 50.0, "f1@10": 50.0, "f1@25": 50.0,
                             "f1@50": 50.0})


def test_per_class_f1_hand_case():
    # Class A: GT A[0,10) A[11,15); predicted A[0,3) (TP) and A[4,15) (FP): F1 = 2/(2+1+1).
    # Class B: one GT, one disjoint prediction: F1 0.
    target = runs((A, 10), (B, 1), (A, 4))
    prediction = runs((A, 3), (B, 1), (A, 11))
    assert per_class_f1([prediction], [target]) == pytest.approx({A: 50.0, B: 0.0})
    assert per_class_f1([prediction], [target], classes=[B, 7]) == {B: 0.0}  # 7 is absent
    assert per_class_f1([prediction], [target], ignore={B}) == pytest.approx({A: 50.0})


# --------------------------------------------------------------------------------------------
# Edge cases (notes §6): defined, never NaN, never an exception
# --------------------------------------------------------------------------------------------

PERFECT = {"acc": 100.0, "edit": 100.0, "f1@10": 100.0, "f1@25": 100.0, "f1@50": 100.0}


@pytest.mark.parametrize("pooling", ["pooled", "per_video"])
def test_nothing_to_score_is_perfect(pooling):
    assert score([], [], pooling=pooling) == PERFECT
    assert score([arr()], [arr()], pooling=pooling) == PERFECT
    # every frame background, predicted as background
    assert score([arr(BG, BG)], [arr(BG, BG)], pooling=pooling, ignore={BG}) == PERFECT
    assert per_class_f1([], []) == {}


@pytest.mark.parametrize("pooling", ["pooled", "per_video"])
def test_no_target_segments_but_predicted_ones(pooling):
    # all target frames ignored: no frame is scored, so accuracy is vacuous
    got = score([arr(A, A)], [arr(BG, BG)], pooling=pooling, ignore={BG})
    assert got == {"acc": 100.0, "edit": 0.0, "f1@10": 0.0, "f1@25": 0.0, "f1@50": 0.0}


@pytest.mark.parametrize("pooling", ["pooled", "per_video"])
def test_no_predicted_segments_but_target_ones(pooling):
    got = score([arr(BG, BG)], [arr(A, A)], pooling=pooling, ignore={BG})
    assert got == {"acc": 0.0, "edit": 0.0, "f1@10": 0.0, "f1@25": 0.0, "f1@50": 0.0}


def test_prediction_shorter_or_longer_than_target_is_an_error():
    with pytest.raises(ValueError, match=r"video 1: prediction has 2 frames, target 3 "
                                         r"\(prediction is shorter"):
        score([arr(A), arr(A, A)], [arr(A), arr(A, A, A)])
    with pytest.raises(ValueError, match="prediction is longer"):
        score([arr(A, A, A, A)], [arr(A, A, A)])
    with pytest.raises(ValueError, match="2 predictions for 1 targets"):
        score([arr(A), arr(A)], [arr(A)])


def test_bad_inputs_are_errors():
    with pytest.raises(ValueError, match="1-D"):
        score([np.zeros((2, 2), dtype=int)], [np.zeros((2, 2), dtype=int)])
    with pytest.raises(ValueError, match="integer labels"):
        score([np.array([0.5])], [np.array([0])])
    with pytest.raises(ValueError, match="unknown pooling"):
        score([arr(A)], [arr(A)], pooling="mean")
    with pytest.raises(ValueError, match="threshold"):
        f1_counts(arr(A), arr(A), 0.0)


# --------------------------------------------------------------------------------------------
# Properties against the slow reference
# --------------------------------------------------------------------------------------------


@st.composite
def segmentation(draw, n_frames: int, n_labels: int):
    """A label array of exactly ``n_frames`` built from runs (so segments are realistic)."""
    labels: list[int] = []
    while len(labels) < n_frames:
        run = draw(st.integers(1, max(1, n_frames // 3)))
        labels += [draw(st.integers(0, n_labels - 1))] * run
    return np.array(labels[:n_frames], dtype=np.int64)


@st.composite
def split(draw):
    n_labels = draw(st.integers(1, 5))
    lengths = draw(st.lists(st.integers(0, 40), min_size=0, max_size=4))
    targets = [draw(segmentation(n, n_labels)) for n in lengths]
    preds = [draw(segmentation(n, n_labels)) for n in lengths]
    ignore = draw(st.sets(st.integers(0, n_labels - 1), max_size=2))
    return preds, targets, ignore


@settings(max_examples=1000, deadline=None, database=None, derandomize=True)
@given(split())
def test_score_matches_slow_reference(case):
    preds, targets, ignore = case
    for pooling in ("pooled", "per_video"):
        assert_close(score(preds, targets, pooling=pooling, ignore=ignore),
                     ref_score(preds, targets, pooling, ignore))
    for k in (0.10, 0.5):
        want = ref_per_class(preds, targets, k, ignore)
        got = per_class_f1(preds, targets, k=k, ignore=ignore)
        assert got == pytest.approx(want)


def test_random_frame_noise_matches_slow_reference():
    """Thousands of short, fragmented segmentations (many ties and 1-frame segments)."""
    rng = np.random.default_rng(0)
    for _ in range(2000):
        n_videos = int(rng.integers(1, 4))
        n_labels = int(rng.integers(1, 4))
        lengths = rng.integers(0, 25, size=n_videos)
        targets = [rng.integers(0, n_labels, size=n) for n in lengths]
        preds = [np.where(rng.random(n) < 0.3, rng.integers(0, n_labels, size=n), t)
                 for n, t in zip(lengths, targets, strict=True)]
        ignore = {0} if rng.random() < 0.3 else set()
        pooling = "pooled" if rng.random() < 0.5 else "per_video"
        assert_close(score(preds, targets, pooling=pooling, ignore=ignore),
                     ref_score(preds, targets, pooling, ignore))


@settings(max_examples=300, deadline=None, database=None, derandomize=True)
@given(st.lists(st.integers(0, 3), max_size=30), st.lists(st.integers(0, 3), max_size=30))
def test_levenshtein_matches_dp(a, b):
    assert levenshtein(a, b) == ref_levenshtein(a, b)


# ---- frame-wise per-class F1 (the paper's per-gesture numbers) ----------------------------


def test_frame_f1_hand_case():
    """Two videos, pooled over frames. Class A: TP 2 + 1, FP 1 + 1, FN 1 + 2 -> 6 / 11.
    Class B: TP 1, FP 2, FN 1 -> 2 / 5. Class 3 appears nowhere -> None (no vacuous score)."""
    p1, t1 = arr(A, A, A, B, B), arr(A, A, B, B, A)
    p2, t2 = arr(B, A, BG, A), arr(A, A, A, BG)
    got = per_class_frame_f1([p1, p2], [t1, t2], classes=[A, B, 3])
    assert got[A] == pytest.approx(100 * 6 / 11)
    assert got[B] == pytest.approx(100 * 2 / 5)
    assert got[3] is None
    assert per_class_frame_f1([arr(A)], [arr(B)], classes=[A])[A] == 0.0


def _independent_frame_f1(preds, targets, c):
    """Precision and recall from a confusion matrix, F1 as their harmonic mean."""
    n = 1 + max(int(max(x.max() for x in preds)), int(max(x.max() for x in targets)), c)
    confusion = np.zeros((n, n), dtype=np.int64)
    for p, t in zip(preds, targets, strict=True):
        np.add.at(confusion, (t, p), 1)
    tp = confusion[c, c]
    predicted, actual = confusion[:, c].sum(), confusion[c, :].sum()
    if predicted + actual == 0:
        return None
    if tp == 0:
        return 0.0
    precision, recall = tp / predicted, tp / actual
    return 100 * 2 * precision * recall / (precision + recall)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(1, 4), st.integers(2, 6))
def test_frame_f1_matches_an_independent_computation(seed, n_videos, n_classes):
    rng = np.random.default_rng(seed)
    lengths = rng.integers(1, 40, n_videos)
    targets = [rng.integers(0, n_classes, n) for n in lengths]
    preds = [np.where(rng.random(n) < 0.6, t, rng.integers(0, n_classes, n))
             for n, t in zip(lengths, targets, strict=True)]
    got = per_class_frame_f1(preds, targets, classes=range(n_classes + 1))
    for c in range(n_classes + 1):
        expected = _independent_frame_f1(preds, targets, c)
        if expected is None:
            assert got[c] is None
        else:
            assert got[c] == pytest.approx(expected)
            assert 0.0 <= got[c] <= 100.0
