"""``user-halves``: the users of a task, sorted, split in two; fold ``first-half`` tests the
first half and trains on the second, fold ``second-half`` the other way round.

The folds are the protocol's own, so it names them in ``fold_names``: a suite's
``folds: [first-half]`` selects one, and ``gesturebench validate`` checks the names.
"""

from collections.abc import Sequence

from gesturebench.errors import GestureBenchError
from gesturebench.interfaces import (
    Dataset,
    Fold,
    FoldPlan,
    Protocol,
    ProtocolOptions,
    TuningPlan,
)

FOLDS = ("first-half", "second-half")


class UserHalves(Protocol):
    name = "user-halves"

    def fold_names(self, dataset: Dataset, task: str) -> list[str]:
        return list(FOLDS)

    def plan(self, dataset: Dataset, *, tasks: Sequence[str], folds: Sequence[str] | None,
             tunes: bool, options: ProtocolOptions) -> list[FoldPlan]:
        settings = options.model  # UserHalvesOptions, every default filled in
        plans = []
        for task in tasks:
            for fold in self.halves(dataset, task):
                if folds is not None and fold.name not in folds:
                    continue
                tuning = None
                if tunes and settings.tune_on == "train":
                    tuning = TuningPlan(task, fold.train, None,
                                        label_text=settings.label_text, held_out=fold.test)
                plans.append(FoldPlan(f"{task}/{fold.name}", task, fold, tuning,
                                      axes=dict(options)))  # the axes the suite set
        return plans

    def halves(self, dataset: Dataset, task: str) -> list[Fold]:
        videos = [v for v in dataset.videos() if v.task == task]
        users = sorted({v.user for v in videos})
        if len(users) < 2:
            raise GestureBenchError(f"user-halves: task {task} has {len(users)} user(s); "
                                    "it needs two or more")
        first = set(users[:len(users) // 2])
        a = tuple(v.id for v in videos if v.user in first)
        b = tuple(v.id for v in videos if v.user not in first)
        return [Fold(FOLDS[0], task, train=b, test=a, scheme="user-halves"),
                Fold(FOLDS[1], task, train=a, test=b, scheme="user-halves")]
