"""Segmentation metrics: frame accuracy, segmental edit score, F1@k, per-class F1@k and
per-class frame-wise F1.

The definitions follow the MS-TCN evaluation (``notes/mstcn_metrics.md`` §3) with its known
traps settled (§6):

* **Segments** are runs of identical consecutive labels, half-open ``[start, end)``, with the
  *fixed* end index: a video's last segment ends at ``len(labels)``, not ``len - 1``
  (``segment_end="last-frame"`` keeps the paper code's MS-TCN2 ``eval.py``, whose last
  segment ends at ``len - 1``: a 1-frame final segment has IoU 0/0 there and never matches).
  Segments whose label is in ``ignore`` are dropped *after* run-length encoding, so
  ``A A bg A`` gives two ``A`` segments, not one.
* **Accuracy** counts correct frames over scored frames. Frames whose *target* is in
  ``ignore`` are not scored (a prediction of an ignored label on a scored frame is wrong).
  With ``ignore=None`` every frame is scored, as in MS-TCN.
* **Edit** is ``(1 - D / max(|P|, |Y|)) * 100`` with ``D`` the unit-cost Levenshtein distance
  between the predicted and the target segment-label sequences.
* **F1@k**: predicted segments are visited in temporal order; each takes the target segment
  of highest IoU (IoU is 0 where labels differ; the first one on ties). It is a true positive
  if that IoU is ``>= k`` and the target segment was not hit before, else a false positive.
  Target segments never hit are false negatives. Greedy, not Hungarian, for comparability.

Poolings (§6.3):

* ``pooled`` (MS-TCN): accuracy over all frames of all videos, edit averaged over videos,
  F1 from TP/FP/FN summed over videos.
* ``per_video`` (Lea et al. / JIGSAWS): every metric computed per video, then averaged.

Edge cases, defined so that no metric is ever NaN or raises: **when there is nothing to score
on either side, the score is 100** (an empty prediction matches an empty target exactly).
That covers videos with no scored frames (accuracy), two empty segment lists (edit), F1 with
no TP, FP or FN, and an empty list of videos. ``empty=0`` scores them 0 instead, as the
paper's code does for F1 (``nan_to_num`` of 0/0; its edit would be NaN, its accuracy raise). A non-empty prediction against an empty target
(or the reverse) scores 0 on edit and F1. A prediction whose length differs from its target
raises :class:`ValueError` naming the video: the caller must cut or pad deliberately.
"""

from __future__ import annotations

from collections.abc import Collection, Iterable, Sequence
from typing import Literal

import numpy as np

Pooling = Literal["pooled", "per_video"]
#: Where a video's last segment ends: ``len`` (``exclusive``) or ``len - 1`` (``last-frame``).
SegmentEnd = Literal["exclusive", "last-frame"]
SEGMENT_ENDS: tuple[str, ...] = ("exclusive", "last-frame")
#: Overlap thresholds reported by :func:`score`, as (key, k).
THRESHOLDS: tuple[tuple[str, float], ...] = (("f1@10", 0.10), ("f1@25", 0.25), ("f1@50", 0.50))
METRIC_KEYS: tuple[str, ...] = ("acc", "edit", *(key for key, _ in THRESHOLDS))

#: A segment as ``(start, end, label)``: frames ``[start, end)``.
SegmentTuple = tuple[int, int, int]


# --------------------------------------------------------------------------------------------
# Input checks
# --------------------------------------------------------------------------------------------


def _as_labels(labels: object, what: str) -> np.ndarray:
    array = np.asarray(labels)
    if array.ndim != 1:
        raise ValueError(f"{what}: expected a 1-D label array, got shape {array.shape}")
    if array.size and not (np.issubdtype(array.dtype, np.integer) or array.dtype == bool):
        raise ValueError(f"{what}: expected integer labels, got dtype {array.dtype}")
    return array.astype(np.int64, copy=False)


def _pairs(predictions: Sequence[object], targets: Sequence[object]
           ) -> list[tuple[np.ndarray, np.ndarray]]:
    """Check and convert the per-video arrays; lengths must match exactly."""
    if len(predictions) != len(targets):
        raise ValueError(f"got {len(predictions)} predictions for {len(targets)} targets")
    pairs = []
    for i, (p, t) in enumerate(zip(predictions, targets, strict=True)):
        p = _as_labels(p, f"prediction {i}")
        t = _as_labels(t, f"target {i}")
        if p.size != t.size:
            relation = "shorter" if p.size < t.size else "longer"
            raise ValueError(f"video {i}: prediction has {p.size} frames, target {t.size} "
                             f"(prediction is {relation}; cut or pad it to the target's length)")
        pairs.append((p, t))
    return pairs


def _ignore_set(ignore: Collection[int] | int | None) -> frozenset[int]:
    if ignore is None:
        return frozenset()
    if isinstance(ignore, (int, np.integer)):
        return frozenset({int(ignore)})
    return frozenset(int(v) for v in ignore)


def _check_k(k: float) -> float:
    if not 0.0 < k <= 1.0:
        raise ValueError(f"overlap threshold k must be in (0, 1], got {k}")
    return float(k)


def _ratio(numerator: float, denominator: float, empty: float = 100.0) -> float:
    """``100 * numerator / denominator``, ``empty`` when there is nothing to score."""
    return float(empty) if denominator == 0 else 100.0 * numerator / denominator


# --------------------------------------------------------------------------------------------
# Per-video building blocks
# --------------------------------------------------------------------------------------------


def segments(labels: Sequence[int] | np.ndarray,
             ignore: Collection[int] | int | None = None,
             segment_end: SegmentEnd = "exclusive") -> list[SegmentTuple]:
    """Run-length encode ``labels`` into ``(start, end, label)`` with ``end`` exclusive.

    Runs labelled in ``ignore`` are dropped after encoding (they still split their
    neighbours). ``segment_end="last-frame"``: the last run ends at ``len - 1``, as MS-TCN2.
    """
    if segment_end not in SEGMENT_ENDS:
        raise ValueError(f"unknown segment_end {segment_end!r}; known: {', '.join(SEGMENT_ENDS)}")
    array = _as_labels(labels, "labels")
    if array.size == 0:
        return []
    change = np.flatnonzero(array[1:] != array[:-1]) + 1
    starts = np.concatenate(([0], change))
    ends = np.concatenate((change, [array.size - (segment_end == "last-frame")]))
    drop = _ignore_set(ignore)
    return [(int(s), int(e), int(array[s])) for s, e in zip(starts, ends, strict=True)
            if int(array[s]) not in drop]


def accuracy_counts(prediction: np.ndarray, target: np.ndarray,
                    ignore: Collection[int] | int | None = None) -> tuple[int, int]:
    """``(correct, scored)`` frames; frames whose target is in ``ignore`` are not scored."""
    (p, t), = _pairs([prediction], [target])
    drop = _ignore_set(ignore)
    scored = ~np.isin(t, list(drop)) if drop else np.ones(t.size, dtype=bool)
    return int(np.count_nonzero((p == t) & scored)), int(np.count_nonzero(scored))


def levenshtein(a: Sequence[int], b: Sequence[int]) -> int:
    """Unit-cost edit distance between two label sequences (row-vectorised DP)."""
    a_arr = np.asarray(a, dtype=np.int64)
    b_arr = np.asarray(b, dtype=np.int64)
    if a_arr.size == 0 or b_arr.size == 0:
        return int(max(a_arr.size, b_arr.size))
    offsets = np.arange(b_arr.size + 1)
    row = offsets.copy()
    for i, label in enumerate(a_arr, start=1):
        substitute = row[:-1] + (b_arr != label)
        best = np.empty_like(row)
        best[0] = i
        best[1:] = np.minimum(row[1:] + 1, substitute)
        # insertions along the row: best[j] = min over l <= j of best[l] + (j - l)
        row = np.minimum.accumulate(best - offsets) + offsets
    return int(row[-1])


def edit_from_segments(predicted: Sequence[SegmentTuple], target: Sequence[SegmentTuple],
                       empty: float = 100.0) -> float:
    """Edit score in percent of two segment lists; ``empty`` (100) when both are empty."""
    n = max(len(predicted), len(target))
    if n == 0:
        return float(empty)
    distance = levenshtein([s[2] for s in predicted], [s[2] for s in target])
    return (1.0 - distance / n) * 100.0


def edit_score(prediction: np.ndarray, target: np.ndarray,
               ignore: Collection[int] | int | None = None) -> float:
    """Segmental edit score of one video, in percent."""
    (p, t), = _pairs([prediction], [target])
    return edit_from_segments(segments(p, ignore), segments(t, ignore))


def f1_counts_from_segments(predicted: Sequence[SegmentTuple], target: Sequence[SegmentTuple],
                            k: float) -> tuple[int, int, int]:
    """``(tp, fp, fn)`` of the greedy, prediction-ordered, argmax-only matching."""
    k = _check_k(k)
    if not predicted or not target:
        return 0, len(predicted), len(target)
    p = np.asarray(predicted, dtype=np.int64)
    t = np.asarray(target, dtype=np.int64)
    # (P, G) IoU matrix; intersection unclipped as in the reference (negative when disjoint,
    # which never reaches k > 0).
    inter = np.minimum(p[:, None, 1], t[None, :, 1]) - np.maximum(p[:, None, 0], t[None, :, 0])
    union = np.maximum(p[:, None, 1], t[None, :, 1]) - np.minimum(p[:, None, 0], t[None, :, 0])
    # union is 0 only for two 1-frame final segments under segment_end="last-frame": NaN, as
    # in MS-TCN2, which argmax picks and no threshold passes (a false positive)
    with np.errstate(invalid="ignore", divide="ignore"):
        iou = np.where(p[:, None, 2] == t[None, :, 2], inter / union, 0.0)
    best = np.argmax(iou, axis=1)
    with np.errstate(invalid="ignore"):
        hits = iou[np.arange(len(p)), best] >= k
    # In prediction order, the first qualifying prediction on a target segment takes it; any
    # later one whose best target is already taken is a false positive.
    tp = np.unique(best[hits]).size
    return tp, len(p) - tp, len(t) - tp


def f1_counts(prediction: np.ndarray, target: np.ndarray, k: float,
              ignore: Collection[int] | int | None = None) -> tuple[int, int, int]:
    """``(tp, fp, fn)`` of one video at overlap ``k``."""
    (p, t), = _pairs([prediction], [target])
    return f1_counts_from_segments(segments(p, ignore), segments(t, ignore), k)


def f1_from_counts(tp: int, fp: int, fn: int, empty: float = 100.0) -> float:
    """F1 in percent; ``empty`` (100) with no TP, FP or FN (nothing to find, nothing claimed;
    the code's ``nan_to_num`` of 0/0 gives 0)."""
    if tp + fp + fn == 0:
        return float(empty)
    return 100.0 * 2 * tp / (2 * tp + fp + fn)


# --------------------------------------------------------------------------------------------
# Split-level scores
# --------------------------------------------------------------------------------------------


def score(predictions: Sequence[np.ndarray], targets: Sequence[np.ndarray],
          pooling: Pooling = "pooled",
          ignore: Collection[int] | int | None = None, *,
          segment_end: SegmentEnd = "exclusive", empty: float = 100.0) -> dict[str, float]:
    """Acc, Edit and F1@{10,25,50} of one split, in percent, under ``pooling``.

    ``predictions[i]`` and ``targets[i]`` are the 1-D integer label arrays of video ``i`` and
    must have the same length. ``ignore`` holds label values (background) whose segments and
    target frames are not scored. ``segment_end`` and ``empty``: see the module doc.
    """
    if pooling not in ("pooled", "per_video"):
        raise ValueError(f"unknown pooling {pooling!r}; known: pooled, per_video")
    pairs = _pairs(predictions, targets)
    drop = _ignore_set(ignore)
    per_video: dict[str, list[float]] = {key: [] for key in METRIC_KEYS}
    correct = scored = 0
    summed = {key: np.zeros(3, dtype=np.int64) for key, _ in THRESHOLDS}
    for p, t in pairs:
        c, n = accuracy_counts(p, t, drop)
        correct, scored = correct + c, scored + n
        per_video["acc"].append(_ratio(c, n, empty))
        p_seg, t_seg = segments(p, drop, segment_end), segments(t, drop, segment_end)
        per_video["edit"].append(edit_from_segments(p_seg, t_seg, empty))
        for key, k in THRESHOLDS:
            counts = f1_counts_from_segments(p_seg, t_seg, k)
            summed[key] += counts
            per_video[key].append(f1_from_counts(*counts, empty=empty))
    if pooling == "per_video":
        return {key: _mean(values, empty) for key, values in per_video.items()}
    result = {"acc": _ratio(correct, scored, empty), "edit": _mean(per_video["edit"], empty)}
    result.update({key: f1_from_counts(*(int(v) for v in counts), empty=empty)
                   for key, counts in summed.items()})
    return result


def per_class_f1(predictions: Sequence[np.ndarray], targets: Sequence[np.ndarray],
                 k: float = 0.10, classes: Iterable[int] | None = None,
                 ignore: Collection[int] | int | None = None, *,
                 segment_end: SegmentEnd = "exclusive") -> dict[int, float]:
    """F1@k per class, in percent, from TP/FP/FN of that class summed over videos.

    For class ``c`` only the segments labelled ``c`` take part (on both sides); segment
    boundaries still come from the full label sequence. ``classes`` defaults to every label
    that has a segment in a prediction or a target. A class with no segment on either side in
    any video is omitted from the result, rather than reported as a vacuous 100.
    """
    k = _check_k(k)
    pairs = _pairs(predictions, targets)
    drop = _ignore_set(ignore)
    encoded = [(segments(p, drop, segment_end), segments(t, drop, segment_end))
               for p, t in pairs]
    present = {s[2] for p_seg, t_seg in encoded for s in (*p_seg, *t_seg)}
    wanted = sorted(present) if classes is None else sorted({int(c) for c in classes})
    result: dict[int, float] = {}
    for c in wanted:
        if c not in present or c in drop:
            continue
        totals = np.zeros(3, dtype=np.int64)
        for p_seg, t_seg in encoded:
            totals += f1_counts_from_segments([s for s in p_seg if s[2] == c],
                                              [s for s in t_seg if s[2] == c], k)
        result[c] = f1_from_counts(*(int(v) for v in totals))
    return result


def frame_f1_counts(predictions: Sequence[np.ndarray], targets: Sequence[np.ndarray],
                    classes: Iterable[int]) -> dict[int, tuple[int, int, int]]:
    """Per class ``(tp, fp, fn)`` counted over every frame of every video (no segments)."""
    pairs = _pairs(predictions, targets)
    p = np.concatenate([a for a, _ in pairs]) if pairs else np.zeros(0, np.int64)
    t = np.concatenate([b for _, b in pairs]) if pairs else np.zeros(0, np.int64)
    out = {}
    for c in sorted({int(c) for c in classes}):
        hit_p, hit_t = p == c, t == c
        tp = int(np.count_nonzero(hit_p & hit_t))
        out[c] = (tp, int(np.count_nonzero(hit_p)) - tp, int(np.count_nonzero(hit_t)) - tp)
    return out


def per_class_frame_f1(predictions: Sequence[np.ndarray], targets: Sequence[np.ndarray],
                       classes: Iterable[int]) -> dict[int, float | None]:
    """Frame-wise F1 per class, in percent: ``2 TP / (2 TP + FP + FN)`` over all frames of a
    split (the Dice of the class's predicted and true frames).

    This is what the paper's per-gesture tables print (its code's ``label_accuracy`` in
    MS-TCN2's ``eval.py``, there as a fraction rounded to 4 decimals), although their
    captions say F1@10, which :func:`per_class_f1` computes on segments. A class with no frame
    in any prediction or target has no F1 (``None``), rather than a vacuous 100 or 0.
    """
    return {c: (None if 2 * tp + fp + fn == 0 else 100.0 * 2 * tp / (2 * tp + fp + fn))
            for c, (tp, fp, fn) in frame_f1_counts(predictions, targets, classes).items()}


def per_class_recall(predictions: Sequence[np.ndarray], targets: Sequence[np.ndarray],
                     classes: Iterable[int]) -> dict[int, float | None]:
    """Frame recall per class, in percent, over all frames of a split: ``TP / (TP + FN)``.
    A class with no true frame has no recall (``None``)."""
    return {c: (None if tp + fn == 0 else 100.0 * tp / (tp + fn))
            for c, (tp, _, fn) in frame_f1_counts(predictions, targets, classes).items()}


def seen_unseen_harmonic(recall: dict[str, float | None], seen: Iterable[str],
                         unseen: Iterable[str]) -> dict[str, float | None]:
    """Generalised zero-shot's standard numbers from per-class recall (percent): S, the mean
    per-class recall over the seen classes with a true frame, U the same over the unseen
    ones, and their harmonic mean H = 2SU / (S + U) (``None`` where a side has no class)."""
    def mean(ids: Iterable[str]) -> float | None:
        values = [recall[g] for g in ids if recall.get(g) is not None]
        return float(np.mean(values)) if values else None

    s, u = mean(seen), mean(unseen)
    h = None if s is None or u is None else (0.0 if s + u == 0 else 2 * s * u / (s + u))
    return {"S": s, "U": u, "H": h}


def _mean(values: Sequence[float], empty: float = 100.0) -> float:
    return float(np.mean(values)) if len(values) else float(empty)
