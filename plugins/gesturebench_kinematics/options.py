"""The options of ``jigsaws-kinematics``, declared for validation (no numpy, no torch here)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Literal

from pydantic import Field, field_validator

from gesturebench.options import PluginOptions

from .columns import GROUPS


class KinematicsOptions(PluginOptions):
    groups: list[str] = Field(["all"], description="column groups: all, mtm, psm, "
                              "{mtm,psm}_{position,rotation,velocity,gripper}")
    standardise: Literal["train", "none"] = Field(
        "train", description="train: z-score with the fold's training users' statistics "
        "(a per-fold tune stage); none: raw values")
    root: str | None = Field(None, description="the JIGSAWS root holding <Task>/kinematics/"
                             "AllGestures/; default: next to each video (either way each file "
                             "read keys the cache by its content)")
    tolerance: int = Field(5, ge=0, description="frames the kinematics may fall short of a "
                           "video (the last row is repeated, with a warning); more is an error")

    @field_validator("groups")
    @classmethod
    def _known(cls, value: list[str]) -> list[str]:
        unknown = [g for g in value if g not in GROUPS]
        if unknown or not value:
            raise ValueError(f"unknown column group {unknown[0]!r}; known: "
                             f"{', '.join(GROUPS)}" if unknown else "name at least one group")
        return value


def tuning_mode(options: Mapping[str, Any]) -> str:
    """``standardise`` (a per-fold tune stage) unless ``standardise: none``."""
    return "none" if options.get("standardise", "train") == "none" else "standardise"
