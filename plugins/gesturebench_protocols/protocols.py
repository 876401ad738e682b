"""The paper's three protocols. Each turns a dataset's folds into fold plans.

Who a fold's encoder is tuned on is two choices, ``tuning_tasks`` × ``tuning_users``:

* ``tuning_tasks: target`` (the default) pools the evaluated task only (for cross-task: the
  source task); ``all`` pools every task the dataset has on disk, Needle Passing included when
  a suite evaluates only Knot Tying and Suturing, as the paper's code did (it globbed every
  transcription under the JIGSAWS root); a list names the tasks.
* ``tuning_users: fold`` (the default) drops the fold's test users' videos of *every* pooled
  task: the encoder never sees a test user. ``paper`` drops only the test users' videos of the
  evaluated task (the code's ``list_for_val``), which leaks the test user's other tasks.

A zero-shot subset (``gestures`` or ``keep_labels``) selects frames from the whole pool: it is
never cut down to one task's vocabulary, so Knot Tying's "5 gestures" encoder sees Suturing's
and Needle Passing's G2–G5. A task's unseen gestures are its vocabulary minus the subset.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from typing import Any

from gesturebench.errors import GestureBenchError
from gesturebench.interfaces import Dataset, Fold, FoldPlan, Protocol, TuningPlan, Video
from gesturebench.plugins import did_you_mean

from .gestures import axis_text, check_keep_labels, parse_gestures

TUNING_USERS = ("fold", "paper")
TUNING_TASKS = ("all", "target")
LABEL_TEXTS = ("description", "index")


def _select_folds(dataset: Dataset, task: str, names: Sequence[str] | None) -> list[Fold]:
    folds = dataset.folds(task)
    if names is None:
        return folds
    wanted = set(names)
    return [f for f in folds if f.name in wanted]


def _option(options: Mapping[str, Any], key: str, allowed: Sequence[str], default: str) -> str:
    value = options.get(key, default)
    if value not in allowed:
        raise GestureBenchError(f"{key}: {value!r} is not one of {', '.join(allowed)}")
    return value


def pool_of(dataset: Dataset, tuning_tasks: Any, target: str) -> list[Video]:
    """The videos of the tasks that ``tuning_tasks`` pools (before the users rule)."""
    if tuning_tasks == "target":
        return [v for v in dataset.videos() if v.task == target]
    if tuning_tasks == "all":
        return dataset.pool_videos()
    if isinstance(tuning_tasks, str) or not isinstance(tuning_tasks, Sequence):
        raise GestureBenchError(f"tuning_tasks: {tuning_tasks!r} is not all, target or a "
                                "list of tasks")
    if set(tuning_tasks) <= set(dataset.tasks):  # served tasks only: no need to read the pool
        return [v for v in dataset.videos() if v.task in set(tuning_tasks)]
    pool = dataset.pool_videos()
    on_disk = sorted({v.task for v in pool})
    unknown = [t for t in tuning_tasks if t not in on_disk]
    if unknown:
        raise GestureBenchError(f"tuning_tasks: no task {unknown[0]!r} in the dataset"
                                f"{did_you_mean(unknown[0], on_disk)}; tasks: "
                                f"{', '.join(on_disk)}")
    return [v for v in pool if v.task in set(tuning_tasks)]


def tuning_videos(dataset: Dataset, fold: Fold, target: str, tuning_tasks: Any,
                  tuning_users: str) -> tuple[str, ...]:
    """The videos a fold's encoder may be tuned on, under the two rules (module docstring).

    ``target`` is the task the head is evaluated on; under ``fold`` its test users' videos of
    every pooled task are dropped, under ``paper`` only the fold's test videos (which are the
    test users' videos of ``target``).
    """
    pool = pool_of(dataset, tuning_tasks, target)
    held = set(fold.test)
    if tuning_users == "paper":
        return tuple(sorted(v.id for v in pool if v.id not in held))
    test_users = {v.user for v in dataset.videos() if v.id in held}
    return tuple(sorted(v.id for v in pool if v.user not in test_users and v.id not in held))


_GESTURE_NUMBER = re.compile(r"G(\d+)")


def outside_label_space(subset: Sequence[str], known: Sequence[str]) -> list[str]:
    """The gestures of ``subset`` that cannot be the dataset's: past its lowest or highest
    number (``G16`` on JIGSAWS's G1-G15), or unlike its ids. A gap inside the numbering
    (JIGSAWS's rare G7, absent from some trees) is no typo: a range may span it."""
    numbers = [int(m.group(1)) for g in known if (m := _GESTURE_NUMBER.fullmatch(g))]
    out = []
    for g in subset:
        m = _GESTURE_NUMBER.fullmatch(g)
        if g not in known and (m is None or not numbers
                               or not min(numbers) <= int(m.group(1)) <= max(numbers)):
            out.append(g)
    return out


def pool_gestures(dataset: Dataset, video_ids: Sequence[str]) -> list[str]:
    """Gesture ids that occur in the tasks of ``video_ids`` (their vocabularies' union)."""
    tasks = sorted({dataset.video(v).task for v in video_ids})
    ids: dict[str, None] = {}
    for task in tasks:
        ids.update(dict.fromkeys(dataset.vocabulary(task).ids))
    return list(ids)


def normalise_axes(options: Mapping[str, Any]) -> dict[str, Any]:
    """A cell's axes as JSON: a gesture subset as its list of ids (``G1-G5`` → 5 ids)."""
    out = dict(options)
    if "gestures" in out:
        g = parse_gestures(out["gestures"])
        out["gestures"] = list(g) if isinstance(g, tuple) else g
    if isinstance(out.get("tuning_tasks"), tuple):
        out["tuning_tasks"] = list(out["tuning_tasks"])
    return out


class _Base(Protocol):
    name = ""
    axes: tuple[str, ...] = ("label_text", "tuning_users", "tuning_tasks")

    def axis_text(self, axis: str, value: Any) -> str:
        return axis_text(axis, value)

    def _tuning(self, dataset: Dataset, fold: Fold, tune_task: str, gestures: tuple | None,
                options: Mapping[str, Any], *, target: str | None = None) -> TuningPlan:
        label_text = _option(options, "label_text", LABEL_TEXTS, "description")
        users = _option(options, "tuning_users", TUNING_USERS, "fold")
        videos = tuning_videos(dataset, fold, target or tune_task,
                               self._tasks_rule(options, tune_task), users)
        if not videos:
            raise GestureBenchError(f"{self.name}: fold {fold.name} of {fold.task} leaves no "
                                    "video to tune on")
        return TuningPlan(task=tune_task, video_ids=videos, gestures=gestures,
                          label_text=label_text,  # type: ignore[arg-type]
                          held_out=fold.test)

    def _tasks_rule(self, options: Mapping[str, Any], tune_task: str) -> Any:
        return options.get("tuning_tasks", "target")


class WithinTask(_Base):
    """The encoder is tuned on the fold's training users of the task it is tested on (and,
    with ``tuning_tasks: all``, of every other task on disk)."""

    name = "within-task"

    def plan(self, dataset: Dataset, *, tasks: Sequence[str], folds: Sequence[str] | None,
             tunes: bool, options: Mapping[str, Any]) -> list[FoldPlan]:
        plans = []
        axes = normalise_axes(options)
        for task in tasks:
            for fold in _select_folds(dataset, task, folds):
                tuning = self._tuning(dataset, fold, task, None, options) if tunes else None
                plans.append(FoldPlan(f"{task}/{fold.name}", task, fold, tuning,
                                      axes=dict(axes)))
        return plans


class ZeroShot(_Base):
    """The encoder is tuned on a gesture subset only; the head is trained and tested on all.

    ``gestures: none`` means no tuning at all (the untuned encoder). The subset selects
    frames from the whole tuning pool (unlabeled frames are always kept); the gestures of the
    evaluated task outside it are its unseen ones, for the per-unseen-gesture tables.
    """

    name = "zero-shot"
    axes = ("gestures", "keep_labels", "label_text", "tuning_users", "tuning_tasks")

    def subset(self, dataset: Dataset, options: Mapping[str, Any]
               ) -> tuple[str, ...] | str | None:
        """None (untuned), "all", or the subset's gesture ids, from either axis."""
        has_gestures, has_cut = "gestures" in options, options.get("keep_labels") is not None
        if has_gestures and has_cut:
            raise GestureBenchError("zero-shot: give the subset as gestures or as keep_labels, "
                                    "not both")
        if has_cut:
            try:
                k = check_keep_labels(options["keep_labels"])
            except ValueError as exc:
                raise GestureBenchError(str(exc)) from None
            try:
                return dataset.keep_labels(int(k))  # type: ignore[arg-type]
            except NotImplementedError as exc:
                raise GestureBenchError(f"zero-shot: {exc}; write the subset as gestures "
                                        "(G1-G5, ...)") from None
        if not has_gestures:
            raise GestureBenchError("zero-shot needs a 'gestures' axis (none, all, G1-G5, ...) "
                                    "or a 'keep_labels' one")
        try:
            return parse_gestures(options["gestures"])
        except ValueError as exc:
            raise GestureBenchError(str(exc)) from None

    def plan(self, dataset: Dataset, *, tasks: Sequence[str], folds: Sequence[str] | None,
             tunes: bool, options: Mapping[str, Any]) -> list[FoldPlan]:
        subset = self.subset(dataset, options)
        if isinstance(subset, tuple):
            known = dataset.full_vocabulary().ids
            foreign = outside_label_space(subset, known)
            if foreign:  # G1-G50 for G1-G5 would tune on every gesture, silently
                raise GestureBenchError(
                    f"zero-shot: gestures {options.get('gestures')!r} names "
                    f"{', '.join(foreign[:3])}{', ...' if len(foreign) > 3 else ''} "
                    f"({len(foreign)} in all), outside this dataset's gestures: "
                    f"{', '.join(known)}")
        axes = normalise_axes(options)
        if options.get("keep_labels") is not None and isinstance(subset, tuple):
            axes["gestures"] = list(subset)  # what the cut-off means on this dataset
        plans = []
        for task in tasks:
            task_ids = dataset.vocabulary(task).ids
            if subset is None or not tunes:
                unseen: tuple[str, ...] = task_ids
            elif subset == "all":
                unseen = ()
            else:
                unseen = tuple(g for g in task_ids if g not in subset)
            for fold in _select_folds(dataset, task, folds):
                tuning = None
                if tunes and subset is not None:
                    tuning = self._tuning(dataset, fold, task, None, options)
                    if subset != "all":
                        # What the subset selects from this pool (never from one task only):
                        # gestures no pooled task has would select nothing, so two subsets
                        # that select the same frames plan the same tune stage.
                        occurring = set(pool_gestures(dataset, tuning.video_ids))
                        chosen = tuple(g for g in subset if g in occurring)
                        if not chosen:
                            raise GestureBenchError(
                                f"zero-shot: none of {', '.join(subset)} occurs in the tuning "
                                f"pool of {task} (tuning_tasks: "
                                f"{options.get('tuning_tasks', 'target')})")
                        tuning = TuningPlan(tuning.task, tuning.video_ids, chosen,
                                            tuning.label_text, tuning.held_out)
                plans.append(FoldPlan(f"{task}/{fold.name}", task, fold, tuning, unseen=unseen,
                                      axes=dict(axes)))
        return plans


class CrossTask(_Base):
    """The encoder is tuned on task A (the fold's training users); the head uses task B.

    Tuning stays on the source task alone: ``tuning_tasks`` may only be ``target`` (the
    source) or name the source task, since pooling every task would tune on B too.
    """

    name = "cross-task"
    axes = ("source_task", "label_text", "tuning_users", "tuning_tasks")

    def _tasks_rule(self, options: Mapping[str, Any], tune_task: str) -> Any:
        rule = options.get("tuning_tasks", "target")
        if rule == "target" or (isinstance(rule, Sequence) and not isinstance(rule, str)
                                and list(rule) == [tune_task]):
            return [tune_task]
        raise GestureBenchError(f"cross-task tunes on the source task ({tune_task}) only; "
                                f"tuning_tasks: {rule!r} would pool other tasks (use target)")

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
                tuning = (self._tuning(dataset, fold, source, None, options, target=task)
                          if tunes else None)
                axes = dict(normalise_axes(options), source_task=source)
                plans.append(FoldPlan(f"{task}/{fold.name}", task, fold, tuning, axes=axes))
        return plans
