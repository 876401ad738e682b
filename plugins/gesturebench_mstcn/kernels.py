"""Fused kernels for the MS-TCN layers: one node and one GEMM per dilated convolution, cheap
dropout masks.

Why: at batch size 1 a training step is compute-bound on the CPU, and much of it is spent
outside the arithmetic: ``nn.Conv1d`` runs each dilated convolution and each 1×1 as its own
convolution primitive, the dual-dilated layer computes three products where one suffices, and
``bernoulli_`` draws one float per dropout element (a fifth of a reference step).

In fp32 (the default) each residual layer is one autograd node: a kernel-3 convolution with
dilation ``d`` is one matrix product of the taps stacked along the input side with the input's
shifted copies, ``y = [W_0 | W_1 | W_2] @ [x(·-d); x; x(·+d)]``, so that the GEMM's inner
dimension is 3·C (5·C for the dual-dilated layer, whose two convs and 1×1 fusion fold into
five taps), then ReLU, the 1×1, dropout and the residual, with a hand-written backward of the
same shapes. What runs those products is chosen per CPU (:func:`gemm_route`):

- ``native``: the whole layer, forward and backward, compiled in C for this CPU
  (:mod:`.native`, :class:`NativeTapLayer`) on time-major rows, one call each, and for one
  video a stage's layers as one autograd node (:class:`NativeStage`); the default wherever a
  C compiler builds it and the layer has 16, 32, 48 or 64 maps;
- ``mkl``: channel-major activations ``(B, C, T)`` through BLAS (:class:`ResidualTapLayer`),
  the route measured on Intel's CPUs, where MKL runs its AVX-512 code;
- ``onednn``: time-major activations ``(B, T, C)`` through oneDNN's matmul
  (:class:`TimeMajorTapLayer`). MKL runs its AVX2 code on other vendors' CPUs; oneDNN's
  AVX-512 kernels run these products about twice as fast on AMD's with AVX-512. Time-major,
  each tap's shifted input is a run of contiguous rows, so this route stacks nothing: one
  product per tap, accumulated inside oneDNN.

Where the compiled layer cannot run (no C compiler, no AVX-512, another width), ``fused``
takes ``onednn`` or ``mkl`` by the CPU's vendor (:func:`eager_route`).

Under autocast (bf16) the layers go through :class:`TapConv` instead: the taps stacked along
the output side, ``z = [W_0; W_1; W_2] @ x`` in the autocast dtype, then shifted adds in
float32.

The maths is that of ``nn.Conv1d`` with zero padding ``d``; only the float rounding differs
(tests compare them). The parameters stay in their ``nn.Conv1d`` modules, so checkpoints are
the same whichever kernels trained them. A fit records which of these computed it
(:func:`numerics`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import torch

from gesturebench.device import cpu_vendor
from gesturebench.errors import GestureBenchError

from . import native

#: kernel implementations a head can be asked for: ``fused`` picks its route per CPU,
#: ``fused-native`` / ``fused-mkl`` / ``fused-onednn`` force one, ``reference`` is plain
#: ``nn.Conv1d``
KERNELS = ("fused", "fused-native", "fused-mkl", "fused-onednn", "reference")


def gemm_route(kernels: str, device: torch.device, channels: int) -> str:
    """What computes the fp32 layers of ``channels`` maps: ``native`` (the compiled layer,
    time-major), ``onednn`` (time-major) or ``mkl`` (channel-major). ``fused`` takes the
    compiled layer on a CPU where it builds (a fit on AMD Zen 5 1.4× the oneDNN route's at
    1 thread and 2.2× at 2; BENCHMARKS.md), else :func:`eager_route`.
    ``fused-native`` is refused where the compiled layer cannot run (a one-line error that
    says why)."""
    if kernels in ("fused", "fused-native"):
        if device.type == "cpu" and native.supports(channels) and native.available():
            return "native"
        if kernels == "fused":
            return eager_route(device)
        raise GestureBenchError(
            f"kernels: fused-native runs on the CPU for {'/'.join(map(str, native.CHANNELS))}"
            f" maps with a C compiler; here: {device.type}, {channels} maps"
            + (f", {native.unavailable_reason()}" if device.type == "cpu" else ""))
    return "onednn" if kernels == "fused-onednn" else "mkl"


def eager_route(device: torch.device) -> str:
    """The route ``fused`` takes where the compiled layer does not run: ``onednn`` on AMD's
    CPUs with AVX-512, where it was measured at 1.2× (Zen 4) to twice (Zen 5) MKL's rate at
    these shapes, ``mkl`` elsewhere (Intel's CPUs, where MKL runs its AVX-512 code)."""
    if device.type == "cpu" and torch.backends.mkldnn.is_available() \
            and cpu_vendor() == "AuthenticAMD" \
            and torch.backends.cpu.get_cpu_capability() == "AVX512":
        return "onednn"
    return "mkl"


def numerics(kernels: str, precision: str, device: torch.device, channels: int
             ) -> dict[str, str]:
    """What computed a fit of ``channels`` maps, for its record: the kernels, how the
    temporal convolutions ran (the compiled layer, fp32 stacked taps or per-tap products, by
    route; :class:`TapConv` with bf16 GEMMs under autocast; or ``nn.Conv1d``) and the CPU
    capability torch dispatched to."""
    route = gemm_route(kernels, device, channels) if kernels != "reference" \
        and precision != "bf16" else ""
    if kernels == "reference":
        conv = "nn.Conv1d"
    elif precision == "bf16":
        conv = "tap-conv, bf16 GEMMs"
    elif route == "native":
        conv = "compiled layer, time-major, fp32 (C, -march=native)"
    elif route == "onednn":
        conv = "tap products, time-major, oneDNN fp32 GEMMs"
    else:
        conv = "stacked-taps, fp32 GEMMs"
    where = (torch.backends.cpu.get_cpu_capability() if device.type == "cpu"
             else device.type)
    return {"kernels": kernels, "conv": conv, "precision": precision, "dispatch": where}


def compute_dtype(x: torch.Tensor) -> torch.dtype:
    """The dtype matrix products use: the autocast dtype when autocast is on, else ``x``'s."""
    device = x.device.type
    if torch.is_autocast_enabled(device):
        return torch.get_autocast_dtype(device)
    return x.dtype


class TapConv(torch.autograd.Function):
    """``y[b, :, t] = bias + Σ_j (W_j @ x[b])[:, t + shifts[j]]`` with zero outside ``[0, T)``.

    ``weight`` is the taps stacked as ``(J·C_out, C_in)``; tap ``j`` reads the input shifted by
    ``shifts[j]`` frames, and one tap is unshifted (it starts the sum). A kernel-3 conv of
    dilation ``d`` has shifts ``(-d, 0, d)``.
    """

    @staticmethod
    def forward(ctx: Any, x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor,
                shifts: tuple[int, ...], dtype: torch.dtype) -> torch.Tensor:
        frames = x.shape[-1]
        c_out = bias.shape[0]
        active = [j for j, s in enumerate(shifts) if abs(s) < frames]
        w = weight.view(len(shifts), c_out, -1)[active].reshape(len(active) * c_out, -1)
        xc, wc = x.to(dtype), w.to(dtype)
        z = _matmul(wc, xc)  # (B, J'·C_out, T)
        mid = active.index(shifts.index(0))
        acc = bias.to(torch.promote_types(x.dtype, torch.float32))[:, None]  # sums in >= fp32
        y = torch.add(z[:, mid * c_out:(mid + 1) * c_out], acc)
        for k, j in enumerate(active):
            if k != mid:
                _add_shifted(y, z[:, k * c_out:(k + 1) * c_out], shifts[j])
        ctx.save_for_backward(xc, wc)
        ctx.layout = (tuple(active), tuple(shifts), c_out, x.dtype, weight.dtype)
        return y.to(x.dtype)

    @staticmethod
    def backward(ctx: Any, grad: torch.Tensor) -> tuple[torch.Tensor | None, ...]:
        xc, wc = ctx.saved_tensors
        active, shifts, c_out, x_dtype, w_dtype = ctx.layout
        batch, frames = grad.shape[0], grad.shape[-1]
        # dz_j[u] = dy[u - s_j]: the adjoint of the shifted add, zero where no y read z_j
        gz = grad.new_empty((batch, len(active) * c_out, frames), dtype=xc.dtype)
        for k, j in enumerate(active):
            _set_shifted(gz[:, k * c_out:(k + 1) * c_out], grad, shifts[j])
        grad_x = grad_w = grad_b = None
        if ctx.needs_input_grad[0]:
            grad_x = _matmul(wc.t(), gz).to(x_dtype)
        if ctx.needs_input_grad[1]:
            g_active = _matmul_nt(gz, xc).to(w_dtype)
            grad_w = g_active.new_zeros((len(shifts), c_out, g_active.shape[-1]))
            grad_w[list(active)] = g_active.view(len(active), c_out, -1)
            grad_w = grad_w.view(len(shifts) * c_out, -1)
        if ctx.needs_input_grad[2]:
            grad_b = grad.sum(dim=(0, 2)).to(w_dtype)
        return grad_x, grad_w, grad_b, None, None


class ResidualTapLayer(torch.autograd.Function):
    """A whole residual layer in one node: ``out = x + keep ⊙ (W₁ · relu(conv(x)) + b₁)``.

    ``conv(x)[:, t] = b + Σ_j W_j x[:, t + shifts[j]]`` (zero outside ``[0, T)``) with
    ``taps = [W_0 | W_1 | …]`` stacked along the *input* side, ``(C, J·C)``: the input is
    copied once into its shifted stack ``X = [x(·+s_0); x(·+s_1); …]`` and the conv is one
    GEMM ``taps @ X`` whose inner dimension is ``J·C`` (192 or 320) rather than ``C`` (64),
    a shape at which BLAS runs faster; the backward is the same shape (``Wᵀ``'s blocks times
    the shifted stack of the gradient), and ``X`` is saved for the weight gradient. Shifts
    come in runs of equal spacing (``-d, 0, d``), each copied by one strided view of the
    zero-padded input. ``w1 is None`` leaves out the 1×1 (the dual-dilated layer, whose 1×1
    is already folded into ``taps``); ``keep is None`` leaves out dropout. fp32 / fp64 only.
    """

    @staticmethod
    def forward(ctx: Any, x: torch.Tensor, taps: torch.Tensor, bias: torch.Tensor,
                w1: torch.Tensor | None, b1: torch.Tensor | None, keep: torch.Tensor | None,
                shifts: tuple[int, ...]) -> torch.Tensor:
        c_in = x.shape[1]
        active = _active(shifts, x.shape[-1])
        w = _active_taps(taps, len(shifts), active, c_in)
        stack = _shifted_stack(x, tuple(shifts[j] for j in active))
        hidden = _affine(bias[:, None], w, stack).relu_()
        if w1 is not None:
            out = _affine(b1[:, None], w1, hidden)
            if keep is not None:
                out.mul_(keep)
        else:
            out = hidden.clone() if keep is None else hidden * keep
        out.add_(x)
        ctx.save_for_backward(stack, w, hidden, w1, keep)
        ctx.layout = (shifts, active, c_in)
        return out

    @staticmethod
    def backward(ctx: Any, grad: torch.Tensor) -> tuple[torch.Tensor | None, ...]:
        stack, w, hidden, w1, keep = ctx.saved_tensors
        shifts, active, c_in = ctx.layout
        g_out = grad if keep is None else grad * keep
        grad_w1 = grad_b1 = None
        if w1 is not None:
            grad_w1 = _matmul_nt(g_out, hidden)
            grad_b1 = g_out.sum(dim=(0, 2))
            g_out = _matmul(w1.t(), g_out)
        g_hidden = torch.ops.aten.threshold_backward(g_out, hidden, 0)
        grad_taps = _matmul_nt(g_hidden, stack)  # (C_out, J'·C_in)
        grad_taps = _all_taps(grad_taps, len(shifts), active, c_in)
        w_t, g_shifts = _input_grad_taps(w, shifts, active)
        g_stack = _shifted_stack(g_hidden, g_shifts)
        grad_x = _affine(grad, w_t, g_stack)
        return grad_x, grad_taps, g_hidden.sum(dim=(0, 2)), grad_w1, grad_b1, None, None


class TimeMajorTapLayer(torch.autograd.Function):
    """:class:`ResidualTapLayer`'s maths on time-major activations ``(B, T, C)``.

    Time-major, a tap's shifted input is a contiguous run of rows of the zero-padded input,
    so each tap is its own product over those rows and no shifted stack is copied: the conv
    is ``relu(Σ_j X[t + s_j] @ W_jᵀ + b)``, the taps' sum accumulated inside oneDNN's fp32
    matmul (``mkldnn._linear_pointwise``, which also adds the bias and the residual), and the
    padded input, saved for the weight gradients, is a third to a fifth the size of a stack,
    small enough to stay in the core's cache. Every product has the channels as the inner
    dimension of both operands, the form oneDNN takes; the weight gradients, which contract
    time, go through :func:`_weight_grad`. fp64 (the tests) and other devices compute the
    same products with ``addmm``.
    """

    @staticmethod
    def forward(ctx: Any, x: torch.Tensor, taps: torch.Tensor, bias: torch.Tensor,
                w1: torch.Tensor | None, b1: torch.Tensor | None, keep: torch.Tensor | None,
                shifts: tuple[int, ...]) -> torch.Tensor:
        frames, c_in = x.shape[1:]
        active = _active(shifts, frames)
        used = tuple(shifts[j] for j in active)
        margin = max(abs(s) for s in used)
        padded = torch.nn.functional.pad(x, (0, 0, margin, margin)) if margin else x
        hidden = _tap_products(padded, used, _tap_blocks(taps, len(shifts), active, c_in),
                               frames, bias).relu_()
        out = hidden if w1 is None else _linear(hidden, w1.contiguous(), b1)
        rows = x.reshape(-1, c_in)
        out = rows + out if keep is None else torch.addcmul(rows, out, keep.view(-1, c_in))
        ctx.save_for_backward(padded, taps, hidden, w1, keep)
        ctx.layout = (shifts, active, frames)
        return out.view(x.shape[0], frames, -1)

    @staticmethod
    def backward(ctx: Any, grad: torch.Tensor) -> tuple[torch.Tensor | None, ...]:
        padded, taps, hidden, w1, keep = ctx.saved_tensors
        shifts, active, frames = ctx.layout
        batch, c_in, c_out = padded.shape[0], padded.shape[2], hidden.shape[1]
        used = tuple(shifts[j] for j in active)
        grad = grad.reshape(-1, c_out)
        g_out = grad if keep is None else grad * keep.view(-1, c_out)
        grad_w1 = grad_b1 = None
        if w1 is not None:
            grad_w1 = _weight_grad(g_out, hidden)
            grad_b1 = g_out.sum(dim=0)
            g_out = _linear(g_out, w1.t().contiguous())
        # dh, written straight into the zero-padded rows that the input gradient's taps read
        margin = (padded.shape[1] - frames) // 2
        g_padded = hidden.new_empty((batch, frames + 2 * margin, c_out))
        g_padded[:, :margin].zero_()
        g_padded[:, margin + frames:].zero_()
        g_hidden = g_padded[:, margin:margin + frames]
        torch.ops.aten.threshold_backward.grad_input(
            g_out.view(batch, frames, c_out), hidden.view(batch, frames, c_out), 0,
            grad_input=g_hidden)
        grad_taps = hidden.new_zeros((c_out, len(shifts), c_in))
        for b in range(batch):
            g_t = g_hidden[b].t().contiguous()  # one copy, read by every tap's product
            for j, s in zip(active, used, strict=True):
                grad_taps[:, j] += _linear(g_t, padded[b, margin + s:margin + s + frames].t())
        # dx[u] = Σ_j W_jᵀ dh[u - s_j] + the residual's gradient
        w_t = [w.t().contiguous() for w in _tap_blocks(taps, len(shifts), active, c_in)]
        grad_x = _tap_products(g_padded, tuple(-s for s in used), w_t, frames, residual=grad)
        return (grad_x.view(batch, frames, c_in), grad_taps.view(c_out, -1),
                g_hidden.sum(dim=(0, 1)), grad_w1, grad_b1, None, None)


class NativeTapLayer(torch.autograd.Function):
    """:class:`TimeMajorTapLayer`'s maths in two calls into the compiled layer
    (:mod:`.native`): the forward pads the input and writes the ReLU's output and the
    layer's, the backward every gradient. fp32, contiguous, on the CPU. Dropout comes as
    :class:`~.native.Dropout`, at ``p = 0.5`` the random bytes themselves, unpacked in C."""

    @staticmethod
    def forward(ctx: Any, x: torch.Tensor, taps: torch.Tensor, bias: torch.Tensor,
                w1: torch.Tensor | None, b1: torch.Tensor | None, drop: native.Dropout,
                shifts: tuple[int, ...]) -> torch.Tensor:
        taps, w1 = taps.contiguous(), _contiguous(w1)
        padded, hidden, out = native.forward(
            x.contiguous(), native.margin(shifts, x.shape[1]), shifts, taps, bias.contiguous(), w1,
            _contiguous(b1), drop)
        ctx.save_for_backward(padded, taps, hidden, w1)
        ctx.drop, ctx.shifts = drop, shifts
        return out

    @staticmethod
    def backward(ctx: Any, grad: torch.Tensor) -> tuple[torch.Tensor | None, ...]:
        padded, taps, hidden, w1 = ctx.saved_tensors
        grads = native.backward(padded, hidden.shape[1], ctx.shifts, taps, hidden, w1,
                                ctx.drop, grad.contiguous())
        return (*grads, None, None)


class TimeMajorInput(torch.autograd.Function):
    """A stage's 1×1 in for one video: channel-major features ``(1, D, T)`` to time-major
    rows ``(1, T, C)``. ``W @ x`` reads the features in place (oneDNN takes their transposed
    view as its second operand), one transposing add writes the rows with the bias, and the
    weight gradient ``Gᵀ @ xᵀ`` reads the features in place too: on AMD about half the time
    of BLAS's ``xᵀ @ Wᵀ`` and its weight gradient, for the 768-D features of the first stage."""

    @staticmethod
    def forward(ctx: Any, x: torch.Tensor, w: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        channel_major = _linear(w, x[0].t())  # (C, T)
        rows = channel_major.new_empty(channel_major.shape[::-1])
        torch.add(channel_major.t(), b, out=rows)
        ctx.save_for_backward(x, w)
        return rows[None]

    @staticmethod
    def backward(ctx: Any, grad: torch.Tensor) -> tuple[torch.Tensor | None, ...]:
        x, w = ctx.saved_tensors
        g = grad[0]
        grad_x = _linear(w.t().contiguous(), g)[None] if ctx.needs_input_grad[0] else None
        return grad_x, _weight_grad(g, x[0].t()), g.sum(dim=0)


def _tap_blocks(taps: torch.Tensor, n_taps: int, active: tuple[int, ...], c_in: int
                ) -> list[torch.Tensor]:
    """The ``(C_out, C_in)`` blocks ``W_j`` of input-stacked ``taps`` that ``active`` names."""
    blocks = taps.view(taps.shape[0], n_taps, c_in)
    return [blocks[:, j].contiguous() for j in active]


def _tap_products(padded: torch.Tensor, shifts: tuple[int, ...], weights: list[torch.Tensor],
                  frames: int, bias: torch.Tensor | None = None,
                  residual: torch.Tensor | None = None) -> torch.Tensor:
    """``Σ_j padded[b, m + s_j + t] @ W_jᵀ (+ bias) (+ residual)`` as ``(B·T, C_out)`` rows,
    where ``padded`` ``(B, T + 2m, C_in)`` is zero-padded by ``m`` rows on either side: one
    product per tap over a contiguous run of rows, each adding the last inside oneDNN."""
    margin = (padded.shape[1] - frames) // 2
    videos = []
    for b in range(padded.shape[0]):
        out = None if residual is None else residual[b * frames:(b + 1) * frames]
        for j, (s, w) in enumerate(zip(shifts, weights, strict=True)):
            rows = padded[b, margin + s:margin + s + frames]
            out = _linear(rows, w, bias if j == 0 else None, residual=out)
        videos.append(out)
    return videos[0] if len(videos) == 1 else torch.cat(videos)


def _weight_grad(g: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """``gᵀ @ x`` for time-major rows, contracting time, as ``linear(gᵀ, xᵀ)``: oneDNN reads
    the transposed view of ``x`` in place and needs one copy of the narrower ``g``. On AMD's
    CPUs, where MKL runs its AVX2 code, this is about twice as fast as BLAS's ``gᵀ @ x``."""
    return _linear(g.t().contiguous(), x.t())


def _linear(x: torch.Tensor, w: torch.Tensor, bias: torch.Tensor | None = None,
            residual: torch.Tensor | None = None) -> torch.Tensor:
    """``x @ wᵀ (+ bias) (+ residual)`` for row-major ``x``; through oneDNN in fp32, which
    reads a transposed view as ``w`` in place."""
    if x.dtype == torch.float32 and x.device.type == "cpu" and torch.backends.mkldnn.is_available():
        w = onednn_operand(w)
        if residual is not None:
            return torch.ops.mkldnn._linear_pointwise.binary(x, residual, w, bias, "add")
        return torch.ops.mkldnn._linear_pointwise(x, w, bias, "none", [], "")
    out = x @ w.t() if bias is None else torch.addmm(bias, x, w.t())
    return out if residual is None else out.add_(residual)


def onednn_operand(w: torch.Tensor) -> torch.Tensor:
    """``w`` as oneDNN's matmul takes it fast: row-major or a transposed row-major view, read
    in place; any other strides (a sliced video, say) are copied first, because oneDNN takes
    them through its reference kernel, about 2,000 times slower."""
    return w if w.is_contiguous() or w.t().is_contiguous() else w.contiguous()


def _active_taps(taps: torch.Tensor, n_taps: int, active: tuple[int, ...], c_in: int
                 ) -> torch.Tensor:
    """The blocks of input-stacked ``taps`` ``(C_out, J·C_in)`` that ``active`` names."""
    if len(active) == n_taps:
        return taps
    return taps.view(taps.shape[0], n_taps, c_in)[:, list(active)].reshape(taps.shape[0], -1)


def _all_taps(grad: torch.Tensor, n_taps: int, active: tuple[int, ...], c_in: int
              ) -> torch.Tensor:
    """The gradient of the active taps' blocks, with zeros for the taps that read nothing."""
    if len(active) == n_taps:
        return grad
    c_out = grad.shape[0]
    full = grad.new_zeros((c_out, n_taps, c_in))
    full[:, list(active)] = grad.view(c_out, len(active), c_in)
    return full.view(c_out, -1)


def _input_grad_taps(w: torch.Tensor, shifts: tuple[int, ...], active: tuple[int, ...]
                     ) -> tuple[torch.Tensor, tuple[int, ...]]:
    """``dx[u] = Σ_j W_jᵀ dh[u - s_j]`` as one product: the blocks ``W_jᵀ`` stacked
    ``(C_in, J'·C_out)`` and the shifts of the gradient's stack. Each run of shifts is
    reversed, so that the negated shifts run upwards again (one strided copy per run)."""
    c_out = w.shape[0]
    order = [k for start, run, _ in _runs(tuple(shifts[j] for j in active))
             for k in reversed(range(start, start + run))]
    w_t = w.view(c_out, len(active), -1)[:, order].permute(2, 1, 0).reshape(-1, len(order) * c_out)
    return w_t, tuple(-shifts[active[k]] for k in order)


def _active(shifts: tuple[int, ...], frames: int) -> tuple[int, ...]:
    """The taps that read at least one frame of a ``frames``-long video."""
    return tuple(j for j, s in enumerate(shifts) if abs(s) < frames)


def _shifted_stack(x: torch.Tensor, shifts: tuple[int, ...]) -> torch.Tensor:
    """``(B, J·C, T)``: block ``j`` is ``x[..., t + shifts[j]]``, zero outside ``[0, T)``.

    One zero-padded copy of ``x``, then one strided copy per run of equally spaced shifts
    (``-d, 0, d`` is one run, the dual-dilated ``-a, 0, a, -b, b`` two)."""
    batch, channels, frames = x.shape
    margin = max(abs(s) for s in shifts)
    padded = torch.nn.functional.pad(x, (margin, margin)) if margin else x
    row, col = padded.stride(0), padded.stride(1)
    stack = x.new_empty((batch, len(shifts), channels, frames))
    for start, run, step in _runs(shifts):
        view = padded.as_strided((batch, run, channels, frames), (row, step, col, 1),
                                 padded.storage_offset() + margin + shifts[start])
        stack[:, start:start + run].copy_(view)
    return stack.view(batch, len(shifts) * channels, frames)


def _runs(shifts: tuple[int, ...]) -> list[tuple[int, int, int]]:
    """``(start, length, step)`` of the maximal runs of ``shifts`` that rise by equal steps."""
    runs, start = [], 0
    while start < len(shifts):
        run, step = 1, 0
        if start + 1 < len(shifts) and shifts[start + 1] > shifts[start]:
            step = shifts[start + 1] - shifts[start]
            while start + run < len(shifts) and shifts[start + run] - shifts[start + run - 1] == step:
                run += 1
        runs.append((start, run, step))
        start += run
    return runs


def _affine(base: torch.Tensor, w: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """``base + w @ x[b]`` for every ``b`` (``base`` a column or a ``(B, M, T)`` tensor)."""
    if x.shape[0] == 1:
        return torch.addmm(base[0] if base.dim() == 3 else base, w, x[0])[None]
    return torch.matmul(w, x).add_(base)


def residual_layer(x: torch.Tensor, taps: torch.Tensor, bias: torch.Tensor,
                   shifts: tuple[int, ...], pointwise_conv: torch.nn.Conv1d | None,
                   p: float, training: bool) -> torch.Tensor:
    """``x + dropout(pointwise(relu(conv(x))))`` through :class:`ResidualTapLayer`; the keep
    mask is drawn as :func:`dropout` draws it, so the random stream is the same."""
    w1 = b1 = None
    if pointwise_conv is not None:
        w1, b1 = pointwise_conv.weight[:, :, 0], pointwise_conv.bias
    keep = keep_mask(x.shape, p, x.device, x.dtype) if training and p > 0 else None
    return ResidualTapLayer.apply(x, taps, bias, w1, b1, keep, shifts)


@dataclass(frozen=True)
class TapParts:
    """One residual layer as the time-major kernels take it: ``x + dropout(pointwise(relu(
    Σ_j x[t + s_j] @ W_jᵀ + bias)))``. ``taps`` is ``(C, J·C)``, the ``W_j`` stacked along the
    input side, or a kernel-``J`` convolution's own ``(C, C, J)`` weight, which
    :meth:`stacked` stacks (the compiled stage does it outside autograd); ``p`` is the
    dropout rate in effect (0 outside training)."""

    taps: torch.Tensor
    bias: torch.Tensor
    shifts: tuple[int, ...]
    pointwise: torch.nn.Conv1d | None
    p: float

    def stacked(self) -> torch.Tensor:
        return _stack_taps(self.taps)

    def pointwise_weights(self) -> tuple[torch.Tensor | None, torch.Tensor | None]:
        """The 1×1's ``(C, C)`` weight and its bias, or ``(None, None)``."""
        if self.pointwise is None:
            return None, None
        return self.pointwise.weight[:, :, 0], self.pointwise.bias


def _stack_taps(taps: torch.Tensor) -> torch.Tensor:
    """:class:`TapParts`'s taps as input-stacked ``(C_out, J·C_in)``: a conv weight
    ``(C_out, C_in, J)`` stacked, stacked taps as they are."""
    return taps if taps.dim() == 2 else taps.permute(0, 2, 1).reshape(taps.shape[0], -1)


def time_major_layer(x: torch.Tensor, layer: TapParts, route: str) -> torch.Tensor:
    """:func:`residual_layer` for time-major ``x`` ``(B, T, C)``, through
    :class:`NativeTapLayer` on the ``native`` route in fp32, else :class:`TimeMajorTapLayer`.
    The keep mask is drawn channel-major and transposed (about 2 % of a step), so that every
    route drops the same elements on the same seed: the route changes the rounding, never the
    model."""
    w1, b1 = layer.pointwise_weights()
    taps = layer.stacked()
    if runs_compiled(x, route):
        return NativeTapLayer.apply(x, taps, layer.bias, w1, b1, native_dropout(x, layer.p),
                                    layer.shifts)
    keep = _time_major_keep(x, layer.p) if layer.p > 0 else None
    return TimeMajorTapLayer.apply(x, taps, layer.bias, w1, b1, keep, layer.shifts)


def _time_major_keep(x: torch.Tensor, p: float) -> torch.Tensor:
    """:func:`keep_mask` for time-major ``x`` ``(B, T, C)``, drawn channel-major (the order
    every route draws in) and transposed."""
    batch, frames, channels = x.shape
    return keep_mask(torch.Size((batch, channels, frames)), p, x.device, x.dtype
                     ).transpose(1, 2).contiguous()


def native_dropout(x: torch.Tensor, p: float) -> native.Dropout:
    """Dropout at rate ``p`` for the compiled layer on time-major ``x`` ``(B, T, C)``, drawn
    channel-major as :func:`keep_mask` draws it: at ``p = 0.5`` its random bytes themselves,
    which the C code unpacks."""
    if p == 0:
        return native.Dropout()
    if p == 0.5:
        return native.Dropout(bits=keep_bits(x.numel(), x.device), scale=2.0)
    return native.Dropout(keep=_time_major_keep(x, p))


def compiled_stage(x: torch.Tensor, layers: Sequence[TapParts]) -> torch.Tensor:
    """A stage's layers on one video's time-major rows ``x`` ``(1, T, C)`` through the
    compiled layer, as one autograd node (:class:`NativeStage`). Dropout is drawn layer by
    layer before it runs, the order in which the per-layer nodes draw it."""
    drops = tuple(native_dropout(x, layer.p) for layer in layers)
    weights: list[torch.Tensor | None] = []
    for layer in layers:
        weights += [layer.taps, layer.bias, *layer.pointwise_weights()]
    return NativeStage.apply(x, tuple(layer.shifts for layer in layers), drops, *weights)


class NativeStage(torch.autograd.Function):
    """Consecutive :class:`NativeTapLayer` layers of one video as one node, one C call each
    way (:func:`native.stage_forward`). Why: each layer as its own node costs about 75 µs of
    autograd and Python a step whatever the video's length, and each layer as its own C call
    about 25 µs more each way; here each layer writes its output straight into the
    zero-padded rows the next one reads (no copy), and the backward reuses one work buffer
    and two gradient buffers, which stay in the cache, instead of allocating three per layer
    (BENCHMARKS.md).

    ``weights`` are four per layer: taps (:class:`TapParts`), bias, and the 1×1's ``(C, C)``
    weight and bias or ``None``."""

    @staticmethod
    def forward(ctx: Any, x: torch.Tensor, shifts: tuple[tuple[int, ...], ...],
                drops: tuple[native.Dropout, ...], *weights: torch.Tensor | None
                ) -> torch.Tensor:
        layers = [native.StageLayer(_stack_taps(taps).contiguous(), bias.contiguous(),
                                    _contiguous(w1), _contiguous(b1), layer_shifts, drop)
                  for taps, bias, w1, b1, layer_shifts, drop in zip(
                      weights[0::4], weights[1::4], weights[2::4], weights[3::4], shifts,
                      drops, strict=True)]
        out, activations, rows = native.stage_forward(x.contiguous(), layers)
        # the C description points into these, and into the dropout's tensors
        ctx.save_for_backward(*activations, *(t for layer in layers
                                              for t in (layer.taps, layer.bias, layer.w1,
                                                        layer.b1)))
        ctx.rows, ctx.drops = rows, drops
        ctx.taps_dims = [w.dim() for w in weights[0::4]]
        return out

    @staticmethod
    def backward(ctx: Any, grad: torch.Tensor) -> tuple[torch.Tensor | None, ...]:
        _ = ctx.saved_tensors  # unpacked, so that autograd checks that nothing was changed
        g, layer_grads = native.stage_backward(ctx.rows, grad.contiguous())
        channels = grad.shape[2]
        grads: list[torch.Tensor | None] = []
        for (g_taps, g_b, g_w1, g_b1), dims in zip(layer_grads, ctx.taps_dims, strict=True):
            if dims == 3:
                g_taps = g_taps.view(channels, -1, channels).permute(0, 2, 1).contiguous()
            grads += [g_taps, g_b, g_w1, g_b1]
        return (g, None, None, *grads)


def _contiguous(t: torch.Tensor | None) -> torch.Tensor | None:
    return None if t is None else t.contiguous()


def runs_compiled(x: torch.Tensor, route: str) -> bool:
    """Whether the compiled layer computes ``x`` on ``route``: fp32 on the CPU (fp64, the
    tests' dtype, takes the eager time-major node)."""
    return route == "native" and x.dtype == torch.float32 and x.device.type == "cpu"


def runs_time_major(x: torch.Tensor, kernels: str, channels: int) -> bool:
    """Whether a stage of ``channels``-map layers on ``x`` runs time-major
    (:func:`gemm_route` is ``native`` or ``onednn`` and the layers stack taps, fp32 or fp64
    outside autocast)."""
    return kernels != "reference" and stacks_taps(x) and (
        gemm_route(kernels, x.device, channels) in ("native", "onednn"))


def stacks_taps(x: torch.Tensor) -> bool:
    """Whether :class:`ResidualTapLayer` computes ``x``'s layers: fp32 / fp64 outside
    autocast (under autocast the GEMMs run in its dtype through :class:`TapConv`)."""
    return compute_dtype(x) == x.dtype and x.dtype in (torch.float32, torch.float64)


def _matmul(w: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """``w @ x[b]`` for every ``b``; a plain GEMM for one video (faster than a batched one)."""
    return (w @ x[0])[None] if x.shape[0] == 1 else torch.matmul(w, x)


def _matmul_nt(g: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """``Σ_b g[b] @ x[b]ᵀ``: the weight gradient, summed over the batch."""
    if g.shape[0] == 1:
        return g[0] @ x[0].t()
    return torch.matmul(g, x.transpose(1, 2)).sum(dim=0)


def _add_shifted(y: torch.Tensor, z: torch.Tensor, shift: int) -> None:
    """``y[..., t] += z[..., t + shift]`` where ``t + shift`` is in range."""
    frames = y.shape[-1]
    if shift == 0:
        y += z
    elif shift > 0:
        y[..., : frames - shift] += z[..., shift:]
    else:
        y[..., -shift:] += z[..., : frames + shift]


def _set_shifted(out: torch.Tensor, g: torch.Tensor, shift: int) -> None:
    """``out[..., u] = g[..., u - shift]``, zero where ``u - shift`` is out of range."""
    frames = g.shape[-1]
    if shift == 0:
        out.copy_(g)
    elif shift > 0:
        out[..., shift:].copy_(g[..., : frames - shift])
        out[..., :shift].zero_()
    else:
        out[..., : frames + shift].copy_(g[..., -shift:])
        out[..., frames + shift:].zero_()


def conv_taps(weight: torch.Tensor, dilation: int) -> tuple[torch.Tensor, tuple[int, ...]]:
    """An ``nn.Conv1d`` kernel-3 weight ``(C_out, C_in, 3)`` as stacked taps and shifts."""
    c_out, c_in, _ = weight.shape
    return weight.permute(2, 0, 1).reshape(3 * c_out, c_in), (-dilation, 0, dilation)


def dilated_conv(x: torch.Tensor, conv: torch.nn.Conv1d) -> torch.Tensor:
    """``conv`` (kernel 3, padding = dilation) through :class:`TapConv`."""
    taps, shifts = conv_taps(conv.weight, conv.dilation[0])
    return TapConv.apply(x, taps, conv.bias, shifts, compute_dtype(x))


def _fused_branch_taps(conv_a: torch.nn.Conv1d, conv_b: torch.nn.Conv1d,
                       fuse: torch.nn.Conv1d) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Each branch's taps through the 1×1 fusion, ``taps[k] = F · W[:, :, k]``
    (``(3, C_out, C_in)`` each), and the fused bias."""
    c = conv_a.out_channels
    f = fuse.weight[:, :, 0]
    f_a, f_b = f[:, :c], f[:, c:]
    taps_a = torch.einsum("oc,cik->koi", f_a, conv_a.weight)
    taps_b = torch.einsum("oc,cik->koi", f_b, conv_b.weight)
    return taps_a, taps_b, f_a @ conv_a.bias + f_b @ conv_b.bias + fuse.bias


def fused_dual_conv(x: torch.Tensor, conv_a: torch.nn.Conv1d, conv_b: torch.nn.Conv1d,
                    fuse: torch.nn.Conv1d) -> torch.Tensor:
    """``fuse(cat(conv_a(x), conv_b(x)))`` as one :class:`TapConv`.

    Nothing non-linear sits between the two dilated convs and the 1×1 fusion, so the layer is
    one convolution with five taps (``-a, -b, 0, b, a``; three when ``a == b``): the fused
    weights ``F_a W_a`` and ``F_b W_b`` are computed from the parameters (tiny 64×64 products,
    differentiated by autograd), and the big product runs once instead of three times.
    """
    taps_a, taps_b, bias = _fused_branch_taps(conv_a, conv_b, fuse)
    da, db = conv_a.dilation[0], conv_b.dilation[0]
    if da == db:
        weights: Sequence[torch.Tensor] = [taps_a[0] + taps_b[0], taps_a[1] + taps_b[1],
                                           taps_a[2] + taps_b[2]]
        shifts: tuple[int, ...] = (-da, 0, da)
    else:
        weights = [taps_a[1] + taps_b[1], taps_a[0], taps_a[2], taps_b[0], taps_b[2]]
        shifts = (0, -da, da, -db, db)
    return TapConv.apply(x, torch.cat(weights), bias, shifts, compute_dtype(x))


def dual_conv_taps(conv_a: torch.nn.Conv1d, conv_b: torch.nn.Conv1d, fuse: torch.nn.Conv1d,
                   compiled: bool = False) -> tuple[torch.Tensor, torch.Tensor, tuple[int, ...]]:
    """``fuse(cat(conv_a(x), conv_b(x)))`` as one convolution: its taps stacked along the input
    side ``(C_out, J·C_in)`` (see :class:`ResidualTapLayer`), its bias and its shifts; folded
    in C (:class:`NativeDualTaps`) where ``compiled``."""
    da, db = conv_a.dilation[0], conv_b.dilation[0]
    fold = NativeDualTaps if compiled else DualTaps
    taps, bias = fold.apply(fuse.weight, fuse.bias, conv_a.weight, conv_a.bias,
                            conv_b.weight, conv_b.bias, da == db)
    return taps, bias, (-da, 0, da) if da == db else (-da, 0, da, -db, db)


class DualTaps(torch.autograd.Function):
    """The dual-dilated layer's fold (:func:`dual_conv_taps`): the taps ``F_a W_a[k]`` and
    ``F_b W_b[k]`` as input-side blocks (``-a, 0, a, -b, b``, the two centre taps summed; three
    blocks when ``a == b``) and the bias ``F_a b_a + F_b b_b + b_F``. Its backward is written
    out, a few small products: autograd's two dozen nodes for the same maths cost about
    0.13 ms more per layer and step, whatever the video's length."""

    @staticmethod
    def forward(ctx: Any, fuse_w: torch.Tensor, fuse_b: torch.Tensor, w_a: torch.Tensor,
                b_a: torch.Tensor, w_b: torch.Tensor, b_b: torch.Tensor, same: bool
                ) -> tuple[torch.Tensor, torch.Tensor]:
        c = w_a.shape[0]
        f_a, f_b = fuse_w[:, :c, 0], fuse_w[:, c:, 0]
        t_a = (f_a @ w_a.reshape(c, -1)).view(f_a.shape[0], -1, 3)  # (C_out, C_in, 3)
        t_b = (f_b @ w_b.reshape(c, -1)).view_as(t_a)
        if same:
            blocks = [t_a[:, :, k] + t_b[:, :, k] for k in range(3)]
        else:
            blocks = [t_a[:, :, 0], t_a[:, :, 1] + t_b[:, :, 1], t_a[:, :, 2], t_b[:, :, 0],
                      t_b[:, :, 2]]
        bias = torch.addmv(torch.addmv(fuse_b, f_a, b_a), f_b, b_b)
        ctx.save_for_backward(fuse_w, w_a, b_a, w_b, b_b)
        ctx.same = same
        return torch.cat(blocks, dim=1), bias

    @staticmethod
    def backward(ctx: Any, g_taps: torch.Tensor, g_bias: torch.Tensor
                 ) -> tuple[torch.Tensor | None, ...]:
        fuse_w, w_a, b_a, w_b, b_b = ctx.saved_tensors
        c, c_in = w_a.shape[:2]
        f_a, f_b = fuse_w[:, :c, 0], fuse_w[:, c:, 0]
        blocks = g_taps.view(g_taps.shape[0], -1, c_in)
        order_a, order_b = ((0, 1, 2), (0, 1, 2)) if ctx.same else ((0, 1, 2), (3, 1, 4))
        grads = []
        for f, w, b, order in ((f_a, w_a, b_a, order_a), (f_b, w_b, b_b, order_b)):
            g_t = blocks[:, list(order)].permute(0, 2, 1).reshape(f.shape[0], -1)
            grads.append((torch.addr(g_t @ w.reshape(c, -1).t(), g_bias, b),  # dF
                          (f.t() @ g_t).view_as(w), f.t() @ g_bias))  # dW, db
        (g_fa, g_wa, g_ba), (g_fb, g_wb, g_bb) = grads
        return (torch.cat([g_fa, g_fb], dim=1)[:, :, None], g_bias, g_wa, g_ba, g_wb, g_bb,
                None)


class NativeDualTaps(torch.autograd.Function):
    """:class:`DualTaps` as one call each way into the compiled layer (:mod:`.native`): the
    fold's dozen small products and copies cost about 0.3 ms per layer and step as eager
    ops. fp32, on the CPU."""

    @staticmethod
    def forward(ctx: Any, fuse_w: torch.Tensor, fuse_b: torch.Tensor, w_a: torch.Tensor,
                b_a: torch.Tensor, w_b: torch.Tensor, b_b: torch.Tensor, same: bool
                ) -> tuple[torch.Tensor, torch.Tensor]:
        weights = [t.contiguous() for t in (fuse_w, fuse_b, w_a, b_a, w_b, b_b)]
        ctx.save_for_backward(*weights)
        ctx.same = same
        return native.dual_fold(*weights, same)

    @staticmethod
    def backward(ctx: Any, g_taps: torch.Tensor, g_bias: torch.Tensor
                 ) -> tuple[torch.Tensor | None, ...]:
        fuse_w, _, w_a, b_a, w_b, b_b = ctx.saved_tensors
        g_bias = g_bias.contiguous()
        g_fuse, g_wa, g_ba, g_wb, g_bb = native.dual_fold_backward(
            fuse_w, w_a, b_a, w_b, b_b, ctx.same, g_taps.contiguous(), g_bias)
        return g_fuse, g_bias, g_wa, g_ba, g_wb, g_bb, None


def pointwise(x: torch.Tensor, conv: torch.nn.Conv1d) -> torch.Tensor:
    """A 1×1 ``nn.Conv1d`` as a matrix product (the conv path is slower for 1×1)."""
    return torch.matmul(conv.weight[:, :, 0], x) + conv.bias[:, None]


def dropout(x: torch.Tensor, p: float, training: bool) -> torch.Tensor:
    """Inverted dropout whose keep mask costs one random bit per element at ``p = 0.5``."""
    if not training or p == 0:
        return x
    return x * keep_mask(x.shape, p, x.device, x.dtype)


def keep_mask(shape: torch.Size, p: float, device: torch.device, dtype: torch.dtype
              ) -> torch.Tensor:
    """Inverted dropout's multiplier: ``1 / (1 - p)`` with probability ``1 - p``, else 0.

    ``bernoulli_`` draws a float per element, the single most expensive op of a CPU step.
    A random byte holds eight fair coin flips, so ``p = 0.5`` unpacks bytes into bits: an exact
    Bernoulli(0.5) mask. Other rates compare uniform floats against ``p``.
    """
    if p == 0.5:
        n = math.prod(shape)
        keep = _bit_table(device, dtype).index_select(0, keep_bits(n, device).long())
        return keep.view(-1)[:n].view(shape)
    keep = torch.rand(shape, device=device) >= p
    return keep.to(dtype) * (1.0 / (1.0 - p))


def keep_bits(n: int, device: torch.device) -> torch.Tensor:
    """The random bytes of a ``p = 0.5`` keep mask of ``n`` elements, ``(⌈n / 8⌉,)``
    uint8: bit ``i & 7`` of byte ``i >> 3`` keeps element ``i``. They are drawn as full-range
    int64s, eight bytes a draw: drawing each byte on its own (``randint(0, 256)``) cost
    six times as long, 2-3 % of a CPU step."""
    draws = torch.empty((n + 63) // 64, dtype=torch.int64, device=device)
    return draws.random_(-2 ** 63, None).view(torch.uint8)[:(n + 7) // 8]


_BIT_TABLES: dict[tuple[torch.device, torch.dtype], torch.Tensor] = {}


def _bit_table(device: torch.device, dtype: torch.dtype) -> torch.Tensor:
    """Row ``b`` holds byte ``b``'s eight bits times 2 (the keep scale at ``p = 0.5``)."""
    key = (device, dtype)
    if key not in _BIT_TABLES:
        bits = (torch.arange(256)[:, None] >> torch.arange(8)) & 1
        _BIT_TABLES[key] = (bits * 2).to(device=device, dtype=dtype)
    return _BIT_TABLES[key]
