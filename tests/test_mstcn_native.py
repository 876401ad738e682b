"""The compiled MS-TCN layer (native.py, taplayer.c) computes what the eager layers compute,
and its build is keyed by content and never served damaged."""

from __future__ import annotations

import os
import subprocess

import pytest
import torch

from gesturebench.errors import GestureBenchError
from gesturebench_mstcn import kernels, native

needs_native = pytest.mark.skipif(not native.available(),
                                  reason=f"no compiled layer: {native.unavailable_reason()}")


def _reference(x, taps, bias, w1, b1, keep, shifts):
    """The eager time-major layer in float64: output and the gradients of every input."""
    leaves = [t.double().requires_grad_() for t in (x, taps, bias)]
    leaves += [None if t is None else t.double().requires_grad_() for t in (w1, b1)]
    out = kernels.TimeMajorTapLayer.apply(*leaves, None if keep is None else keep.double(),
                                          shifts)
    return out, leaves


def _layer(batch, frames, channels, shifts, pointwise, seed=0):
    torch.manual_seed(seed)
    x = torch.randn(batch, frames, channels)
    taps = torch.randn(channels, len(shifts) * channels) / channels ** 0.5
    bias = torch.randn(channels)
    w1 = torch.randn(channels, channels) / channels ** 0.5 if pointwise else None
    b1 = torch.randn(channels) if pointwise else None
    return x, taps, bias, w1, b1


@needs_native
@pytest.mark.parametrize(("batch", "frames", "channels", "shifts", "pointwise"), [
    (1, 2000, 64, (-4, 0, 4), True),       # an R layer at the fold's length
    (1, 300, 64, (-512, -1, 0, 1, 512), False),  # a PG layer, a shift longer than the video
    (2, 101, 32, (-8, -2, 0, 2, 8), False),
    (1, 13, 16, (-2, 0, 2), True),
    (3, 7, 48, (-1, 0, 1), True),
    (1, 1, 64, (-1, 0, 1), True),           # one frame: only the centre tap reads data
    (1, 6, 64, (-6, 0, 6), True),           # a shift exactly as long as the video
])
@pytest.mark.parametrize("dropout", ["none", "keep", "bits"])
@pytest.mark.parametrize("threads", [1, 2])
def test_the_compiled_layer_equals_the_eager_layer(batch, frames, channels, shifts, pointwise,
                                                   dropout, threads):
    """Output and every gradient against the float64 eager layer, within fp32 rounding, for
    each way dropout reaches C (none, a multiplier tensor, the random bytes) and 1 or 2
    threads (rows and frames split between them)."""
    x, taps, bias, w1, b1 = _layer(batch, frames, channels, shifts, pointwise)
    drop, keep = native.Dropout(), None
    if dropout != "none":
        p = 0.5 if dropout == "bits" else 0.3
        shape = torch.Size((batch, channels, frames))
        torch.manual_seed(1)
        keep = kernels.keep_mask(shape, p, x.device, x.dtype).transpose(1, 2).contiguous()
        torch.manual_seed(1)
        drop = (native.Dropout(bits=kernels.keep_bits(shape.numel(), x.device), scale=2.0)
                if dropout == "bits" else native.Dropout(keep=keep))
    expected, leaves = _reference(x, taps, bias, w1, b1, keep, shifts)
    grad = torch.randn_like(x)
    expected.backward(grad.double())
    previous = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        mine = [t if t is None else t.clone().requires_grad_() for t in (x, taps, bias, w1, b1)]
        out = kernels.NativeTapLayer.apply(*mine, drop, shifts)
        out.backward(grad)
    finally:
        torch.set_num_threads(previous)
    assert out.dtype == torch.float32 and out.shape == x.shape
    _close(out, expected, "out")
    for name, got, want in zip(("x", "taps", "bias", "w1", "b1"), mine, leaves, strict=True):
        if want is not None:
            _close(got.grad, want.grad, name)


def _close(got, want, name):
    scale = want.abs().max().item()
    torch.testing.assert_close(got.double(), want.detach(), rtol=1e-4,
                               atol=2e-6 * max(scale, 1.0), msg=name)


@needs_native
def test_random_bytes_drop_the_elements_of_the_eager_mask():
    """Unpacked in C, ``p = 0.5``'s random bytes keep exactly the elements that
    :func:`~kernels.keep_mask` keeps from the same bytes: the two outputs are equal bit for
    bit, so the compiled route drops what the eager routes drop on a seed."""
    for frames in (1, 5, 8, 13, 301):
        x, taps, bias, w1, b1 = _layer(2, frames, 32, (-2, 0, 2), True)
        shape = torch.Size((2, 32, frames))
        torch.manual_seed(4)
        bits = kernels.keep_bits(shape.numel(), x.device)
        torch.manual_seed(4)
        keep = kernels.keep_mask(shape, 0.5, x.device, x.dtype).transpose(1, 2).contiguous()
        by_bits = native.forward(x, 2, (-2, 0, 2), taps, bias, w1, b1,
                                 native.Dropout(bits=bits, scale=2.0))
        by_keep = native.forward(x, 2, (-2, 0, 2), taps, bias, w1, b1,
                                 native.Dropout(keep=keep))
        for a, b in zip(by_bits, by_keep, strict=True):
            assert torch.equal(a, b)
        hidden, out = by_bits[1], by_bits[2]
        assert torch.allclose(out, x + keep * (hidden @ w1.t() + b1), rtol=1e-5, atol=1e-5)


@needs_native
@pytest.mark.parametrize("channels", [16, 48, 64])
def test_the_saved_relu_output_is_the_same_stored_either_way(channels):
    """The forward stores the ReLU output past the caches where it starts on a 64-byte
    boundary, and plainly where it does not: both give the same tensors bit for bit, and the
    backward reads either the same."""
    x, taps, bias, w1, b1 = _layer(1, 301, channels, (-4, 0, 4), True)
    drop = native.Dropout(bits=kernels.keep_bits(x.numel(), x.device), scale=2.0)
    room = torch.empty(x.numel() + 16)
    shift = 1 if room.data_ptr() % 64 == 0 else 0
    misaligned = room[shift:shift + x.numel()].view_as(x)
    assert misaligned.data_ptr() % 64 != 0
    aligned = native.forward(x, 4, (-4, 0, 4), taps, bias, w1, b1, drop)
    assert aligned[1].data_ptr() % 64 == 0
    plain = native.forward(x, 4, (-4, 0, 4), taps, bias, w1, b1, drop, hidden=misaligned)
    assert plain[1].data_ptr() == misaligned.data_ptr()
    for a, b in zip(aligned, plain, strict=True):
        assert torch.equal(a, b)
    grad = torch.randn_like(x)
    for a, b in zip(native.backward(aligned[0], 301, (-4, 0, 4), taps, aligned[1], w1, drop,
                                    grad),
                    native.backward(plain[0], 301, (-4, 0, 4), taps, plain[1], w1, drop, grad),
                    strict=True):
        assert torch.equal(a, b)


@needs_native
def test_a_fit_on_the_compiled_route_records_it():
    import gesturebench

    head = gesturebench.create_head("mstcn++", in_dim=6, num_classes=3, epochs=1,
                                    num_layers_pg=3, num_layers_r=2, num_r=1,
                                    kernels="fused-native")
    stats = head.fit([torch.randn(40, 6).numpy()], [torch.randint(0, 3, (40,)).numpy()])
    assert stats["numerics"]["conv"] == "compiled layer, time-major, fp32 (C, -march=native)"
    eager = gesturebench.create_head("mstcn++", in_dim=6, num_classes=3, epochs=1,
                                     num_layers_pg=3, num_layers_r=2, num_r=1, num_f_maps=10)
    stats = eager.fit([torch.randn(40, 6).numpy()], [torch.randint(0, 3, (40,)).numpy()])
    assert not stats["numerics"]["conv"].startswith("compiled")  # 10 maps: no C code for it


def test_fused_native_says_why_it_cannot_run(monkeypatch):
    monkeypatch.setattr(native, "available", lambda: False)
    monkeypatch.setattr(native, "unavailable_reason", lambda: "no C compiler: 'cc'")
    with pytest.raises(GestureBenchError, match="no C compiler"):
        kernels.gemm_route("fused-native", torch.device("cpu"), 64)
    assert kernels.gemm_route("fused", torch.device("cpu"), 64) in ("onednn", "mkl")


# ---- the build ------------------------------------------------------------------------------

needs_cc = pytest.mark.skipif(subprocess.run(["sh", "-c", "command -v cc"],
                                             capture_output=True).returncode != 0,
                              reason="no C compiler")


@needs_cc
def test_a_damaged_build_is_rebuilt_not_loaded(tmp_path, monkeypatch):
    """The build is named by the sha256 of its bytes: a changed byte makes it a stranger,
    deleted and compiled again."""
    monkeypatch.setenv("GESTUREBENCH_CACHE", str(tmp_path))
    first = native._built()
    assert first.parent.parent == tmp_path / "derived" / "mstcn-native"
    assert native._built() == first  # intact: served as it is, not compiled again
    data = bytearray(first.read_bytes())
    data[len(data) // 2] ^= 0xFF
    first.write_bytes(bytes(data))
    killed = first.parent / ".taplayer.abc123.so"  # what a build killed half-way leaves
    killed.write_bytes(b"half")
    os.utime(killed, (0, 0))
    again = native._built()
    assert again.exists() and again.read_bytes() != bytes(data)
    assert again.name == f"taplayer-{native.file_sha256(again)[:16]}.so"
    assert [p.name for p in again.parent.iterdir()] == [again.name]  # no temporary left


@needs_cc
def test_the_build_is_keyed_by_its_source_compiler_and_cpu(tmp_path, monkeypatch):
    monkeypatch.setenv("GESTUREBENCH_CACHE", str(tmp_path))
    base, source = native.build_dir(), native.SOURCE
    changed = tmp_path / "taplayer.c"
    changed.write_text(source.read_text() + "\n/* a changed source */\n")
    monkeypatch.setattr(native, "SOURCE", changed)
    assert native.build_dir() != base
    monkeypatch.setattr(native, "SOURCE", source)
    assert native.build_dir() == base
    monkeypatch.setattr(native, "_cpu_flags", lambda: "another CPU")
    assert native.build_dir() != base


def test_a_missing_or_failing_compiler_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setenv("GESTUREBENCH_CACHE", str(tmp_path))
    monkeypatch.setenv("CC", "no-such-compiler-here")
    with pytest.raises(RuntimeError, match="no C compiler: 'no-such-compiler-here'"):
        native._built()
    fake = tmp_path / "fakecc"
    fake.write_text("#!/bin/sh\nif [ \"$1\" = --version ]; then echo fakecc 1; exit 0; fi\n"
                    "echo 'taplayer.c:1: error: nope' >&2; exit 1\n")
    fake.chmod(0o755)
    monkeypatch.setenv("CC", str(fake))
    with pytest.raises(RuntimeError, match="could not build taplayer.c: taplayer.c:1: error"):
        native._built()
    leftovers = [p for p in (tmp_path / "derived").rglob("*") if p.is_file()]
    assert leftovers == []  # nothing half-written


def test_the_cache_commands_leave_the_build_alone(tmp_path, monkeypatch):
    """``cache verify`` must not call the build's folder damage (it is not a stage entry)."""
    from gesturebench.cache import Cache, verify_cache

    monkeypatch.setenv("GESTUREBENCH_CACHE", str(tmp_path))
    folder = tmp_path / "derived" / "mstcn-native" / "k"
    folder.mkdir(parents=True)
    (folder / "taplayer-0.so").write_bytes(b"x")
    report = verify_cache(Cache(tmp_path))
    assert not report.removed and (folder / "taplayer-0.so").exists()
    assert os.listdir(folder) == ["taplayer-0.so"]


@needs_native
@pytest.mark.parametrize("same", [True, False])
@pytest.mark.parametrize("channels", [16, 64])
def test_the_compiled_fold_equals_the_eager_fold(same, channels):
    """The dual-dilated layer's fold in C (taps, bias and the six gradients) against
    :class:`~kernels.DualTaps` in float64."""
    torch.manual_seed(0)
    c = channels
    shapes = ((c, 2 * c, 1), (c,), (c, c, 3), (c,), (c, c, 3), (c,))
    weights = [torch.randn(shape) / c ** 0.5 for shape in shapes]
    mine = [w.clone().requires_grad_() for w in weights]
    ref = [w.double().requires_grad_() for w in weights]
    taps, bias = kernels.NativeDualTaps.apply(*mine, same)
    taps_r, bias_r = kernels.DualTaps.apply(*ref, same)
    _close(taps, taps_r, "taps")
    _close(bias, bias_r, "bias")
    g_taps, g_bias = torch.randn_like(taps), torch.randn_like(bias)
    (taps * g_taps).sum().add((bias * g_bias).sum()).backward()
    (taps_r * g_taps.double()).sum().add((bias_r * g_bias.double()).sum()).backward()
    for name, a, b in zip(("fuse_w", "fuse_b", "w_a", "b_a", "w_b", "b_b"), mine, ref,
                          strict=True):
        _close(a.grad, b.grad, name)


def _stage_outputs(stage, x, per_layer):
    """A stage's layers on ``x`` as one :class:`~kernels.NativeStage` node, or layer by layer
    through :class:`~kernels.NativeTapLayer`: the output and every gradient."""
    x = x.clone().requires_grad_()
    torch.manual_seed(3)
    parts = [layer.tap_parts(True) for layer in stage.layers]
    if per_layer:
        out = x
        for layer in parts:
            out = kernels.time_major_layer(out, layer, "native")
    else:
        out = kernels.compiled_stage(x, parts)
    out.backward(torch.linspace(-1, 1, out.numel()).view_as(out))
    grads = [x.grad] + [p.grad for p in stage.layers.parameters()]
    for p in stage.layers.parameters():
        p.grad = None
    return out.detach(), grads


@needs_native
@pytest.mark.parametrize("kind", ["refinement", "prediction"])
@pytest.mark.parametrize("frames", [1, 9, 300])
@pytest.mark.parametrize("p", [0.5, 0.3, 0.0])
@pytest.mark.parametrize("threads", [1, 2])
def test_a_compiled_stage_is_its_layers_one_by_one(kind, frames, p, threads):
    """One node for a stage's layers (each writing into the next one's padded rows, the
    backward reusing its buffers) computes the layers' nodes one by one bit for bit, dropout
    included: outputs and every gradient, for both stage kinds, videos shorter than the
    longest dilation, 1 and 2 threads, in training and (p = 0) not."""
    from gesturebench_mstcn.layers import PredictionGeneration, SingleStage

    torch.manual_seed(0)
    cls = PredictionGeneration if kind == "prediction" else SingleStage
    stage = cls(7, 32, 4, 6, p)
    stage.train(p > 0)
    x = torch.randn(1, frames, 32)
    previous = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        whole, grads = _stage_outputs(stage, x, per_layer=False)
        layered, expected = _stage_outputs(stage, x, per_layer=True)
    finally:
        torch.set_num_threads(previous)
    assert torch.equal(whole, layered)
    for got, want in zip(grads, expected, strict=True):
        assert torch.equal(got, want)


@needs_native
def test_a_fit_runs_its_stages_as_one_node_each(monkeypatch):
    """A one-video fit on the compiled route calls :func:`~kernels.compiled_stage` once per
    stage and step; a padded batch (a mask) runs its layers one by one."""
    import gesturebench

    calls = []
    real = kernels.compiled_stage
    monkeypatch.setattr(kernels, "compiled_stage",
                        lambda x, layers: calls.append(len(layers)) or real(x, layers))
    head = gesturebench.create_head("mstcn++", in_dim=6, num_classes=3, epochs=1,
                                    num_layers_pg=3, num_layers_r=2, num_r=2)
    videos = [torch.randn(n, 6).numpy() for n in (40, 31)]
    head.fit(videos, [torch.randint(0, 3, (len(v),)).numpy() for v in videos])
    assert calls == [3, 2, 2] * 2
    calls.clear()
    batched = gesturebench.create_head("mstcn++", in_dim=6, num_classes=3, epochs=1,
                                       num_layers_pg=3, num_layers_r=2, num_r=2, batch_size=2)
    batched.fit(videos, [torch.randint(0, 3, (len(v),)).numpy() for v in videos])
    assert calls == []


@needs_native
def test_a_compiled_stage_node_guards_its_saved_rows():
    """The stage node's saved rows and weights are autograd's saved tensors: a second
    backward, or a weight changed in place before the backward, is refused as for any node."""
    from gesturebench_mstcn.layers import SingleStage

    torch.manual_seed(0)
    stage = SingleStage(7, 16, 4, 3, 0.5).train()
    x = torch.randn(1, 40, 16, requires_grad=True)
    out = kernels.compiled_stage(x, [layer.tap_parts(True) for layer in stage.layers])
    out.sum().backward()
    with pytest.raises(RuntimeError, match="second time"):
        out.sum().backward()
    out = kernels.compiled_stage(x, [layer.tap_parts(True) for layer in stage.layers])
    with torch.no_grad():
        stage.layers[1].conv_1x1.weight.add_(1.0)
    with pytest.raises(RuntimeError, match="inplace operation"):
        out.sum().backward()
