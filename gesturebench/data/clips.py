"""Clip sampling for tuning stages: a gesture subset selects frames, the timeline is compacted.

As in the paper's code (``preprocess.py --filter_labels --keep_labels K``): the frames of
gestures outside the tuning subset are deleted from each video's sequence before sampling, so
windows run over the remaining frames as if they were contiguous (jumping across the gaps).
Unlabeled frames are always kept; they are the lead-in/tail that the prompt texts describe.
The subset applies to every video of the tuning pool, whatever its task, so a Suturing or
Needle Passing video gives its G2-G5 frames to a Knot Tying fold's "G1-G5" encoder. Unlike the
paper's code, nothing on disk is touched: a clip holds the ORIGINAL frame indices it samples.

Windows: ``frames`` samples at stride ``ds`` from the kept sequence, one window starting every
``frames * ds`` kept frames (non-overlapping, the paper's ``overlap = 1``), for each stride;
positions past the end are clamped to the last kept frame.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping, Sequence
from typing import Any

import numpy as np

from gesturebench.cache import content_key
from gesturebench.data.seek import ClipReader
from gesturebench.errors import GestureBenchError
from gesturebench.interfaces import (
    UNLABELED,
    Clip,
    Dataset,
    TuningData,
    TuningPlan,
    Vocabulary,
    union_vocabulary,
)

#: strides (in frames) used when a dataset declares none: the paper's JIGSAWS setting
DEFAULT_STRIDES: tuple[int, ...] = (4, 8, 16)
#: frames of one tuning window (the paper's clip length)
WINDOW_FRAMES = 16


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
    clips: list[Clip] = []
    for video_id in sorted(labels_by_video):
        labels = np.asarray(labels_by_video[video_id], dtype=np.int64)
        kept = compact_timeline(labels, keep)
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


def compact_timeline(labels: np.ndarray, keep: Collection[int] | None) -> np.ndarray:
    """The original indices of the frames a subset keeps, in order: frames labelled in
    ``keep`` and every :data:`UNLABELED` frame (``keep=None``: all frames). Sampling over
    these positions is sampling the compacted timeline that the paper's code wrote to disk."""
    labels = np.asarray(labels, dtype=np.int64)
    if keep is None:
        return np.arange(labels.size)
    return np.flatnonzero(np.isin(labels, np.array(sorted(set(keep)) + [UNLABELED])))


def tuning_set_hash(data: TuningData) -> str:
    """A content hash of what a tuning stage learns from: every clip (video, original frame
    indices, label ids, stride) and the texts its labels are written with. Two tuning sets
    with the same hash train the same encoder."""
    texts = [[g.id, g.text(data.label_text)] for g in data.vocabulary.gestures]
    return content_key({"clips": [[c.video_id, list(c.frames), [data.full_vocabulary.gestures[v].id
                                                               if v >= 0 else None
                                                               for v in c.labels], c.stride]
                                  for c in data.clips],
                        "texts": texts, "lead_in": data.vocabulary.lead_in,
                        "tail": data.vocabulary.tail})


def tuning_vocabulary(dataset: Dataset, video_ids: Sequence[str],
                      gestures: Sequence[str] | None) -> tuple[list[str], Vocabulary,
                                                               Vocabulary, list[str]]:
    """``(tasks, full, kept, absent)`` of a tuning set: the sorted tasks of its videos, their
    vocabulary (one task's, or the union in natural id order), the subset the texts may name,
    and the requested gestures no pooled task has. Made from the videos alone, never from the
    task a fold evaluates, so two folds that tune on the same videos tune on the same labels."""
    tasks = sorted({dataset.video(v).task for v in video_ids})
    full = dataset.vocabulary(tasks[0]) if len(tasks) == 1 else \
        union_vocabulary(dataset, tasks)
    if gestures is None:
        return tasks, full, full, []
    return tasks, full, full.subset(gestures), [g for g in gestures if g not in full.ids]


def make_tuning_data(dataset: Dataset, plan: TuningPlan, *, frames: int = WINDOW_FRAMES,
                     strides: Sequence[int] | None = None, size: int, seed: int = 0) -> TuningData:
    """The clips a tuning stage may see for ``plan``: its tuning videos only, its gestures only.

    Raises :class:`GestureBenchError` if a held-out (test) video is among the tuning videos, or
    if no gesture of the subset occurs in the pooled tasks. Label values in the clips index
    ``full_vocabulary``: the task's vocabulary, or, when the tuning videos span several tasks
    (``tuning_tasks: all``), the union of those tasks' vocabularies. A subset's gestures are
    selected from every pooled video (:func:`compact_timeline`).
    ``read_clip(clip, size=size)`` decodes a clip (``size=None``: whole frames at the
    video's resolution), seeking into a video file where each frame checks against its
    sequential decode (:class:`~gesturebench.data.seek.ClipReader`), else from its start.
    """
    leaked = sorted(set(plan.video_ids) & set(plan.held_out))
    if leaked:
        raise GestureBenchError(f"tuning plan for {plan.task} uses held-out videos: "
                                f"{', '.join(leaked)}")
    if not plan.video_ids:
        raise GestureBenchError(f"tuning plan for {plan.task} has no videos")
    videos = [dataset.video(v) for v in sorted(set(plan.video_ids))]
    tasks, full, vocabulary, absent = tuning_vocabulary(dataset, plan.video_ids, plan.gestures)
    if plan.gestures is not None and not len(vocabulary):
        raise GestureBenchError(f"{dataset.name}: none of the tuning gestures "
                                f"{', '.join(plan.gestures)} occurs in {', '.join(tasks)} "
                                f"(their gestures: {', '.join(full.ids)})")

    labels_by_video = {}
    for v in videos:
        labels = dataset.labels(v)
        if len(tasks) > 1:  # remap to the union's label values
            local = dataset.vocabulary(v.task)
            table = np.array([full.index(g) for g in local.ids] + [UNLABELED], dtype=np.int64)
            labels = table[labels]  # UNLABELED (-1) picks the last entry
        labels_by_video[v.id] = labels
    keep = {full.index(g) for g in vocabulary.ids}
    strides = tuple(strides if strides is not None else dataset.default_strides)
    clips = sample_clips(labels_by_video, frames=frames, strides=strides, keep=keep)
    paths = {v.id: v.path for v in videos}
    reader = ClipReader(paths)

    def read_clip(clip: Clip, size: int | None = size) -> np.ndarray:
        return reader(clip.video_id, clip.frames, size)

    meta: dict[str, Any] = {"frames": frames, "strides": list(strides), "size": size,
                            "tasks": tasks, "clips_per_stride":
                            {str(ds): sum(c.stride == ds for c in clips) for ds in strides}}
    if absent:
        meta["absent_gestures"] = absent
    meta["paths"] = {v: str(p) for v, p in paths.items()}  # for encoders that read side files
    return TuningData(dataset=dataset.name, task=plan.task, vocabulary=vocabulary,
                      full_vocabulary=full, clips=clips, label_text=plan.label_text,
                      video_ids=tuple(v.id for v in videos), split_hash=plan.split_hash,
                      read_clip=read_clip, seed=seed, meta=meta)
