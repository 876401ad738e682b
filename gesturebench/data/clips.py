"""Clip sampling for tuning stages, with gesture subsets removed *logically*.

As in the paper's code: frames of gestures outside the tuning subset are dropped from the
sequence before sampling, so windows run over the remaining frames as if they were contiguous
(jumping across the gaps). Unlike the paper's code, nothing on disk is touched: a clip holds
the ORIGINAL frame indices of what it samples. Unlabeled frames are always kept; they are the
lead-in/tail that the prompt texts describe.

Windows: ``frames`` samples at stride ``ds`` from the kept sequence, one window starting every
``frames * ds`` kept frames (non-overlapping, the paper's ``overlap = 1``), for each stride;
positions past the end are clamped to the last kept frame.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping, Sequence
from typing import Any

import numpy as np

from gesturebench.data.transcripts import gesture_number
from gesturebench.data.video import read_frames
from gesturebench.errors import GestureBenchError
from gesturebench.interfaces import (
    UNLABELED,
    Clip,
    Dataset,
    TuningData,
    TuningPlan,
    Vocabulary,
)

#: strides (in frames) used when a dataset declares none: the paper's JIGSAWS setting
DEFAULT_STRIDES: tuple[int, ...] = (4, 8, 16)


def sample_clips(labels_by_video: Mapping[str, np.ndarray], *, frames: int = 16,
                 strides: Sequence[int] = DEFAULT_STRIDES,
                 keep: Collection[int] | None = None) -> list[Clip]:
    """Non-overlapping windows of ``frames`` samples per stride over each video's kept frames.

    ``keep``: the label values to keep (``None``: all); :data:`UNLABELED` frames are always
    kept. Videos are visited in sorted id order, then by stride, then by start, so the result
    is deterministic.
    """
    if frames < 1:
        raise ValueError(f"frames must be >= 1, got {frames}")
    if not strides or any(int(ds) < 1 for ds in strides):
        raise ValueError(f"strides must be positive, got {list(strides)}")
    keep_values = None if keep is None else np.array(sorted(set(keep)) + [UNLABELED])
    clips: list[Clip] = []
    for video_id in sorted(labels_by_video):
        labels = np.asarray(labels_by_video[video_id], dtype=np.int64)
        kept = (np.arange(labels.size) if keep_values is None
                else np.flatnonzero(np.isin(labels, keep_values)))
        if kept.size == 0:
            continue
        for ds in strides:
            ds = int(ds)
            offsets = np.arange(frames) * ds
            for start in range(0, kept.size, frames * ds):
                positions = np.minimum(start + offsets, kept.size - 1)
                idx = kept[positions]
                clips.append(Clip(video_id, tuple(int(i) for i in idx),
                                  tuple(int(v) for v in labels[idx]), ds))
    return clips


def _union_vocabulary(dataset: Dataset, tasks: Sequence[str]) -> Vocabulary:
    """The gestures of several tasks, by number (for tuning sets that mix tasks)."""
    by_id = {}
    for task in tasks:
        for g in dataset.vocabulary(task).gestures:
            by_id.setdefault(g.id, g)
    first = dataset.vocabulary(tasks[0])
    ordered = sorted(by_id.values(), key=lambda g: gesture_number(g.id))
    return Vocabulary(tuple(ordered), first.lead_in, first.tail)


def make_tuning_data(dataset: Dataset, plan: TuningPlan, *, frames: int = 16,
                     strides: Sequence[int] | None = None, size: int, seed: int = 0) -> TuningData:
    """The clips a tuning stage may see for ``plan``: its tuning videos only, its gestures only.

    Raises :class:`GestureBenchError` if a held-out (test) video is among the tuning videos, or
    if the subset names a gesture the dataset does not know. Label values in the clips index
    ``full_vocabulary``: the task's vocabulary, or, when the tuning videos span several tasks
    (the paper code's ``tuning_users: paper``), the union of those tasks' vocabularies.
    ``read_clip(clip, size=size)`` decodes a clip with :func:`read_frames`.
    """
    leaked = sorted(set(plan.video_ids) & set(plan.held_out))
    if leaked:
        raise GestureBenchError(f"tuning plan for {plan.task} uses held-out videos: "
                                f"{', '.join(leaked)}")
    if not plan.video_ids:
        raise GestureBenchError(f"tuning plan for {plan.task} has no videos")
    videos = [dataset.video(v) for v in sorted(set(plan.video_ids))]
    tasks = [plan.task] + sorted({v.task for v in videos} - {plan.task})
    own = dataset.vocabulary(plan.task)
    full = own if len(tasks) == 1 else _union_vocabulary(dataset, tasks)

    absent: list[str] = []
    if plan.gestures is None:
        vocabulary = full
    else:
        known = set(full.ids)
        if hasattr(dataset, "full_vocabulary"):
            known |= set(dataset.full_vocabulary().ids)
        unknown = [g for g in plan.gestures if g not in known]
        if unknown:
            raise GestureBenchError(f"{dataset.name}: unknown gesture(s) {', '.join(unknown)} "
                                    f"in the tuning subset; known: {', '.join(sorted(known, key=gesture_number))}")
        absent = [g for g in plan.gestures if g not in full.ids]
        vocabulary = full.subset(plan.gestures)
        if not len(vocabulary):
            raise GestureBenchError(f"{dataset.name}: none of the tuning gestures "
                                    f"{', '.join(plan.gestures)} occurs in {', '.join(tasks)}")

    labels_by_video = {}
    for v in videos:
        labels = dataset.labels(v)
        if v.task != plan.task or full is not own:  # remap to the union's label values
            local = dataset.vocabulary(v.task)
            table = np.array([full.index(g) for g in local.ids] + [UNLABELED], dtype=np.int64)
            labels = table[labels]  # UNLABELED (-1) picks the last entry
        labels_by_video[v.id] = labels
    keep = {full.index(g) for g in vocabulary.ids}
    strides = tuple(strides if strides is not None
                    else getattr(dataset, "default_strides", DEFAULT_STRIDES))
    clips = sample_clips(labels_by_video, frames=frames, strides=strides, keep=keep)
    paths = {v.id: v.path for v in videos}

    def read_clip(clip: Clip, size: int = size) -> np.ndarray:
        return read_frames(paths[clip.video_id], clip.frames, size)

    meta: dict[str, Any] = {"frames": frames, "strides": list(strides), "size": size,
                            "tasks": tasks, "clips_per_stride":
                            {str(ds): sum(c.stride == ds for c in clips) for ds in strides}}
    if absent:
        meta["absent_gestures"] = absent
    return TuningData(dataset=dataset.name, task=plan.task, vocabulary=vocabulary,
                      full_vocabulary=full, clips=clips, label_text=plan.label_text,
                      video_ids=tuple(v.id for v in videos), split_hash=plan.split_hash,
                      read_clip=read_clip, seed=seed, meta=meta)
