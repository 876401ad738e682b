"""The options (axes) of the built-in protocols, declared for validation.

Every field may appear in an experiment's ``options:`` or, as a list of values, in its
``grid:``; the grid's cartesian product gives the cells.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, field_validator

from gesturebench.options import PluginOptions

from .gestures import check_keep_labels, parse_gestures


class CommonOptions(PluginOptions):
    label_text: Literal["description", "index"] = Field(
        "description", description="tuning texts: gesture descriptions or 'Gesture k' indices")
    tuning_users: Literal["fold", "paper"] = Field(
        "fold", description="fold: no video of a test user (any task) is tuned on; paper: only "
                            "the test user's videos of the evaluated task are left out (the "
                            "code's leak)")
    tuning_tasks: Literal["all", "target"] | list[str] = Field(
        "target", description="tasks pooled for tuning: target (the evaluated task; for "
                              "cross-task the source task), all (every task the dataset has "
                              "on disk, as the paper's code), or a list")


class WithinTaskOptions(CommonOptions):
    pass


class ZeroShotOptions(CommonOptions):
    gestures: Any = Field(None, description="the tuning subset: none (no tuning), all, a "
                                            "range (G1-G5) or a list of ids")
    keep_labels: int | None = Field(None, description="the tuning subset as the paper code's "
                                    "--keep_labels K: label numbers below K, in the dataset's "
                                    "numbering (JIGSAWS: 6 is G1-G5; RARP-45: 3 is Other, G1, G2)")

    @field_validator("gestures")
    @classmethod
    def _grammar(cls, value: Any) -> Any:
        parse_gestures(value)  # ValueError names the bad item
        return value

    @field_validator("keep_labels", mode="before")
    @classmethod
    def _cut_off(cls, value: Any) -> Any:
        return check_keep_labels(value)


class CrossTaskOptions(CommonOptions):
    source_task: str | None = Field(None, description="the task tuned on (default: another)")
