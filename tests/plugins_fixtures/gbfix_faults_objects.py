"""The objects behind ``gbfix_faults``: they import torch, so the hooks name them lazily."""

from __future__ import annotations

import io
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from gesturebench.interfaces import Encoder, EncoderSpec, Head


class PoolEncoder(Encoder):
    """Each frame averaged to 2x2 per channel: 12 features, no weights, deterministic."""

    def __init__(self, input_size: int = 8, weights: str = "none") -> None:
        self.spec = EncoderSpec(name="fault-encoder", feature_dim=12, input_size=input_size,
                                mean=(0.0, 0.0, 0.0), std=(1.0, 1.0, 1.0), weights="none",
                                frames_per_clip=1)
        self._module = torch.nn.Sequential(torch.nn.AdaptiveAvgPool2d(2), torch.nn.Flatten())

    @property
    def module(self) -> torch.nn.Module:
        return self._module

    def encode(self, batch: torch.Tensor) -> torch.Tensor:
        return self._module(batch)

    def config(self) -> dict[str, Any]:
        return {"input_size": self.spec.input_size}


class FaultHead(Head):
    """Nearest class mean; ``fail`` makes ``fit`` raise (a bug, or an OSError)."""

    def __init__(self, in_dim: int, num_classes: int, fail: str = "none") -> None:
        self.in_dim, self.num_classes, self.fail = in_dim, num_classes, fail
        self.means = np.zeros((num_classes, in_dim), dtype=np.float32)

    def fit(self, features: Sequence[np.ndarray], labels: Sequence[np.ndarray], *,
            seed: int = 0, device: str = "cpu", progress: Any = None) -> dict[str, Any]:
        if self.fail == "fit":
            raise RuntimeError("the head blew up")  # FAULT-LINE
        if self.fail == "exit":
            sys.exit(3)  # FAULT-EXIT
        if self.fail == "oserror" or os.environ.get("GBFIX_HEAD_FAILS"):  # a passing fault
            raise PermissionError(13, "Permission denied", "/nowhere/head-scratch")
        x, y = np.concatenate(features), np.concatenate(labels)
        for c in range(self.num_classes):
            if (y == c).any():
                self.means[c] = x[y == c].mean(0)
        return {"frames": int(len(y))}

    def predict(self, features: Sequence[np.ndarray], *, device: str = "cpu") -> list[np.ndarray]:
        return [((f[:, None, :] - self.means[None]) ** 2).sum(-1).argmin(1).astype(np.int64)
                for f in features]

    def save(self, path: Path) -> None:
        buffer = io.BytesIO()
        np.save(buffer, self.means)
        Path(path).write_bytes(buffer.getvalue())

    def load(self, path: Path) -> None:
        self.means = np.load(io.BytesIO(Path(path).read_bytes()))

    def config(self) -> dict[str, Any]:
        return {"in_dim": self.in_dim, "num_classes": self.num_classes, "fail": self.fail}


def open_fault_dataset(root: str | None = None, fail: str = "bug", **_: Any) -> Any:
    """Opening fails the way ``fail`` says: a plugin bug, or a problem of the user's machine."""
    if fail == "bug":
        return {}["videos"]  # FAULT-BUG
    if fail == "permission":
        raise PermissionError(13, "Permission denied", str(root))  # FAULT-PERMISSION
    if fail == "module":
        import gbfix_no_such_package  # type: ignore[import-not-found]  # noqa: F401 FAULT-MODULE
    raise UnicodeDecodeError("utf-8", b"caf\xe9", 3, 4, "invalid continuation byte")
