"""What the SAR-RARP50 challenge's evaluator computes for action recognition, re-stated here
to check gesturebench against it (surgical-vision/SAR_RARP50-evaluation, read for its rules;
this is not its code).

Per video, on the 10 Hz rows of ``action_discrete.txt`` (class ids 0-7, "other" included):

- accuracy: the share of rows whose predicted class id equals the reference one;
- F1@10: the rows cut into segments (runs of one class), with no background class left out;
  each predicted segment, in order, is matched to the reference segment of highest IoU among
  those of its class; it is a true positive when that IoU is at least 0.1 and that reference
  segment was not matched before, otherwise a false positive; reference segments never
  matched are false negatives; F1 = 2PR / (P + R), and 0 where that is undefined.

The ranking figure is √(mean accuracy × mean F1@10), both means over the test videos.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


def runs(rows: np.ndarray) -> list[tuple[int, int, int]]:
    """``(start, end, class)`` of each run of one class, end exclusive."""
    rows = np.asarray(rows)
    cuts = [0, *(np.flatnonzero(np.diff(rows)) + 1).tolist(), len(rows)]
    return [(a, b, int(rows[a])) for a, b in zip(cuts, cuts[1:], strict=False)]


def video_accuracy(predicted: np.ndarray, reference: np.ndarray) -> float:
    return float(np.mean(np.asarray(predicted) == np.asarray(reference)))


def video_f1(predicted: np.ndarray, reference: np.ndarray, overlap: float = 0.1) -> float:
    pred, ref = runs(predicted), runs(reference)
    used = [False] * len(ref)
    tp = fp = 0
    for start, end, cls in pred:
        ious = [(min(end, b) - max(start, a)) / (max(end, b) - min(start, a)) * (cls == c)
                for a, b, c in ref]
        best = int(np.argmax(ious))
        if ious[best] >= overlap and not used[best]:
            tp += 1
            used[best] = True
        else:
            fp += 1
    fn = len(ref) - sum(used)
    precision = tp / (tp + fp) if tp + fp else math.nan
    recall = tp / (tp + fn) if tp + fn else math.nan
    if math.isnan(precision) or math.isnan(recall) or precision + recall == 0:
        return 0.0
    return 2 * precision * recall / (precision + recall)


def action_score(predicted: Sequence[np.ndarray], reference: Sequence[np.ndarray]
                 ) -> tuple[list[float], list[float], float]:
    """Per-video accuracies and F1@10 (fractions), and the ranking figure."""
    acc = [video_accuracy(p, r) for p, r in zip(predicted, reference, strict=True)]
    f1 = [video_f1(p, r) for p, r in zip(predicted, reference, strict=True)]
    return acc, f1, math.sqrt(float(np.mean(acc)) * float(np.mean(f1)))
