"""From frame-to-text similarities to a label per frame: argmax, a moving average, or Viterbi.

Everything here is numpy, class-agnostic and trained on nothing but segment lengths:

- :func:`log_posteriors`: each frame's cosine similarity to each label text, times a logit
  scale, as log-probabilities over the classes (CLIP's zero-shot classifier, per frame);
- :func:`moving_average`: the scores averaged over a centred window (``decode: smooth``);
- :func:`viterbi`: the best path of an HMM (``decode: viterbi``) in which each class is a
  left-to-right chain of ``states`` states that each repeat with probability ``stay``, so a
  segment lasts ``states`` geometric spells: a negative-binomial duration prior. A chain's end
  moves to any other class with equal probability (no grammar: the transitions of unseen
  gestures are unknown). The frame scores act as scaled likelihoods (a hybrid HMM).
- :func:`duration_prior`: ``states`` and ``stay`` matched to the mean and variance of the
  segment lengths in the labels it is given (the training users' visible labels: never a test
  fold's, and under the open-vocabulary protocol never an unseen gesture's), and nothing else.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from gesturebench.interfaces import UNLABELED

#: The most states per class :func:`duration_prior` picks (the shape's cost is linear in it).
MAX_STATES = 20


def log_posteriors(features: np.ndarray, embeddings: np.ndarray,
                   logit_scale: float) -> np.ndarray:
    """``(T, D)`` frame features and ``(C, D)`` unit text embeddings → ``(T, C)`` log-softmax
    of ``logit_scale`` × cosine similarity."""
    f = np.asarray(features, dtype=np.float32)
    norms = np.linalg.norm(f, axis=1, keepdims=True)
    f = f / np.maximum(norms, 1e-12)
    logits = logit_scale * (f @ np.asarray(embeddings, dtype=np.float32).T)
    logits -= logits.max(axis=1, keepdims=True)
    return logits - np.log(np.exp(logits).sum(axis=1, keepdims=True))


def moving_average(scores: np.ndarray, window: int) -> np.ndarray:
    """The mean of each frame's centred ``window`` (cut at the video's ends) along time."""
    scores = np.asarray(scores, dtype=np.float64)
    window = max(1, int(window))
    if window == 1 or len(scores) == 0:
        return scores
    t = len(scores)
    cum = np.concatenate([np.zeros((1, scores.shape[1])), np.cumsum(scores, axis=0)])
    lo = np.clip(np.arange(t) - window // 2, 0, t)
    hi = np.clip(np.arange(t) - window // 2 + window, 0, t)
    return (cum[hi] - cum[lo]) / (hi - lo)[:, None]


def segment_lengths(labels: Sequence[np.ndarray]) -> np.ndarray:
    """Lengths of the runs of one visible label (:data:`UNLABELED` runs are not segments)."""
    out: list[np.ndarray] = []
    for y in labels:
        y = np.asarray(y)
        if y.size == 0:
            continue
        change = np.flatnonzero(np.diff(y)) + 1
        starts = np.concatenate([[0], change])
        ends = np.concatenate([change, [y.size]])
        visible = y[starts] != UNLABELED
        out.append((ends - starts)[visible])
    return np.concatenate(out) if out else np.zeros(0, dtype=np.int64)


@dataclass(frozen=True)
class DurationPrior:
    """The few parameters of the Viterbi decoder's duration model (and the smoothing window).

    ``mean`` is ``None`` when no segment was seen: each video then gets one segment per class
    on average (``states`` 1, ``stay`` from its length), the assumption of knowing nothing.
    """

    mean: float | None  #: mean segment length in feature frames
    var: float | None
    states: int
    stay: float | None  #: self-transition probability of each state (``None``: per video)
    segments: int  #: how many segments the statistics came from

    def to_json(self) -> dict[str, float | int | None]:
        return asdict(self)

    def stay_for(self, n_frames: int, n_classes: int) -> float:
        if self.stay is not None:
            return self.stay
        mean = max(2.0, n_frames / max(1, n_classes))
        return 1.0 - 1.0 / mean

    def window(self, n_frames: int, n_classes: int) -> int:
        """``smooth``'s default window: a quarter of the mean segment length."""
        mean = self.mean if self.mean is not None else n_frames / max(1, n_classes)
        return max(1, round(mean / 4))


def duration_prior(labels: Sequence[np.ndarray], *, states: int | None = None,
                   max_states: int = MAX_STATES) -> DurationPrior:
    """Match a negative-binomial duration (``states`` spells of repeat probability ``stay``)
    to the mean and variance of the segment lengths in ``labels``: for mean m and variance
    v, ``states = m² / (m + v)`` (rounded, 1..``max_states``), then ``stay = 1 − states / m``
    keeps the mean. ``states`` given: only ``stay`` is matched."""
    lengths = segment_lengths(labels).astype(np.float64)
    if lengths.size == 0:
        return DurationPrior(None, None, int(states or 1), None, 0)
    m, v = float(lengths.mean()), float(lengths.var())
    n = int(states) if states else int(np.clip(round(m * m / (m + v)), 1, max_states))
    n = max(1, min(n, int(np.floor(m)) or 1))  # a segment lasts at least `states` frames
    stay = float(np.clip(1.0 - n / m, 0.0, 0.999))
    return DurationPrior(m, v, n, stay, int(lengths.size))


def viterbi(log_probs: np.ndarray, states: int, stay: float) -> np.ndarray:
    """The most likely class per frame under the duration HMM (module docstring).

    ``log_probs`` is ``(T, C)``. The path may start and end in any state, so segments cut by
    a video's ends cost nothing extra. Ties go to staying in a segment.
    """
    scores = np.asarray(log_probs, dtype=np.float64)
    t_len, n_classes = scores.shape
    if t_len == 0:
        return np.zeros(0, dtype=np.int64)
    n = max(1, int(states))
    with np.errstate(divide="ignore"):
        log_stay = np.log(stay)
        log_go = np.log1p(-stay)
    switch = log_go - (np.log(n_classes - 1) if n_classes > 1 else 0.0)
    delta = np.repeat(scores[0][:, None], n, axis=1) - np.log(n_classes * n)
    # back[t, c, k]: -1 stayed in (c, k); -2 came from (c, k - 1); j >= 0 entered from class j
    back = np.empty((t_len, n_classes, n), dtype=np.int16)
    classes = np.arange(n_classes)
    move = np.full((n_classes, n), -np.inf)
    for t in range(1, t_len):
        stay_score = delta + log_stay
        move[:, 1:] = delta[:, :-1] + log_go
        last = delta[:, -1] + switch
        if n_classes > 1:
            top = np.argpartition(-last, 1)[:2]
            first, second = (top[0], top[1]) if last[top[0]] >= last[top[1]] else \
                (top[1], top[0])
            source = np.where(classes == first, second, first)
        else:
            source = classes
        move[:, 0] = last[source]
        moved = move > stay_score
        delta = np.where(moved, move, stay_score) + scores[t][:, None]
        step = np.where(moved, -2, -1).astype(np.int16)
        step[:, 0] = np.where(moved[:, 0], source, -1)
        back[t] = step
    c, k = np.unravel_index(int(np.argmax(delta)), delta.shape)
    out = np.empty(t_len, dtype=np.int64)
    for t in range(t_len - 1, 0, -1):
        out[t] = c
        b = int(back[t, c, k])
        if b == -2:
            k -= 1
        elif b >= 0:
            c, k = b, n - 1
    out[0] = c
    return out


def decode(log_probs: np.ndarray, how: str, prior: DurationPrior,
           window: int | None = None) -> np.ndarray:
    """One label per frame from ``(T, C)`` log-probabilities, decoded as ``how`` says."""
    t_len, n_classes = log_probs.shape
    if how == "argmax":
        return np.asarray(log_probs.argmax(axis=1), dtype=np.int64)
    if how == "smooth":
        w = window or prior.window(t_len, n_classes)
        return np.asarray(moving_average(log_probs, w).argmax(axis=1), dtype=np.int64)
    if how == "viterbi":
        return viterbi(log_probs, prior.states, prior.stay_for(t_len, n_classes))
    raise ValueError(f"unknown decode {how!r}")
