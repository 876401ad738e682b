"""Training samples from tuning clips: fixed frame count, label sequence, overflow handling.

The fusion module takes exactly ``frames`` frames per clip, so a clip of another length is
resampled by nearest index (repeating frames when it is shorter, as the Bridge-Prompt code
clamps past the end of a video). A clip with more than ``max_act`` actions is either dropped
and counted (``overflow="drop"``, the default) or split at action boundaries into sub-clips of
at most ``max_act`` actions (``overflow="split"``); the paper's code raised an IndexError.

Every label is checked against the tuning vocabulary before anything is decoded, so frames of
an excluded gesture can never reach the image tower.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from gesturebench.errors import DataError, GestureBenchError
from gesturebench.interfaces import UNLABELED, Clip, Vocabulary

from .prompts import Slot, assign_roles

Overflow = Literal["drop", "split"]


@dataclass(frozen=True)
class Sample:
    """One training clip: what to decode, how to map it to ``frames`` frames, its actions."""

    clip: Clip
    index: tuple[int, ...]  #: per output frame, a position in ``clip.frames``
    slots: tuple[Slot, ...]  #: the label sequence, unlabeled runs replaced by their role


@dataclass(frozen=True)
class SampleSet:
    samples: list[Sample]
    dropped: int  #: clips dropped for having more than ``max_act`` actions
    split: int  #: clips split into several samples
    input_clips: int


def resample_index(n: int, frames: int) -> tuple[int, ...]:
    """Nearest-neighbour positions that stretch or shrink ``n`` frames to ``frames``."""
    if n <= 0:
        raise GestureBenchError("a tuning clip has no frames")
    if n == frames:
        return tuple(range(n))
    return tuple(int(i) for i in np.floor((np.arange(frames) + 0.5) * n / frames))


def check_labels(clip: Clip, vocabulary: Vocabulary, full_vocabulary: Vocabulary) -> None:
    """Raise :class:`DataError` if the clip holds a label the text may not name."""
    if len(clip.labels) != len(clip.frames):
        raise DataError(f"clip of {clip.video_id} at frame {clip.frames[:1]} has "
                        f"{len(clip.frames)} frames but {len(clip.labels)} labels")
    allowed = set(vocabulary.ids)
    for frame, value in zip(clip.frames, clip.labels, strict=True):
        if value == UNLABELED:
            continue
        if not 0 <= value < len(full_vocabulary):
            raise DataError(f"{clip.video_id} frame {frame}: label value {value} is outside "
                            f"the vocabulary ({len(full_vocabulary)} labels)")
        gid = full_vocabulary.gestures[value].id
        if gid not in allowed:
            raise DataError(f"{clip.video_id} frame {frame}: gesture {gid} is excluded from "
                            f"tuning ({', '.join(vocabulary.ids)}) but its frame was sampled")


def _runs(labels: Sequence[int]) -> list[tuple[int, int]]:
    """``(start, end)`` positions of each run of equal labels."""
    bounds = [0] + [i for i in range(1, len(labels)) if labels[i] != labels[i - 1]]
    return list(zip(bounds, bounds[1:] + [len(labels)], strict=True))


def _slots(labels: Sequence[int], runs: Sequence[tuple[int, int]], index: Sequence[int],
           roles: Sequence[Slot]) -> tuple[Slot, ...]:
    """The slots of the runs that ``index`` samples (shrinking may skip a short run)."""
    run_of = np.zeros(len(labels), dtype=np.int64)
    for r, (s, e) in enumerate(runs):
        run_of[s:e] = r
    hit = sorted({int(run_of[i]) for i in index})
    return tuple(roles[r] for r in hit)


def make_samples(clips: Sequence[Clip], vocabulary: Vocabulary, full_vocabulary: Vocabulary, *,
                 frames: int, max_act: int, overflow: Overflow = "drop") -> SampleSet:
    """Check, resample and split/drop ``clips`` into training samples, in order."""
    if overflow not in ("drop", "split"):
        raise GestureBenchError(f"overflow must be drop|split, got {overflow!r}")
    samples: list[Sample] = []
    dropped = split = 0
    for clip in clips:
        check_labels(clip, vocabulary, full_vocabulary)
        index = resample_index(len(clip.frames), frames)
        runs = _runs(clip.labels)
        roles = assign_roles([clip.labels[s] for s, _ in runs])
        slots = _slots(clip.labels, runs, index, roles)
        if len(slots) <= max_act:
            samples.append(Sample(clip, index, slots))
            continue
        if overflow == "drop":
            dropped += 1
            continue
        split += 1
        for first in range(0, len(runs), max_act):
            group = runs[first:first + max_act]
            start, end = group[0][0], group[-1][1]
            sub = Clip(clip.video_id, tuple(clip.frames[start:end]),
                       tuple(clip.labels[start:end]), clip.stride)
            sub_index = resample_index(end - start, frames)
            sub_runs = [(s - start, e - start) for s, e in group]
            samples.append(Sample(sub, sub_index, _slots(sub.labels, sub_runs, sub_index,
                                                         roles[first:first + max_act])))
    return SampleSet(samples, dropped=dropped, split=split, input_clips=len(clips))
