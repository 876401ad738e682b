"""Choosing the device and the autocast precision of a kind of work.

Why a helper: bf16 autocast is ~4x faster for ViT/ResNet inference on CPUs with AVX-512-BF16 or
AMX (and on recent GPUs) but much slower than fp32 on CPUs without them, so ``precision="auto"``
must look at the hardware, not guess. torch's ``get_cpu_capability()`` does not report AMX on
every build, so ``/proc/cpuinfo`` flags are read as well. Fast is not enough: on a CPU, bf16 is
used for a kind of work (:data:`gesturebench.bf16check.WORKS`) only where the self-test of
:mod:`gesturebench.bf16check` found its kernels correct on this machine.
"""

from __future__ import annotations

import contextlib
import functools
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Literal

from gesturebench.bf16check import Verdict, cpu_bf16_verdict
from gesturebench.errors import GestureBenchError

if TYPE_CHECKING:  # pragma: no cover
    import torch

Precision = Literal["auto", "fp32", "bf16"]
PRECISIONS = ("auto", "fp32", "bf16")
_BF16_CPU_FLAGS = frozenset({"avx512_bf16", "amx_bf16"})

__all__ = ["PRECISIONS", "Precision", "PrecisionError", "autocast", "autocast_dtype",
           "bf16_correct", "bf16_supported", "cpu_has_bf16", "cpu_vendor", "numerics_record",
           "planned_precision", "resolve_device", "resolve_precision"]


class PrecisionError(GestureBenchError):
    """An explicit ``bf16`` for work that this machine does not compute correctly in bf16."""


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
        from gesturebench.plugins import did_you_mean

        raise GestureBenchError(f"unknown device {device!r}"
                                f"{did_you_mean(kind, ['auto', 'cpu', 'cuda'])}; use auto, cpu "
                                "or cuda[:N]")
    return device


def _cpuinfo_field(name: str) -> str:
    """The first ``name : value`` of ``/proc/cpuinfo`` ('' where there is none, as off Linux)."""
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            if key.strip() == name:
                return value.strip()
    return ""


@functools.lru_cache(maxsize=1)
def cpu_has_bf16() -> bool:
    """True on CPUs with native bf16 matmul (AVX-512-BF16 or AMX)."""
    import torch

    capability = str(torch.backends.cpu.get_cpu_capability()).upper()
    if "AMX" in capability or "BF16" in capability:
        return True
    return bool(_BF16_CPU_FLAGS & set(_cpuinfo_field("flags").split()))


@functools.lru_cache(maxsize=1)
def cpu_vendor() -> str:
    """The CPU's vendor id (``GenuineIntel``, ``AuthenticAMD``; '' where unknown). Kernels
    choose by it where a library tunes for one vendor: MKL runs its AVX-512 code on Intel's
    CPUs only."""
    return _cpuinfo_field("vendor_id")


def bf16_supported(device: str) -> bool:
    """Whether bf16 autocast is fast (not merely possible) on ``device``."""
    import torch

    kind = device.split(":", 1)[0]
    if kind == "cuda":
        return bool(torch.cuda.is_available() and torch.cuda.is_bf16_supported())
    if kind == "cpu":
        return cpu_has_bf16()
    return False


def bf16_correct(device: str, work: str = "inference") -> Verdict:
    """Whether bf16 ``work`` computes correctly on ``device``: on a CPU, this machine's
    self-test (run once, in a child process, and cached); a CUDA GPU's kernels are trusted."""
    if device.split(":", 1)[0] == "cpu":
        return cpu_bf16_verdict(work)
    return Verdict(work, True)


def resolve_precision(device: str, precision: str = "auto",
                      work: str = "inference") -> Literal["fp32", "bf16"]:
    """``auto`` -> ``bf16`` where it is fast (:func:`bf16_supported`) and correct for ``work``
    (:func:`bf16_correct`), else ``fp32``. An explicit ``bf16`` is honoured where it is slow
    (it still computes correctly), and refused with :class:`PrecisionError` where it is not
    correct: a benchmark never trains on corrupted memory."""
    if precision not in PRECISIONS:
        raise GestureBenchError(f"unknown precision {precision!r}; use {', '.join(PRECISIONS)}")
    if precision == "fp32":
        return "fp32"
    if precision == "auto":
        fast = bf16_supported(device)
        return "bf16" if fast and bf16_correct(device, work).ok else "fp32"
    verdict = bf16_correct(device, work)
    if not verdict.ok:
        raise PrecisionError(f"precision bf16 refused for {work} on {device}: "
                             f"{verdict.reason} on this machine; use fp32 or auto "
                             f"(gesturebench doctor shows the self-test)")
    return "bf16"


def numerics_record(device: str) -> dict[str, object]:
    """What decides a result's rounding here: the device, the CPU, and per kind of work the
    precision ``auto`` picks and why bf16 is refused, if it is (kept in every result)."""
    from gesturebench.bf16check import WORKS, machine_identity

    identity = machine_identity()
    works: dict[str, object] = {}
    for work in WORKS:
        verdict = bf16_correct(device, work)
        works[work] = {"auto": resolve_precision(device, "auto", work),
                       "bf16_correct": verdict.ok, "reason": verdict.reason or None}
    return {"device": device, "cpu": identity["cpu"],
            "cpu_capability": identity["capability"], "bf16": works}


def planned_precision(device: str, precision: str = "auto") -> Literal["fp32", "bf16"]:
    """The precision a run on ``device`` uses, decided where it is planned (it is in the
    feature keys). A GPU that is not visible here (a login node submitting to GPU nodes) is
    planned as one that runs bf16 natively, as the GPUs the recipes target do."""
    import torch

    if (precision == "auto" and device.split(":", 1)[0] == "cuda"
            and not torch.cuda.is_available()):
        return "bf16"
    return resolve_precision(device, precision)


def autocast_dtype(device: str, precision: str = "auto",
                   work: str = "inference") -> torch.dtype | None:
    """The autocast dtype for ``device``, ``precision`` and ``work`` (``None``: plain fp32)."""
    import torch

    return torch.bfloat16 if resolve_precision(device, precision, work) == "bf16" else None


@contextlib.contextmanager
def autocast(device: str, precision: str = "auto", work: str = "inference") -> Iterator[None]:
    """``torch.autocast`` in bf16 where chosen for ``work``, a no-op context for fp32."""
    import torch

    dtype = autocast_dtype(device, precision, work)
    if dtype is None:
        yield
        return
    with torch.autocast(device_type=device.split(":", 1)[0], dtype=dtype):
        yield
