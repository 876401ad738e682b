"""What every built-in head shares: options, the training loop, prediction, checkpoints.

A concrete head is a ``torch.nn.Module`` that builds its layers in :meth:`TemporalHead.build`
and maps ``(B, D, T)`` features (plus an optional ``(B, 1, T)`` mask) to stacked stage logits
``(S, B, C, T)``. Training follows the paper's code (notes §2): Adam, a fixed number of epochs,
the last epoch's model, batch size 1 by default, a fresh shuffle each epoch. Unlike the
reference, a fold's features are converted once and held in memory (on the GPU when training
there) instead of being reloaded from disk at every step.
"""

from __future__ import annotations

import contextlib
import io
import math
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch
from torch import nn

from gesturebench.cache import atomic_write_bytes
from gesturebench.device import resolve_precision
from gesturebench.errors import DataError, GestureBenchError
from gesturebench.interfaces import Head, iter_batches
from gesturebench.plugins import unknown_message

from .kernels import KERNELS, numerics
from .loss import segmentation_loss
from .optim import flat_adam

#: Options every head understands, with their defaults (notes §2).
TRAINING_DEFAULTS: dict[str, Any] = {
    "epochs": 100,
    "lr": 5e-4,
    "weight_decay": 0.0,
    "batch_size": 1,
    "sample_rate": 1,
    "lambda_smooth": 0.15,
    "clamp": 16.0,
    "precision": "fp32",  # or "bf16": autocast the forward pass (not the paper's setting)
    # how the temporal layers compute: "fused" (kernels.py: the compiled layer where it builds,
    # else a GEMM library per CPU; "fused-native", "fused-mkl" and "fused-onednn" force one)
    # or "reference" (nn.Conv1d)
    "kernels": "fused",
}
PRECISIONS = ("fp32", "bf16")
#: options that take one of a few names
CHOICES: dict[str, tuple[str, ...]] = {"precision": PRECISIONS, "kernels": KERNELS}
#: Options that must be positive integers.
POSITIVE_INTS = frozenset({"epochs", "batch_size", "sample_rate", "num_layers_pg",
                           "num_layers_r", "num_layers", "num_stages", "num_f_maps"})


class TemporalHead(nn.Module, Head):
    """A trainable per-frame classifier over a video's feature sequence."""

    #: registered name, e.g. ``mstcn++``
    name: ClassVar[str] = ""
    #: architecture options and their defaults (training options come from TRAINING_DEFAULTS)
    ARCH_DEFAULTS: ClassVar[dict[str, Any]] = {}
    #: training defaults this head changes
    TRAINING_OVERRIDES: ClassVar[dict[str, Any]] = {}

    def __init__(self, in_dim: int, num_classes: int, **options: Any) -> None:
        nn.Module.__init__(self)
        self._config = self._resolve(in_dim, num_classes, options)
        self.in_dim, self.num_classes = int(in_dim), int(num_classes)
        # A fixed seed, so that building a head neither depends on nor disturbs the caller's
        # RNG; fit() re-initialises from its own seed anyway.
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(0)
            self.build()

    # ---- what a concrete head provides ----------------------------------------------------

    def build(self) -> None:
        """Create the layers from ``self._config``."""
        raise NotImplementedError

    def forward(self, x: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        """``(B, D, T)`` features → ``(S, B, C, T)`` logits of every stage."""
        raise NotImplementedError

    # ---- options --------------------------------------------------------------------------

    @classmethod
    def defaults(cls) -> dict[str, Any]:
        return {**cls.ARCH_DEFAULTS, **TRAINING_DEFAULTS, **cls.TRAINING_OVERRIDES}

    @classmethod
    def _resolve(cls, in_dim: Any, num_classes: Any, options: dict[str, Any]) -> dict[str, Any]:
        defaults = cls.defaults()
        for key in options:
            if key not in defaults:
                raise GestureBenchError(unknown_message(f"{cls.name} option", key,
                                                        sorted(defaults)))
        config: dict[str, Any] = {"head": cls.name,
                                  "in_dim": _positive_int(cls.name, "in_dim", in_dim),
                                  "num_classes": _positive_int(cls.name, "num_classes",
                                                               num_classes)}
        for key, default in defaults.items():
            config[key] = _check_option(cls.name, key, options.get(key, default), default)
        return config

    # ---- training -------------------------------------------------------------------------

    def reset_parameters(self) -> None:
        """Re-draw every layer's initial weights from the global RNG (PyTorch defaults)."""
        for module in self.modules():
            if module is not self and hasattr(module, "reset_parameters"):
                module.reset_parameters()

    def fit(self, features: Sequence[np.ndarray], labels: Sequence[np.ndarray], *,
            seed: int = 0, device: str = "cpu", progress: Any = None) -> dict[str, Any]:
        """Train from a seed-determined initialisation for ``epochs`` epochs; keep the last.

        ``features[i]`` is ``(T_i, in_dim)``, ``labels[i]`` is ``(T_i,)`` in
        ``0..num_classes-1`` (the caller has already dropped or mapped unlabeled frames).
        """
        cfg = self._config
        dev = torch.device(device)
        videos = self._training_tensors(features, labels, dev)
        started = time.perf_counter()
        losses: list[float] = []
        steps = 0
        cuda = [dev.index or 0] if dev.type == "cuda" else []
        with torch.random.fork_rng(devices=cuda):
            torch.manual_seed(seed)
            self.reset_parameters()
            self.to(dev)
            self.train()
            order_rng = torch.Generator().manual_seed(seed)
            task = (progress.add_task(f"fit {self.name}", total=cfg["epochs"])
                    if progress is not None else None)
            with flat_adam(self, lr=cfg["lr"], weight_decay=cfg["weight_decay"]) as optimiser:
                for _ in range(cfg["epochs"]):
                    order = torch.randperm(len(videos), generator=order_rng).tolist()
                    total = torch.zeros((), device=dev)
                    for batch in iter_batches(order, cfg["batch_size"]):
                        x, y, mask = collate([videos[i] for i in batch])
                        loss = self.loss(self.run(x, mask), y, mask)
                        optimiser.zero_grad()
                        loss.backward()
                        optimiser.step()
                        total += loss.detach()
                        steps += 1
                    n_batches = math.ceil(len(videos) / cfg["batch_size"])
                    losses.append(float(total) / n_batches)
                    if task is not None:
                        progress.update(task, advance=1,
                                        description=f"fit {self.name} loss {losses[-1]:.3f}")
        self.eval()
        return {"epochs": cfg["epochs"], "steps": steps, "loss": losses,
                "videos": len(videos), "frames": int(sum(len(v[1]) for v in videos)),
                "seconds": time.perf_counter() - started, "device": str(dev),
                "numerics": numerics(cfg["kernels"], cfg["precision"], dev,
                                     cfg.get("num_f_maps", 0))}

    def loss(self, logits: torch.Tensor, targets: torch.Tensor,
             mask: torch.Tensor | None) -> torch.Tensor:
        return segmentation_loss(logits, targets, None if mask is None else mask[:, 0],
                                 lambda_smooth=self._config["lambda_smooth"],
                                 clamp=self._config["clamp"])

    def run(self, x: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
        """The forward pass under the configured precision."""
        with self._autocast(x.device):
            return self(x, mask)

    def _autocast(self, device: torch.device) -> contextlib.AbstractContextManager[Any]:
        if self._config["precision"] == "bf16":
            resolve_precision(str(device), "bf16", "training")  # refused where it is wrong
            return torch.autocast(device.type, dtype=torch.bfloat16)
        return contextlib.nullcontext()

    def _training_tensors(self, features: Sequence[np.ndarray], labels: Sequence[np.ndarray],
                          dev: torch.device) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """Each video once as ``((D, T/k) float32, (T/k,) int64)`` tensors on ``dev``."""
        if len(features) != len(labels):
            raise DataError(f"{self.name}: {len(features)} feature arrays for "
                            f"{len(labels)} label arrays")
        if not features:
            raise DataError(f"{self.name}: no training videos")
        rate = self._config["sample_rate"]
        videos = []
        for i, (f, y) in enumerate(zip(features, labels, strict=True)):
            f = self._check_features(f, i)
            y = np.asarray(y)
            if y.shape != (f.shape[0],):
                raise DataError(f"{self.name}: video {i}: labels of shape {y.shape} for "
                                f"{f.shape[0]} feature frames")
            if f.shape[0] == 0:
                raise DataError(f"{self.name}: video {i} has no frames")
            if y.min() < 0 or y.max() >= self.num_classes:
                raise DataError(f"{self.name}: video {i}: labels must be in "
                                f"0..{self.num_classes - 1}, found {y.min()}..{y.max()}")
            videos.append((_to_tensor(f[::rate], dev),
                           torch.from_numpy(y[::rate].astype(np.int64)).to(dev)))
        return videos

    def _check_features(self, f: np.ndarray, i: int) -> np.ndarray:
        f = np.asarray(f)
        if f.ndim != 2 or f.shape[1] != self.in_dim:
            raise DataError(f"{self.name}: video {i}: features must be (T, {self.in_dim}), "
                            f"got {f.shape}")
        return f

    # ---- prediction -----------------------------------------------------------------------

    @torch.inference_mode()
    def predict(self, features: Sequence[np.ndarray], *, device: str = "cpu"
                ) -> list[np.ndarray]:
        """Last-stage argmax per frame at the input rate (each prediction at
        ``sample_rate`` is repeated, then cut to the video's length)."""
        dev = torch.device(device)
        self.to(dev)
        self.eval()
        rate = self._config["sample_rate"]
        out = []
        for i, f in enumerate(features):
            f = self._check_features(f, i)
            n = f.shape[0]
            if n == 0:
                out.append(np.zeros(0, dtype=np.int64))
                continue
            logits = self.run(_to_tensor(f[::rate], dev)[None], None)[-1, 0]
            pred = logits.argmax(dim=0).repeat_interleave(rate)[:n]
            out.append(pred.cpu().numpy().astype(np.int64))
        return out

    # ---- checkpoints ----------------------------------------------------------------------

    def save(self, path: Path) -> None:
        buffer = io.BytesIO()
        state = {k: v.detach().cpu() for k, v in self.state_dict().items()}
        torch.save({"config": self._config, "state_dict": state}, buffer)
        atomic_write_bytes(Path(path), buffer.getvalue())

    def load(self, path: Path) -> None:
        path = Path(path)
        try:
            saved = torch.load(path, map_location="cpu", weights_only=True)
            config, state = saved["config"], saved["state_dict"]
        except FileNotFoundError:
            raise GestureBenchError(f"{path}: head checkpoint not found") from None
        except Exception as exc:
            raise GestureBenchError(f"{path}: not a {self.name} checkpoint ({exc})") from None
        arch = ("head", "in_dim", "num_classes", *self.ARCH_DEFAULTS)
        different = [k for k in arch if config.get(k) != self._config[k]]
        if different:
            detail = ", ".join(f"{k}={config.get(k)!r} (this head: {self._config[k]!r})"
                               for k in different)
            raise GestureBenchError(f"{path}: checkpoint does not fit this head: {detail}")
        device = next(self.parameters()).device
        self.load_state_dict({k: v.to(device) for k, v in state.items()})

    def config(self) -> dict[str, Any]:
        return dict(self._config)

    def extra_repr(self) -> str:
        return f"{self.name}: in_dim={self.in_dim}, num_classes={self.num_classes}"


def collate(videos: Sequence[tuple[torch.Tensor, torch.Tensor]]
            ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
    """Pad a batch to its longest video: ``(B, D, T)`` features, ``(B, T)`` targets (−100 on
    padding) and a ``(B, 1, T)`` mask, or ``None`` for a single video (nothing is padded)."""
    if len(videos) == 1:
        x, y = videos[0]
        return x[None], y[None], None
    longest = max(y.shape[0] for _, y in videos)
    x0 = videos[0][0]
    x = x0.new_zeros(len(videos), x0.shape[0], longest)
    y = videos[0][1].new_full((len(videos), longest), -100)
    mask = x0.new_zeros(len(videos), 1, longest)
    for b, (f, t) in enumerate(videos):
        x[b, :, : t.shape[0]] = f
        y[b, : t.shape[0]] = t
        mask[b, :, : t.shape[0]] = 1
    return x, y, mask


def _to_tensor(f: np.ndarray, dev: torch.device) -> torch.Tensor:
    """``(T, D)`` array → contiguous ``(D, T)`` float32 tensor on ``dev``."""
    return torch.from_numpy(np.ascontiguousarray(f.T, dtype=np.float32)).to(dev)


def _positive_int(head: str, key: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise GestureBenchError(f"{head}: {key} must be a positive integer, got {value!r}")
    return int(value)


def _check_option(head: str, key: str, value: Any, default: Any) -> Any:
    if key in POSITIVE_INTS:
        return _positive_int(head, key, value)
    if key in CHOICES:
        if value not in CHOICES[key]:
            raise GestureBenchError(f"{head}: {key} must be one of "
                                    f"{', '.join(CHOICES[key])}, got {value!r}")
        return value
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or value < 0:
            raise GestureBenchError(f"{head}: {key} must be a non-negative number, "
                                    f"got {value!r}")
        if key == "dropout" and value >= 1:
            raise GestureBenchError(f"{head}: dropout must be below 1, got {value!r}")
        return float(value)
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
            raise GestureBenchError(f"{head}: {key} must be a non-negative integer, "
                                    f"got {value!r}")
        return int(value)
    return value
