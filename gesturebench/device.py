"""Choosing the device and the autocast precision for inference.

Why a helper: bf16 autocast is ~4x faster for ViT/ResNet inference on CPUs with AVX-512-BF16 or
AMX (and on recent GPUs) but much slower than fp32 on CPUs without them, so ``precision="auto"``
must look at the hardware, not guess. torch's ``get_cpu_capability()`` does not report AMX on
every build, so ``/proc/cpuinfo`` flags are read as well.
"""

from __future__ import annotations

import contextlib
import functools
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Literal

from gesturebench.errors import GestureBenchError

if TYPE_CHECKING:  # pragma: no cover
    import torch

Precision = Literal["auto", "fp32", "bf16"]
PRECISIONS = ("auto", "fp32", "bf16")
_BF16_CPU_FLAGS = frozenset({"avx512_bf16", "amx_bf16"})

__all__ = ["PRECISIONS", "Precision", "autocast", "autocast_dtype", "bf16_supported",
           "cpu_has_bf16", "planned_precision", "resolve_device", "resolve_precision"]


def resolve_device(device: str = "auto") -> str:
    """``auto`` → ``cuda`` when a GPU is visible, else ``cpu``. Asking for an absent GPU is a
    :class:`GestureBenchError` (one line), not a crash deep inside torch."""
    import torch

    device = (device or "auto").strip().lower()
    if device == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    kind = device.split(":", 1)[0]
    if kind == "cuda" and not torch.cuda.is_available():
        raise GestureBenchError(f"device {device!r} requested but no CUDA GPU is visible")
    if kind not in ("cpu", "cuda", "mps", "xpu"):
        raise GestureBenchError(f"unknown device {device!r}; use auto, cpu or cuda[:N]")
    return device


@functools.lru_cache(maxsize=1)
def cpu_has_bf16() -> bool:
    """True on CPUs with native bf16 matmul (AVX-512-BF16 or AMX)."""
    import torch

    capability = str(torch.backends.cpu.get_cpu_capability()).upper()
    if "AMX" in capability or "BF16" in capability:
        return True
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("flags"):
                return bool(_BF16_CPU_FLAGS & set(line.split(":", 1)[1].split()))
    return False


def bf16_supported(device: str) -> bool:
    """Whether bf16 autocast is fast (not merely possible) on ``device``."""
    import torch

    kind = device.split(":", 1)[0]
    if kind == "cuda":
        return bool(torch.cuda.is_available() and torch.cuda.is_bf16_supported())
    if kind == "cpu":
        return cpu_has_bf16()
    return False


def resolve_precision(device: str, precision: str = "auto") -> Literal["fp32", "bf16"]:
    """``auto`` → ``bf16`` where :func:`bf16_supported`, else ``fp32``. An explicit ``bf16``
    is honoured even where it is slow (it still computes correctly)."""
    if precision not in PRECISIONS:
        raise GestureBenchError(f"unknown precision {precision!r}; use {', '.join(PRECISIONS)}")
    if precision == "auto":
        return "bf16" if bf16_supported(device) else "fp32"
    return precision  # type: ignore[return-value]


def planned_precision(device: str, precision: str = "auto") -> Literal["fp32", "bf16"]:
    """The precision a run on ``device`` uses, decided where it is planned (it is in the
    feature keys). A GPU that is not visible here (a login node submitting to GPU nodes) is
    planned as one that runs bf16 natively, as the GPUs the recipes target do."""
    import torch

    if (precision == "auto" and device.split(":", 1)[0] == "cuda"
            and not torch.cuda.is_available()):
        return "bf16"
    return resolve_precision(device, precision)


def autocast_dtype(device: str, precision: str = "auto") -> torch.dtype | None:
    """The autocast dtype for ``device`` and ``precision`` (``None``: plain fp32)."""
    import torch

    return torch.bfloat16 if resolve_precision(device, precision) == "bf16" else None


@contextlib.contextmanager
def autocast(device: str, precision: str = "auto") -> Iterator[None]:
    """``torch.autocast`` in bf16 where chosen, a no-op context for fp32."""
    import torch

    dtype = autocast_dtype(device, precision)
    if dtype is None:
        yield
        return
    with torch.autocast(device_type=device.split(":", 1)[0], dtype=dtype):
        yield
