"""The options (axes) of the built-in protocols, declared for validation.

Every field may appear in an experiment's ``options:`` or, as a list of values, in its
``grid:``; the grid's cartesian product gives the cells.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, field_validator

from gesturebench.options import PluginOptions


class CommonOptions(PluginOptions):
    label_text: Literal["description", "index"] = Field(
        "description", description="tuning texts: gesture descriptions or 'Gesture k' indices")
    tuning_users: Literal["fold", "paper"] = Field(
        "fold", description="fold: no test-user video is tuned on; paper: the code's leak")


class WithinTaskOptions(CommonOptions):
    pass


class ZeroShotOptions(CommonOptions):
    gestures: Any = Field(None, description="none, all, a range (G1-G5) or a list of ids")

    @field_validator("gestures")
    @classmethod
    def _grammar(cls, value: Any) -> Any:
        from gesturebench.suite import parse_gestures

        parse_gestures(value)  # ValueError names the bad item
        return value


class CrossTaskOptions(CommonOptions):
    source_task: str | None = Field(None, description="the task tuned on (default: another)")
