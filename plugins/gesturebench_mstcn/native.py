"""The fused residual layer compiled for this CPU (``taplayer.c``), loaded through ctypes.

Why: at a video's 2,000 frames × 64 maps an eager layer is a dozen small ops, and each
oneDNN product costs about 13 µs before it computes anything; the C layer runs a whole
layer's forward, and its whole backward, as one call that keeps each block of rows in
registers across every tap and the 1×1, and a stage's layers as one call each way
(:func:`stage_forward`, :func:`stage_backward`; BENCHMARKS.md).

It is built once per machine with the system's C compiler (``$CC``, else ``cc``) and
``-march=native``, under ``<cache>/derived/mstcn-native/<key>/``. The key is the content the
library is made from: the source, the compiler's identity and flags, and the CPU's flags. The
library's file name carries the sha256 of its bytes; a file whose bytes no longer match is
deleted and rebuilt, never loaded. Without a working compiler, or on a CPU without AVX-512
(where the build runs some 40 times slower), :func:`library` is ``None``,
:func:`unavailable_reason` says why, and the layers run eagerly (``kernels.py``).
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import platform
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import torch

from gesturebench.cache import content_key, default_root, file_sha256

SOURCE = Path(__file__).with_name("taplayer.c")
FLAGS = ("-O3", "-march=native", "-fopenmp", "-shared", "-fPIC", "-std=gnu11")
#: channel counts the C layer takes: 16 · nv maps, nv in 1..4 (and up to 8 taps a layer:
#: MS-TCN++ has 3 or 5)
CHANNELS = (16, 32, 48, 64)

_LONG_P = ctypes.POINTER(ctypes.c_long)
_F = ctypes.c_void_p
_REASON: list[str] = []
#: the most taps a layer may have
MAX_TAPS = 8


class Layer(ctypes.Structure):
    """``struct gb_layer`` (``taplayer.c``): one layer of a stage, for :func:`stage_forward`
    and :func:`stage_backward`."""

    _fields_ = [("nj", ctypes.c_long), ("m", ctypes.c_long),
                ("shifts", ctypes.c_long * MAX_TAPS),
                *((name, _F) for name in ("taps", "b", "w1", "b1", "keep", "bits")),
                ("scale", ctypes.c_double),
                *((name, _F) for name in ("xp", "hid", "gtaps", "gb", "gw1", "gb1"))]


def supports(channels: int) -> bool:
    """Whether the C layer computes a layer of ``channels`` maps."""
    return channels in CHANNELS


@functools.cache
def library() -> ctypes.CDLL | None:
    """The loaded C layer, built first where no intact build exists; ``None`` where it
    cannot be built or loaded (:func:`unavailable_reason`)."""
    try:
        lib = ctypes.CDLL(str(_built()))
    except (OSError, subprocess.SubprocessError, RuntimeError) as exc:
        _REASON.append(str(exc).strip().splitlines()[0] if str(exc).strip() else repr(exc))
        return None
    if not lib.gb_tap_fast():
        _REASON.append("this CPU has no AVX-512, which the compiled layer is written for")
        return None
    common = [ctypes.c_int, ctypes.c_long, ctypes.c_int, ctypes.c_int, _LONG_P, ctypes.c_long]
    lib.gb_tap_forward.argtypes = common + [_F] * 8 + [ctypes.c_float] + [_F] * 2 + [
        ctypes.c_int]
    lib.gb_tap_backward.argtypes = common + [_F] * 6 + [ctypes.c_float] + [_F] * 7 + [
        ctypes.c_int]
    stage = [ctypes.c_int, ctypes.c_long, ctypes.c_int, ctypes.POINTER(Layer)]
    lib.gb_stage_forward.argtypes = stage + [_F] * 2 + [ctypes.c_int]
    lib.gb_stage_backward.argtypes = stage + [_F] * 4 + [ctypes.c_int]
    lib.gb_dual_fold.argtypes = [ctypes.c_int, ctypes.c_int] + [_F] * 8
    lib.gb_dual_fold_backward.argtypes = [ctypes.c_int, ctypes.c_int] + [_F] * 12
    for fn in (lib.gb_tap_forward, lib.gb_tap_backward, lib.gb_stage_forward,
               lib.gb_stage_backward, lib.gb_dual_fold, lib.gb_dual_fold_backward):
        fn.restype = ctypes.c_int
    return lib


def available() -> bool:
    return library() is not None


def unavailable_reason() -> str:
    """Why :func:`library` is ``None`` (empty where it loads)."""
    return _REASON[0] if library() is None and _REASON else ""


def build_dir() -> Path:
    """Where this machine's build lives: named by what the library is made from."""
    cc = compiler()
    ident = subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=60,
                           check=True).stdout
    key = content_key({"source": file_sha256(SOURCE), "cc": ident, "flags": FLAGS,
                       "cpu": _cpu_flags(), "machine": platform.machine()})
    return default_root() / "derived" / "mstcn-native" / key[:32]


def compiler() -> str:
    cc = os.environ.get("CC") or "cc"
    if shutil.which(cc) is None:
        raise RuntimeError(f"no C compiler: {cc!r} is not on PATH (set $CC)")
    return cc


def _built() -> Path:
    """An intact build for this machine, compiled now if there is none."""
    folder = build_dir()
    for lib in sorted(folder.glob("taplayer-*.so")):
        if lib.name == f"taplayer-{file_sha256(lib)[:16]}.so":
            return lib
        lib.unlink(missing_ok=True)  # damaged: its bytes are not the ones it was named for
    folder.mkdir(parents=True, exist_ok=True)
    for stale in folder.glob(".taplayer.*.so"):  # a build killed half-way, an hour ago
        if time.time() - stale.stat().st_mtime > 3600:
            stale.unlink(missing_ok=True)
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=".taplayer.", suffix=".so")
    os.close(fd)
    try:
        done = subprocess.run([compiler(), *FLAGS, "-o", tmp, str(SOURCE)],
                              capture_output=True, text=True, timeout=300)
        if done.returncode:
            lines = done.stderr.strip().splitlines() or ["no message"]
            first = next((line for line in lines if "error" in line), lines[-1])
            raise RuntimeError(f"{compiler()} could not build {SOURCE.name}: {first.strip()}")
        final = folder / f"taplayer-{file_sha256(Path(tmp))[:16]}.so"
        os.chmod(tmp, 0o755)
        os.replace(tmp, final)
        return final
    finally:
        Path(tmp).unlink(missing_ok=True)


def _cpu_flags() -> str:
    """The CPU's identity and feature flags, which ``-march=native`` compiles for."""
    try:
        info = Path("/proc/cpuinfo").read_text().splitlines()
    except OSError:
        return platform.processor()
    wanted = ("vendor_id", "model name", "flags", "Features", "CPU implementer", "CPU part")
    seen: dict[str, str] = {}
    for line in info:
        name, _, value = line.partition(":")
        if name.strip() in wanted:
            seen.setdefault(name.strip(), value.strip())
    return hashlib.sha256(repr(sorted(seen.items())).encode()).hexdigest()


def _ptr(t: torch.Tensor | None) -> int | None:
    return None if t is None else t.data_ptr()


def margin(shifts: tuple[int, ...], frames: int) -> int:
    """The zero rows a layer of ``shifts`` pads a video of ``frames`` with on either side (a
    shift as long as the video reads only padding, and is left out)."""
    return max((abs(s) for s in shifts if abs(s) < frames), default=0)


def forward(x: torch.Tensor, margin: int, shifts: tuple[int, ...], taps: torch.Tensor,
            bias: torch.Tensor, w1: torch.Tensor | None, b1: torch.Tensor | None,
            drop: Dropout, hidden: torch.Tensor | None = None
            ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``(padded, hidden, out)`` of the layer for ``x`` ``(B, T, C)``: ``padded`` is ``x``
    with ``margin`` zero rows either side, which the backward reads. Every tensor is
    contiguous fp32; ``taps`` is ``(C, J·C)`` and ``w1`` ``(C, C)``. ``hidden`` may be given:
    the C layer stores it past the caches where it starts on a 64-byte boundary, as every
    fresh tensor does, and plainly elsewhere."""
    lib = _loaded()
    batch, frames, channels = x.shape
    padded = x.new_empty((batch, frames + 2 * margin, channels))
    hidden = torch.empty_like(x) if hidden is None else hidden
    out = torch.empty_like(x)
    code = lib.gb_tap_forward(
        batch, frames, channels, len(shifts), (ctypes.c_long * len(shifts))(*shifts), margin,
        _ptr(x), _ptr(padded), _ptr(taps), _ptr(bias), _ptr(w1), _ptr(b1), *drop.args(),
        _ptr(hidden), _ptr(out), torch.get_num_threads())
    _check(code)
    return padded, hidden, out


def backward(padded: torch.Tensor, frames: int, shifts: tuple[int, ...], taps: torch.Tensor,
             hidden: torch.Tensor, w1: torch.Tensor | None, drop: Dropout,
             grad: torch.Tensor) -> tuple[torch.Tensor | None, ...]:
    """The gradients ``(x, taps, bias, w1, b1)`` of :func:`forward` for the contiguous
    upstream gradient ``grad`` ``(B, T, C)`` (``w1``'s and ``b1``'s are ``None`` without
    a 1×1)."""
    lib = _loaded()
    channels = padded.shape[2]
    work = torch.empty_like(padded)
    grad_x = torch.empty_like(grad)
    grad_taps = torch.empty_like(taps)
    grad_b = grad.new_empty(channels)
    grad_w1 = grad.new_empty((channels, channels)) if w1 is not None else None
    grad_b1 = grad.new_empty(channels) if w1 is not None else None
    code = lib.gb_tap_backward(
        padded.shape[0], frames, channels, len(shifts), (ctypes.c_long * len(shifts))(*shifts),
        (padded.shape[1] - frames) // 2, _ptr(padded), _ptr(taps), _ptr(hidden), _ptr(w1),
        *drop.args(), _ptr(grad), _ptr(work), _ptr(grad_x), _ptr(grad_taps),
        _ptr(grad_b), _ptr(grad_w1), _ptr(grad_b1), torch.get_num_threads())
    _check(code)
    return grad_x, grad_taps, grad_b, grad_w1, grad_b1


@dataclass(frozen=True)
class StageLayer:
    """One layer of a stage for :func:`stage_forward`: contiguous fp32 ``taps`` ``(C, J·C)``,
    ``bias``, the 1×1's ``(C, C)`` weight and bias or ``None``, its shifts and dropout."""

    taps: torch.Tensor
    bias: torch.Tensor
    w1: torch.Tensor | None
    b1: torch.Tensor | None
    shifts: tuple[int, ...]
    drop: Dropout


@dataclass
class StageRows:
    """What :func:`stage_backward` reads of :func:`stage_forward`: the layers' description,
    which points into the padded inputs and ReLU outputs that the forward returned (the
    caller keeps them alive until the backward)."""

    frames: int
    layers: ctypes.Array[Layer]
    widest: int  # the largest padded input, in floats: the backward's work space


def stage_forward(x: torch.Tensor, layers: list[StageLayer]
                  ) -> tuple[torch.Tensor, list[torch.Tensor], StageRows]:
    """A stage's layers on one video's contiguous rows ``x`` ``(1, T, C)`` in one call: the
    output, each layer's padded input and ReLU output, and what the backward reads. Each
    layer writes its output into the next one's padded rows. Each layer's rows are their own
    tensors: one buffer for the whole stage (10-17 MB) went back to the kernel at every step
    and came back as 7,000 page faults (BENCHMARKS.md)."""
    frames, channels = x.shape[1:]
    described = (Layer * len(layers))()
    tensors: list[torch.Tensor] = []
    for layer, d in zip(layers, described, strict=True):
        if len(layer.shifts) > MAX_TAPS:
            raise RuntimeError(f"the C layer takes at most {MAX_TAPS} taps")
        d.nj, d.m = len(layer.shifts), margin(layer.shifts, frames)
        d.shifts[:len(layer.shifts)] = layer.shifts
        d.taps, d.b, d.w1, d.b1 = (_ptr(t) for t in (layer.taps, layer.bias, layer.w1,
                                                       layer.b1))
        d.keep, d.bits, d.scale = layer.drop.args()
        padded, hidden = x.new_empty((frames + 2 * d.m, channels)), torch.empty_like(x)
        d.xp, d.hid = padded.data_ptr(), hidden.data_ptr()
        tensors += [padded, hidden]
    out = torch.empty_like(x)
    _check(_loaded().gb_stage_forward(len(layers), frames, channels, described, _ptr(x),
                                      _ptr(out), torch.get_num_threads()))
    return out, tensors, StageRows(frames, described, max(t.numel() for t in tensors[0::2]))


def stage_backward(saved: StageRows, grad: torch.Tensor
                   ) -> tuple[torch.Tensor, list[tuple[torch.Tensor | None, ...]]]:
    """The gradients of :func:`stage_forward` for the contiguous upstream ``grad``: the
    input's, and ``(taps, bias, w1, b1)`` for each layer (``None`` for a 1×1 it has not)."""
    channels = grad.shape[2]
    grads: list[tuple[torch.Tensor | None, ...]] = []
    for d in saved.layers:
        pointwise = bool(d.w1)
        g_taps = grad.new_empty((channels, d.nj * channels))
        g_b = grad.new_empty(channels)
        g_w1 = grad.new_empty((channels, channels)) if pointwise else None
        g_b1 = grad.new_empty(channels) if pointwise else None
        d.gtaps, d.gb, d.gw1, d.gb1 = (_ptr(t) for t in (g_taps, g_b, g_w1, g_b1))
        grads.append((g_taps, g_b, g_w1, g_b1))
    work = grad.new_empty(saved.widest)
    buffers = (torch.empty_like(grad), torch.empty_like(grad))
    _check(_loaded().gb_stage_backward(len(grads), saved.frames, channels, saved.layers,
                                       _ptr(grad), _ptr(work), _ptr(buffers[0]),
                                       _ptr(buffers[1]), torch.get_num_threads()))
    return buffers[0], grads


def dual_fold(fuse_w: torch.Tensor, fuse_b: torch.Tensor, w_a: torch.Tensor,
              b_a: torch.Tensor, w_b: torch.Tensor, b_b: torch.Tensor, same: bool
              ) -> tuple[torch.Tensor, torch.Tensor]:
    """:class:`~.kernels.DualTaps`'s fold in one call: ``(taps, bias)`` from the contiguous
    fp32 weights of the 1×1 fusion ``(C, 2C, 1)`` and the two convolutions ``(C, C, 3)``."""
    lib = _loaded()
    channels = w_a.shape[0]
    taps = w_a.new_empty((channels, (3 if same else 5) * channels))
    bias = w_a.new_empty(channels)
    _check(lib.gb_dual_fold(channels, int(same), *map(_ptr, (fuse_w, fuse_b, w_a, b_a, w_b,
                                                             b_b, taps, bias))))
    return taps, bias


def dual_fold_backward(fuse_w: torch.Tensor, w_a: torch.Tensor, b_a: torch.Tensor,
                       w_b: torch.Tensor, b_b: torch.Tensor, same: bool, g_taps: torch.Tensor,
                       g_bias: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """The gradients ``(fuse_w, w_a, b_a, w_b, b_b)`` of :func:`dual_fold`."""
    lib = _loaded()
    grads = (torch.empty_like(fuse_w), torch.empty_like(w_a), torch.empty_like(b_a),
             torch.empty_like(w_b), torch.empty_like(b_b))
    _check(lib.gb_dual_fold_backward(w_a.shape[0], int(same), *map(_ptr, (
        fuse_w, w_a, b_a, w_b, b_b, g_taps, g_bias, *grads))))
    return grads


def _loaded() -> ctypes.CDLL:
    lib = library()
    if lib is None:
        raise RuntimeError(f"the compiled layer is not available: {unavailable_reason()}")
    return lib


def _check(code: int) -> None:
    if code:
        raise RuntimeError(f"the C layer refused its input (code {code})")


@dataclass(frozen=True)
class Dropout:
    """A layer's dropout as the C layer takes it: ``keep``, the ``(B, T, C)`` multipliers;
    or ``bits``, uint8 random bytes whose bit ``n & 7`` of byte ``n >> 3`` keeps
    channel-major element ``n`` with multiplier ``scale`` (how :func:`~.kernels.keep_mask`
    draws ``p = 0.5``, unpacked in C); or neither."""

    keep: torch.Tensor | None = None
    bits: torch.Tensor | None = None
    scale: float = 0.0

    def args(self) -> tuple[int | None, int | None, float]:
        return _ptr(self.keep), _ptr(self.bits), self.scale
