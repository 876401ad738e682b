"""Encoders and heads with an author's mistake in them (see ``gbfix_mistakes``)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from gbfix_objects import CentroidHead, FixtureEncoder

from gesturebench.errors import GestureBenchError
from gesturebench.interfaces import Encoder, EncoderSpec, Head


class NoConfigEncoder(Encoder):
    """Everything but ``config()``: the class cannot be instantiated."""

    def __init__(self) -> None:
        self.spec = EncoderSpec(name="no-config", feature_dim=2, input_size=8,
                                mean=(0.5, 0.5, 0.5), std=(0.25, 0.25, 0.25), weights="none")

    def encode(self, batch: torch.Tensor) -> torch.Tensor:
        return batch.flatten(1)[:, :2]


class PickyEncoder(FixtureEncoder):
    """Rejects ``bins`` outside 3..8 when built, a check its options model does not make."""

    def __init__(self, bins: int = 4, **options: Any) -> None:
        if not 3 <= bins <= 8:
            raise GestureBenchError(f"bins must be between 3 and 8, got {bins}")
        super().__init__(**options)
        self.bins = bins

    def config(self) -> dict[str, Any]:
        return {**super().config(), "bins": self.bins}


class NoLoadHead(Head):
    """Everything but ``load()``: the class cannot be instantiated."""

    def __init__(self, in_dim: int, num_classes: int) -> None:
        self.num_classes = num_classes

    def fit(self, features: Sequence[np.ndarray], labels: Sequence[np.ndarray], *,
            seed: int = 0, device: str = "cpu", progress: Any = None) -> dict[str, Any]:
        return {}

    def predict(self, features: Sequence[np.ndarray], *, device: str = "cpu") -> list[np.ndarray]:
        return [np.zeros(len(f), dtype=np.int64) for f in features]

    def save(self, path: Path) -> None:
        Path(path).write_bytes(b"")


class PickyHead(CentroidHead):
    """Rejects a negative ``jitter`` when built, a check its options model does not make."""

    def __init__(self, in_dim: int, num_classes: int, jitter: float = 0.05) -> None:
        if jitter < 0:
            raise GestureBenchError(f"jitter must be >= 0, got {jitter}")
        super().__init__(in_dim, num_classes, jitter)
