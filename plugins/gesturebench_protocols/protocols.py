"""The paper's three protocols. Each turns a dataset's folds into fold plans.

The tuning set of a fold is the fold's *training users* of the tuning task: the fold's test
users are never seen by the encoder. The paper's code tuned on every task, the test user's
other-task videos included; ``tuning_users: paper`` reproduces that leak on purpose.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from gesturebench.errors import GestureBenchError
from gesturebench.interfaces import Dataset, Fold, FoldPlan, Protocol, TuningPlan
from gesturebench.suite import parse_gestures

TUNING_USERS = ("fold", "paper")
LABEL_TEXTS = ("description", "index")


def _select_folds(dataset: Dataset, task: str, names: Sequence[str] | None) -> list[Fold]:
    folds = dataset.folds(task)
    if names is None:
        return folds
    wanted = set(names)
    return [f for f in folds if f.name in wanted]


def _users(dataset: Dataset, video_ids: Sequence[str]) -> set[str]:
    wanted = set(video_ids)
    return {v.user for v in dataset.videos() if v.id in wanted}


def _tuning_videos(dataset: Dataset, fold: Fold, tune_task: str, tuning_users: str) -> tuple:
    """Videos the encoder may be tuned on for ``fold`` (never a test user's, unless 'paper')."""
    test_users = _users(dataset, fold.test)
    if tuning_users == "paper":
        # The paper's code: every task, minus only the test user's videos of the target task.
        held = set(fold.test)
        return tuple(sorted(v.id for v in dataset.videos() if v.id not in held))
    return tuple(sorted(v.id for v in dataset.videos()
                        if v.task == tune_task and v.user not in test_users))


def _option(options: Mapping[str, Any], key: str, allowed: Sequence[str], default: str) -> str:
    value = options.get(key, default)
    if value not in allowed:
        raise GestureBenchError(f"{key}: {value!r} is not one of {', '.join(allowed)}")
    return value


class _Base(Protocol):
    name = ""
    axes: tuple[str, ...] = ("label_text", "tuning_users")

    def _tuning(self, dataset: Dataset, fold: Fold, tune_task: str, gestures: tuple | None,
                options: Mapping[str, Any]) -> TuningPlan:
        label_text = _option(options, "label_text", LABEL_TEXTS, "description")
        users = _option(options, "tuning_users", TUNING_USERS, "fold")
        return TuningPlan(task=tune_task,
                          video_ids=_tuning_videos(dataset, fold, tune_task, users),
                          gestures=gestures, label_text=label_text,  # type: ignore[arg-type]
                          held_out=fold.test)


class WithinTask(_Base):
    """The encoder is tuned on the fold's training users of the task it is tested on."""

    name = "within-task"

    def plan(self, dataset: Dataset, *, tasks: Sequence[str], folds: Sequence[str] | None,
             tunes: bool, options: Mapping[str, Any]) -> list[FoldPlan]:
        plans = []
        for task in tasks:
            for fold in _select_folds(dataset, task, folds):
                tuning = self._tuning(dataset, fold, task, None, options) if tunes else None
                plans.append(FoldPlan(f"{task}/{fold.name}", task, fold, tuning,
                                      axes=dict(options)))
        return plans


class ZeroShot(_Base):
    """The encoder is tuned on a gesture subset only; the head is trained and tested on all.

    ``gestures: none`` means no tuning at all (the untuned encoder). The gestures of the task
    left out of tuning are recorded as unseen, for the per-unseen-gesture F1@10 tables.
    """

    name = "zero-shot"
    axes = ("gestures", "label_text", "tuning_users")

    def plan(self, dataset: Dataset, *, tasks: Sequence[str], folds: Sequence[str] | None,
             tunes: bool, options: Mapping[str, Any]) -> list[FoldPlan]:
        if "gestures" not in options:
            raise GestureBenchError("zero-shot needs a 'gestures' axis (none, all, G1-G5, ...)")
        subset = parse_gestures(options["gestures"])
        plans = []
        for task in tasks:
            task_ids = dataset.vocabulary(task).ids
            if subset is None or not tunes:
                chosen: tuple[str, ...] | None = None
                seen: tuple[str, ...] = ()
            elif subset == "all":
                chosen, seen = None, task_ids
            else:
                chosen = tuple(g for g in task_ids if g in subset)
                seen = chosen
            unseen = tuple(g for g in task_ids if g not in seen)
            for fold in _select_folds(dataset, task, folds):
                tuning = None
                if tunes and subset is not None:
                    tuning = self._tuning(dataset, fold, task, chosen, options)
                plans.append(FoldPlan(f"{task}/{fold.name}", task, fold, tuning, unseen=unseen,
                                      axes=dict(options)))
        return plans


class CrossTask(_Base):
    """The encoder is tuned on task A (the fold's training users); the head uses task B."""

    name = "cross-task"
    axes = ("source_task", "label_text", "tuning_users")

    def plan(self, dataset: Dataset, *, tasks: Sequence[str], folds: Sequence[str] | None,
             tunes: bool, options: Mapping[str, Any]) -> list[FoldPlan]:
        available = dataset.tasks
        plans = []
        for task in tasks:
            source = options.get("source_task")
            if source is None:
                others = [t for t in available if t != task]
                if not others:
                    raise GestureBenchError(f"cross-task needs a second task besides {task!r}")
                source = others[0]
            if source not in available:
                raise GestureBenchError(f"source_task {source!r} is not a task of this dataset "
                                        f"({', '.join(available)})")
            if source == task:
                raise GestureBenchError(f"source_task equals the evaluation task {task!r}")
            for fold in _select_folds(dataset, task, folds):
                tuning = self._tuning(dataset, fold, source, None, options) if tunes else None
                axes = dict(options, source_task=source)
                plans.append(FoldPlan(f"{task}/{fold.name}", task, fold, tuning, axes=axes))
        return plans
