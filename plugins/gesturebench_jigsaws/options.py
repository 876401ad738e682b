"""The options of the built-in datasets, declared for validation (no OpenCV, no torch here)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator, model_validator

from gesturebench.errors import GestureBenchError
from gesturebench.options import PluginOptions
from gesturebench.plugins import did_you_mean

from .base import as_name_list
from .layouts import JIGSAWS_TASKS
from .synth_params import SynthParams

Names = list[str] | str | None


class _Common(PluginOptions):
    root: str | None = Field(None, description="the dataset's folder (auto: generated)")
    unlabeled: Literal["drop", "class"] = Field(
        "drop", description="frames no label covers: dropped (the paper) or one extra class")
    tolerance: int = Field(5, ge=0, description="frames a label file may overrun its video "
                           "(clamped, with a warning)")
    cache_root: str | None = Field(None, description="where frame counts are cached (default: the gesturebench cache)")


G14Text = Literal["jigsaws", "paper"]
G14_DESCRIPTION = ("jigsaws: G14 is 'reaching for suture with right hand'; paper: Table 6's "
                   "copy of G1's text")


class JigsawsOptions(_Common):
    tasks: Names = Field(None, description="Suturing, Knot_Tying, Needle_Passing (all present)")
    capture: Literal[1, 2] = Field(1, description="camera: 1 (left) or 2 (right)")
    g14_text: G14Text = Field("jigsaws", description=G14_DESCRIPTION)

    @field_validator("tasks")
    @classmethod
    def _jigsaws_tasks(cls, v: Names) -> Names:
        for task in as_name_list(v) or ():
            if task not in JIGSAWS_TASKS:
                raise ValueError(f"unknown task {task!r}{did_you_mean(task, list(JIGSAWS_TASKS))}"
                                 f"; JIGSAWS has {', '.join(JIGSAWS_TASKS)}")
        return v


class Rarp45Options(_Common):
    test_videos: Names = Field(None, description="an explicit test split (default: RARP-45_test)")


class SyntheticOptions(_Common):
    root: str | None = Field("auto", description="auto: generate once into the cache")
    tasks: Names = Field(None, description="tasks to generate and serve")
    extra_tasks: Names = Field(None, description="tasks also generated, but read only for "
                               "tuning pools (tuning_tasks: all)")
    seed: int = Field(0, description="seed of the generator")
    users: int = Field(8, ge=1, description="users (B, C, ...)")
    trials: int = Field(3, ge=1, description="trials per user and task")
    min_seconds: float = Field(20.0, gt=0, description="shortest video")
    max_seconds: float = Field(40.0, gt=0, description="longest video")
    fps: float = Field(10.0, gt=0, description="frames per second")
    width: int = Field(160, ge=16, description="frame width")
    height: int = Field(120, ge=16, description="frame height")
    codec: str = Field("MJPG", description="FOURCC of the written videos")
    capture: Literal[1, 2] = Field(1, description="camera the loader reads")
    g14_text: G14Text = Field("jigsaws", description=G14_DESCRIPTION)
    progress: bool = Field(False, description="show generation progress")

    @model_validator(mode="after")
    def _generator_can_make_it(self) -> SyntheticOptions:
        """The generator's own checks (tasks it has a grammar for, at most 25 users, its
        codecs, ...), so that a suite learns of them at its line, not when data is made."""
        if self.min_seconds > self.max_seconds:
            raise ValueError(f"min_seconds ({self.min_seconds:g}) is over max_seconds "
                             f"({self.max_seconds:g}): the shortest video cannot be longer "
                             "than the longest")
        served = as_name_list(self.tasks) or list(SynthParams.tasks)
        extra = [t for t in as_name_list(self.extra_tasks) or () if t not in served]
        try:
            SynthParams(seed=self.seed, users=self.users, tasks=(*served, *extra),
                        trials=self.trials, min_seconds=self.min_seconds,
                        max_seconds=self.max_seconds, fps=self.fps, width=self.width,
                        height=self.height, codec=self.codec)
        except GestureBenchError as exc:
            raise ValueError(str(exc).removeprefix("synth: ")) from None
        return self
