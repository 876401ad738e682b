"""What the synthetic generator can write, and the checked parameters of one tree.

Apart from the generator (which needs OpenCV), so that the ``synthetic`` dataset's options
model can refuse a task, user count or codec the generator cannot make, at the suite's line,
before any work.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

from gesturebench.errors import GestureBenchError
from gesturebench.plugins import did_you_mean

#: bump when the generated videos or transcriptions change for the same parameters
GENERATOR_VERSION = "synth-v3"  # v2: kinematics files; v3: depth and tissue tension
USER_LETTERS = "BCDEFGHIJKLMNOPQRSTUVWXYZ"  # JIGSAWS users are B–I; A is unused there too
CODECS = ("MJPG", "XVID")
MAX_SECONDS = 3600.0  #: an hour per video: longer is a typo (or .inf), not a test tree
MAX_SIDE = 4096  #: pixels per frame side

#: the gestures each task's grammar uses (every one appears in every generated video)
GRAMMARS: dict[str, tuple[str, ...]] = {
    "Suturing": ("G1", "G2", "G3", "G4", "G5", "G6", "G8", "G9", "G10", "G11"),
    "Knot_Tying": ("G1", "G11", "G12", "G13", "G14", "G15"),
    "Needle_Passing": ("G1", "G2", "G3", "G4", "G5", "G6", "G8", "G11"),
}


@dataclass(frozen=True)
class SynthParams:
    """Everything that determines the generated files (it keys the cache entry)."""

    seed: int = 0
    users: int = 8
    tasks: tuple[str, ...] = ("Suturing", "Knot_Tying")
    trials: int = 3
    min_seconds: float = 20.0
    max_seconds: float = 40.0
    fps: float = 10.0
    width: int = 160
    height: int = 120
    codec: str = "MJPG"

    def __post_init__(self) -> None:
        object.__setattr__(self, "tasks", tuple(self.tasks))
        if not 1 <= self.users <= len(USER_LETTERS):
            raise GestureBenchError(f"synth: users must be 1..{len(USER_LETTERS)}, got "
                                    f"{self.users}")
        for task in self.tasks:
            if task not in GRAMMARS:
                raise GestureBenchError(f"synth: unknown task {task!r}"
                                        f"{did_you_mean(task, list(GRAMMARS))}; known: "
                                        f"{', '.join(GRAMMARS)}")
        if not self.tasks or len(set(self.tasks)) != len(self.tasks):
            raise GestureBenchError(f"synth: tasks must be distinct and non-empty, got "
                                    f"{list(self.tasks)}")
        if not 1 <= self.trials <= 999:
            raise GestureBenchError(f"synth: trials must be 1..999, got {self.trials}")
        if not 0 < self.min_seconds <= self.max_seconds <= MAX_SECONDS:  # nan fails too
            raise GestureBenchError(f"synth: need 0 < min_seconds <= max_seconds <= "
                                    f"{MAX_SECONDS}, got {self.min_seconds}, {self.max_seconds}")
        if not 1 <= self.fps <= 120:
            raise GestureBenchError(f"synth: fps must be 1..120, got {self.fps}")
        if not (32 <= self.width <= MAX_SIDE and 24 <= self.height <= MAX_SIDE):
            raise GestureBenchError(f"synth: frames must be 32x24 to {MAX_SIDE}x{MAX_SIDE}, got "
                                    f"{self.width}x{self.height}")
        if self.codec not in CODECS:
            raise GestureBenchError(f"synth: codec must be one of {', '.join(CODECS)}, got "
                                    f"{self.codec!r}")

    @property
    def user_letters(self) -> str:
        return USER_LETTERS[: self.users]

    def to_json(self) -> dict[str, Any]:
        doc = asdict(self)
        doc["tasks"] = list(self.tasks)
        doc["generator"] = GENERATOR_VERSION
        return doc
