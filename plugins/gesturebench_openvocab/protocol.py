"""The ``open-vocabulary`` protocol: no trained part ever sees a label of an unseen gesture.

The encoder is tuned on a gesture subset exactly as under ``zero-shot`` (the same tuning
plan, so the two protocols share their tune stages). Unlike ``zero-shot``, the head then sees
the labels of the subset's gestures only (:attr:`FoldPlan.head_gestures`): the fit stage
treats every other label as unlabeled. The test fold is scored on every gesture of the task,
and its unseen ones (the task's vocabulary minus the subset) are those no trained part saw,
whether or not the encoder tunes; a text-matching head (``text-match``, ``gzsl``) is what can
still name them.

Every gesture is named by its label text here, so label texts that are empty or shared by
two gestures of a task are refused at plan time, in one line naming them; ``shared_texts:
allow`` runs a task whose dataset gives two gestures one text anyway (JIGSAWS' G1 and G14),
the text heads then warning of it.

``gestures: none`` is the fully zero-shot case: nothing is tuned and no head sees a label
(only ``text-match`` can run then). ``gestures: all`` hides nothing (a reference row).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any

from gesturebench.errors import DataError
from gesturebench.interfaces import Dataset, FoldPlan
from gesturebench_protocols.protocols import ZeroShot

from .heads import label_text_problem


class OpenVocabulary(ZeroShot):
    """Tune on a subset (as zero-shot); the head sees only the subset's labels."""

    name = "open-vocabulary"

    def plan(self, dataset: Dataset, *, tasks: Sequence[str], folds: Sequence[str] | None,
             tunes: bool, options: Mapping[str, Any]) -> list[FoldPlan]:
        subset = self.subset(dataset, options)
        plans = []
        for fp in super().plan(dataset, tasks=tasks, folds=folds, tunes=tunes,
                               options=options):
            vocab = dataset.vocabulary(fp.task)
            mode = fp.tuning.label_text if fp.tuning is not None else \
                str(fp.axes.get("label_text", "description"))
            problem = label_text_problem(
                vocab.ids, [g.text(mode) for g in vocab.gestures],
                allow_shared=options.get("shared_texts", "refuse") == "allow")
            if problem:
                raise DataError(f"{self.name}: {dataset.name} {fp.task}: {problem} "
                                f"({mode} texts; shared_texts: allow runs it anyway)"
                                if "share" in problem else
                                f"{self.name}: {dataset.name} {fp.task}: {problem} "
                                f"({mode} texts)")
            task_ids = vocab.ids
            if subset == "all":
                seen: tuple[str, ...] | None = None
                unseen: tuple[str, ...] = ()
            else:
                chosen = set(subset or ())
                seen = tuple(g for g in task_ids if g in chosen)
                unseen = tuple(g for g in task_ids if g not in chosen)
            plans.append(dataclasses.replace(fp, unseen=unseen, head_gestures=seen))
        return plans
