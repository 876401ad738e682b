"""The fused MS-TCN kernels compute what nn.Conv1d / nn.Dropout compute."""

from __future__ import annotations

import pytest
import torch

import gesturebench
from gesturebench.errors import GestureBenchError
from gesturebench_mstcn import kernels, native
from gesturebench_mstcn.base import collate
from gesturebench_mstcn.layers import DilatedResidualLayer

#: the fused kernels' routes, each forced, so that every one is tested on every CPU (the
#: compiled layer where it builds: a C compiler and AVX-512; tests/test_mstcn_native.py)
ROUTES = ["fused-mkl", "fused-onednn"] + (["fused-native"] if native.available() else [])


def pair(name: str, kernels: str = "fused", **options):
    """A head with fused kernels and one with reference kernels, holding the same weights."""
    fused = gesturebench.create_head(name, in_dim=6, num_classes=4, dropout=0.0,
                                     kernels=kernels, **options)
    reference = gesturebench.create_head(name, in_dim=6, num_classes=4, dropout=0.0,
                                         kernels="reference", **options)
    reference.load_state_dict(fused.state_dict())
    return fused.double(), reference.double()


@pytest.mark.parametrize("shifts", [(-1, 0, 1), (0, -2, 2, -8, 8), (-4, 0, 4), (-9, 0, 9),
                                    (0, -3, 3, -20, 20)])
@pytest.mark.parametrize("batch", [1, 2])
def test_tap_conv_gradients_are_exact(shifts, batch):
    """gradcheck against finite differences, with shifts shorter and longer than the video."""
    torch.manual_seed(0)
    x = torch.randn(batch, 3, 9, dtype=torch.float64, requires_grad=True)
    w = torch.randn(len(shifts) * 2, 3, dtype=torch.float64, requires_grad=True)
    b = torch.randn(2, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(
        lambda x, w, b: kernels.TapConv.apply(x, w, b, shifts, torch.float64), (x, w, b))


def test_time_major_stage_input_is_the_1x1_conv():
    """gradcheck of a stage's time-major 1×1 in (features to rows), and in fp32 (oneDNN where
    torch has it) its rows and weight gradient against ``nn.Conv1d``."""
    torch.manual_seed(0)
    args = [torch.randn(shape, dtype=torch.float64, requires_grad=True)
            for shape in ((1, 5, 7), (3, 5), (3,))]
    assert torch.autograd.gradcheck(kernels.TimeMajorInput.apply, args)
    conv = torch.nn.Conv1d(40, 16, 1)
    x = torch.randn(1, 40, 300)
    rows = kernels.TimeMajorInput.apply(x, conv.weight[:, :, 0], conv.bias)
    expected = conv(x)
    torch.testing.assert_close(rows, expected.transpose(1, 2))
    grad = torch.randn_like(rows)
    ours = torch.autograd.grad(rows, [conv.weight, conv.bias], grad)
    reference = torch.autograd.grad(expected, [conv.weight, conv.bias], grad.transpose(1, 2))
    for a, b in zip(ours, reference, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-4)


def test_onednn_operands_are_row_major_or_transposed():
    """oneDNN reads row-major operands and transposed views in place; any other strides are
    copied first (its reference kernel for them is thousands of times slower), and a sliced
    video's features give the same rows as contiguous ones."""
    base = torch.randn(6, 10)
    transposed = base.t()
    assert kernels.onednn_operand(base) is base
    assert kernels.onednn_operand(transposed) is transposed
    sliced = base[:, ::2]
    copied = kernels.onednn_operand(sliced)
    assert copied.is_contiguous() and torch.equal(copied, sliced)
    conv = torch.nn.Conv1d(6, 4, 1)
    x = torch.randn(1, 6, 40)
    with torch.no_grad():
        rows = kernels.TimeMajorInput.apply(x[:, :, ::2], conv.weight[:, :, 0], conv.bias)
        torch.testing.assert_close(rows, conv(x[:, :, ::2]).transpose(1, 2))


@pytest.mark.parametrize("same", [True, False])
def test_dual_taps_fold_gradients_are_exact(same):
    """gradcheck of the dual-dilated layer's fold (hand-written backward), and its taps and bias
    against the two convolutions and the 1×1 fusion they replace."""
    torch.manual_seed(0)
    c, c_out = 3, 2
    args = [torch.randn(shape, dtype=torch.float64, requires_grad=True)
            for shape in ((c_out, 2 * c, 1), (c_out,), (c, c, 3), (c,), (c, c, 3), (c,))]
    assert torch.autograd.gradcheck(lambda *a: kernels.DualTaps.apply(*a, same), args)
    conv_a, conv_b = (torch.nn.Conv1d(c, c, 3, padding=d, dilation=d).double()
                      for d in ((2, 2) if same else (1, 4)))
    fuse = torch.nn.Conv1d(2 * c, c_out, 1).double()
    x = torch.randn(1, c, 11, dtype=torch.float64)
    taps, bias, shifts = kernels.dual_conv_taps(conv_a, conv_b, fuse)
    expected = fuse(torch.cat([conv_a(x), conv_b(x)], dim=1))
    stacked = torch.cat([torch.nn.functional.pad(x, (8, 8))[..., 8 + s:8 + s + 11]
                         for s in shifts], dim=1)
    torch.testing.assert_close(taps @ stacked[0] + bias[:, None], expected[0])


@pytest.mark.parametrize("shifts", [(-1, 0, 1), (0, -2, 2, -8, 8), (-9, 0, 9), (-2, 0, 2)])
@pytest.mark.parametrize("batch", [1, 2])
@pytest.mark.parametrize("pointwise", [True, False])
@pytest.mark.parametrize("dropout", [True, False])
@pytest.mark.parametrize("node", [kernels.ResidualTapLayer, kernels.TimeMajorTapLayer])
def test_residual_layer_gradients_are_exact(shifts, batch, pointwise, dropout, node):
    """gradcheck of the whole-layer nodes (stacked taps, ReLU, optional 1×1 and dropout mask,
    residual), channel-major ``(B, C, T)`` and time-major ``(B, T, C)``, with shifts shorter
    and longer than the video."""
    torch.manual_seed(0)
    c, frames = 3, 9
    shape = (batch, frames, c) if node is kernels.TimeMajorTapLayer else (batch, c, frames)
    x = torch.randn(shape, dtype=torch.float64, requires_grad=True)
    taps = torch.randn(c, len(shifts) * c, dtype=torch.float64, requires_grad=True)
    b = torch.randn(c, dtype=torch.float64, requires_grad=True)
    w1 = torch.randn(c, c, dtype=torch.float64, requires_grad=True) if pointwise else None
    b1 = torch.randn(c, dtype=torch.float64, requires_grad=True) if pointwise else None
    keep = (torch.rand(shape) > 0.5).double() * 2 if dropout else None
    inputs = tuple(t for t in (x, taps, b, w1, b1) if t is not None)

    def layer(*args):
        x, taps, b, *rest = args
        w1, b1 = rest if rest else (None, None)
        return node.apply(x, taps, b, w1, b1, keep, shifts)

    assert torch.autograd.gradcheck(layer, inputs)


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
@pytest.mark.parametrize("dilation", [1, 4, 64])
def test_time_major_layer_with_dropout_equals_conv1d(dtype, dilation):
    """With a dropout mask on, the time-major node computes ``x + keep * conv_1x1(relu(
    conv(x)))`` of ``nn.Conv1d`` on the transposed input, outputs and every gradient; in fp32
    its products run through oneDNN (where torch has it), within fp32 rounding."""
    torch.manual_seed(0)
    layer = DilatedResidualLayer(8, dilation, 0.5, impl="fused-onednn").to(dtype).train()
    x = torch.randn(2, 8, 150, dtype=dtype, requires_grad=True)
    torch.manual_seed(5)
    got = layer.time_major(x.transpose(1, 2), None)
    torch.manual_seed(5)
    keep = kernels.keep_mask(x.shape, 0.5, x.device, dtype)  # drawn channel-major
    want = x + keep * layer.conv_1x1(torch.relu(layer.conv_dilated(x)))
    tol = {} if dtype == torch.float64 else {"rtol": 1e-4, "atol": 1e-4}
    torch.testing.assert_close(got.transpose(1, 2), want, **tol)
    g = torch.randn_like(want)
    params = [x, *layer.parameters()]
    grads_got = torch.autograd.grad(got.transpose(1, 2), params, g)
    grads_want = torch.autograd.grad(want, params, g)
    for a, b in zip(grads_got, grads_want, strict=True):
        torch.testing.assert_close(a, b, **tol)


@pytest.mark.parametrize("dropout", [0.5, 0.3])
def test_both_routes_drop_the_same_elements(dropout):
    """With dropout on and the same seed, the time-major route draws the channel-major
    route's masks: outputs and every gradient agree, so the CPU's route never changes the
    model, only the rounding."""
    results = []
    for route in ROUTES:
        head = gesturebench.create_head("mstcn++", in_dim=6, num_classes=4, dropout=dropout,
                                        num_layers_pg=4, num_layers_r=3,
                                        kernels=route).double().train()
        torch.manual_seed(0)
        x = torch.randn(1, 6, 50, dtype=torch.float64)
        y = torch.randint(0, 4, (1, 50))
        results.append(_seeded_step(head, x, y))
    _assert_same_step(*results)


@pytest.mark.parametrize("dropout", [0.5, 0.3])
def test_stacked_layers_follow_the_tap_conv_path_with_dropout(dropout, monkeypatch):
    """With dropout on, the whole-layer nodes draw the same masks as the per-op fused path
    (the random stream is consumed in the same order) and compute the same outputs and
    gradients."""
    head = gesturebench.create_head("mstcn++", in_dim=6, num_classes=4, dropout=dropout,
                                    num_layers_pg=4, num_layers_r=3,
                                    kernels="fused-mkl").double().train()
    x = torch.randn(1, 6, 50, dtype=torch.float64)
    y = torch.randint(0, 4, (1, 50))
    results = []
    for stacked in (True, False):
        monkeypatch.setattr(kernels, "stacks_taps", lambda _x, s=stacked: s)
        results.append(_seeded_step(head, x, y))
    _assert_same_step(*results)


def _seeded_step(head, x, y):
    """One forward and backward from random seed 3: the output and every gradient."""
    head.zero_grad()
    torch.manual_seed(3)
    out = head(x, None)
    head.loss(out, y, None).backward()
    return out.detach(), {k: p.grad.clone() for k, p in head.named_parameters()}


def _assert_same_step(first, *others):
    for second in others:
        torch.testing.assert_close(second[0], first[0])
        for key in first[1]:
            torch.testing.assert_close(second[1][key], first[1][key], msg=key)


@pytest.mark.parametrize("dilation", [1, 2, 8, 16])
def test_dilated_conv_equals_conv1d(dilation):
    torch.manual_seed(0)
    conv = torch.nn.Conv1d(5, 5, 3, padding=dilation, dilation=dilation).double()
    x = torch.randn(2, 5, 11, dtype=torch.float64)
    got = kernels.dilated_conv(x, conv)
    torch.testing.assert_close(got, conv(x))


def _outputs_loss_grads(heads, videos):
    x, y, mask = collate(videos)
    results = []
    for head in heads:
        head.train()
        head.zero_grad()
        out = head(x, mask)
        loss = head.loss(out, y, mask)
        loss.backward()
        results.append((out.detach(), loss.detach(),
                        {k: p.grad.clone() for k, p in head.named_parameters()}))
    return results


@pytest.mark.parametrize("kernels_name", ROUTES)
@pytest.mark.parametrize("name", ["mstcn++", "mstcn"])
@pytest.mark.parametrize("lengths", [[40], [1], [7], [40, 13, 3]])
def test_fused_head_equals_reference_head(name, lengths, kernels_name):
    """Outputs, loss and every parameter gradient agree, on a padded batch too, and on
    videos shorter than the largest dilations (1024 for MS-TCN++'s first layer), on either
    GEMM route (time-major in float64 computes with ``addmm``)."""
    options = {"num_layers_pg": 11} if name == "mstcn++" else {}
    fused, reference = pair(name, kernels_name, **options)
    torch.manual_seed(1)
    videos = [(torch.randn(6, n, dtype=torch.float64), torch.randint(0, 4, (n,)))
              for n in lengths]
    (out_f, loss_f, grad_f), (out_r, loss_r, grad_r) = _outputs_loss_grads(
        (fused, reference), videos)
    torch.testing.assert_close(out_f, out_r)
    torch.testing.assert_close(loss_f, loss_r)
    assert grad_f.keys() == grad_r.keys()
    for key in grad_r:
        torch.testing.assert_close(grad_f[key], grad_r[key], msg=key)


@pytest.mark.skipif(not torch.backends.mkldnn.is_available(), reason="torch without oneDNN")
@pytest.mark.parametrize("lengths", [[300], [40, 13, 3]])
def test_onednn_route_equals_reference_head_in_fp32(lengths):
    """The time-major routes' real oneDNN products and compiled layer (fp32 only) against
    ``nn.Conv1d``, outputs, loss and every gradient, within fp32 rounding; the MKL route within
    the same bound."""
    torch.manual_seed(1)
    videos = [(torch.randn(6, n), torch.randint(0, 4, (n,))) for n in lengths]
    heads = {}
    for k in (*ROUTES, "reference"):
        heads[k] = gesturebench.create_head("mstcn++", in_dim=6, num_classes=4, dropout=0.0,
                                            kernels=k)
        heads[k].load_state_dict(heads["fused-mkl"].state_dict())
    (_, loss_r, grad_r), *routes = _outputs_loss_grads(
        [heads["reference"], *(heads[k] for k in ROUTES)], videos)
    for _, loss, grads in routes:
        torch.testing.assert_close(loss, loss_r, rtol=1e-5, atol=1e-6)
        for key in grad_r:
            scale = grad_r[key].abs().max().item()
            torch.testing.assert_close(grads[key], grad_r[key], rtol=1e-3,
                                       atol=1e-4 * max(scale, 1e-3), msg=key)


def test_the_routes_fit_the_same_model():
    """A short fp32 fit on every route, dropout on, ends at the same losses and predictions,
    to fp32 rounding: the route is a speed choice, not a result."""
    torch.manual_seed(0)
    feats = [torch.randn(60, 6).numpy() for _ in range(3)]
    labels = [torch.randint(0, 3, (60,)).numpy() for _ in range(3)]
    fits = []
    for k in ROUTES:
        head = gesturebench.create_head("mstcn++", in_dim=6, num_classes=3, epochs=3,
                                        num_layers_pg=4, num_layers_r=3, num_r=2, kernels=k)
        fits.append((head.fit(feats, labels, seed=0), head.predict(feats)))
    (stats_a, pred_a), *others = fits
    for stats_b, pred_b in others:
        assert stats_a["loss"] == pytest.approx(stats_b["loss"], rel=1e-4)
        for a, b in zip(pred_a, pred_b, strict=True):
            assert (a == b).mean() > 0.95


def test_checkpoints_do_not_depend_on_the_kernels(tmp_path):
    fused = gesturebench.create_head("mstcn++", in_dim=6, num_classes=4)
    fused.save(tmp_path / "head.pt")
    reference = gesturebench.create_head("mstcn++", in_dim=6, num_classes=4,
                                         kernels="reference")
    reference.load(tmp_path / "head.pt")
    x = torch.randn(1, 6, 30)
    torch.testing.assert_close(reference.eval()(x), fused.eval()(x))


def test_bf16_autocast_follows_fp32():
    head = gesturebench.create_head("mstcn++", in_dim=32, num_classes=5).eval()
    x = torch.randn(1, 32, 300)
    with torch.no_grad():
        fp32 = head(x)
        with torch.autocast("cpu", dtype=torch.bfloat16):
            bf16 = head(x)
    assert bf16.dtype == torch.float32
    cosine = torch.nn.functional.cosine_similarity(bf16.flatten(), fp32.flatten(), dim=0)
    assert cosine > 0.99


@pytest.mark.parametrize("p", [0.5, 0.3])
def test_dropout_keeps_each_element_with_probability_one_minus_p(p):
    x = torch.ones(64, 1000)
    torch.manual_seed(0)
    out = kernels.dropout(x, p, training=True)
    scale = 1 / (1 - p)
    values = out.unique()
    assert len(values) == 2 and values[0] == 0
    assert values[1].item() == pytest.approx(scale)
    kept = (out > 0).double()
    n = kept.numel()
    # within 5 standard deviations of the binomial mean
    assert abs(kept.sum().item() - n * (1 - p)) < 5 * (n * p * (1 - p)) ** 0.5
    # neighbouring elements (bits of one byte at p = 0.5) are uncorrelated
    a, b = kept.flatten()[:-1], kept.flatten()[1:]
    assert abs(torch.corrcoef(torch.stack([a, b]))[0, 1].item()) < 5 / n ** 0.5
    torch.manual_seed(0)
    assert torch.equal(kernels.dropout(x, p, training=True), out)


def test_the_random_bytes_are_fair_in_every_bit_and_byte_position():
    """``p = 0.5``'s bytes come eight from each int64 draw: every bit of every byte position
    within a draw keeps half the elements (a draw whose top bit were fixed would fail)."""
    torch.manual_seed(0)
    n = 8 * 80_000
    raw = kernels.keep_bits(n, torch.device("cpu"))
    assert raw.dtype == torch.uint8 and raw.shape == ((n + 7) // 8,)
    bits = (raw.long()[:, None] >> torch.arange(8)) & 1  # (bytes, bit)
    by_position = bits.view(-1, 8, 8).double().mean(dim=0)  # (byte in the draw, bit)
    sd = (0.25 / (n // 64)) ** 0.5
    assert (by_position - 0.5).abs().max() < 5 * sd
    assert kernels.keep_bits(13, torch.device("cpu")).shape == (2,)


def test_dropout_is_the_identity_when_evaluating():
    x = torch.randn(3, 7)
    assert kernels.dropout(x, 0.5, training=False) is x
    assert kernels.dropout(x, 0.0, training=True) is x


def test_kernels_option_is_checked():
    with pytest.raises(GestureBenchError, match="kernels must be one of"):
        gesturebench.create_head("mstcn++", in_dim=6, num_classes=4, kernels="cuda")


def test_the_fit_records_which_kernels_computed_it():
    head = gesturebench.create_head("mstcn++", in_dim=6, num_classes=3, epochs=1,
                                    num_layers_pg=2, num_layers_r=2, num_r=1)
    stats = head.fit([torch.randn(20, 6).numpy()], [torch.randint(0, 3, (20,)).numpy()])
    numerics = stats["numerics"]
    cpu = torch.device("cpu")
    expected = {"native": "compiled layer, time-major, fp32 (C, -march=native)",
                "onednn": "tap products, time-major, oneDNN fp32 GEMMs",
                "mkl": "stacked-taps, fp32 GEMMs"}[kernels.gemm_route("fused", cpu, 64)]
    assert numerics["conv"] == expected and numerics["precision"] == "fp32"
    assert numerics["dispatch"] == torch.backends.cpu.get_cpu_capability()
    assert kernels.numerics("fused-mkl", "fp32", cpu, 64)["conv"] == "stacked-taps, fp32 GEMMs"
    assert kernels.numerics("fused-onednn", "fp32", cpu, 64)["conv"] == (
        "tap products, time-major, oneDNN fp32 GEMMs")
    assert kernels.numerics("fused", "bf16", cpu, 64)["conv"] == "tap-conv, bf16 GEMMs"
    assert kernels.numerics("fused-native", "bf16", cpu, 10)["conv"] == "tap-conv, bf16 GEMMs"
    assert kernels.numerics("reference", "fp32", cpu, 64)["conv"] == "nn.Conv1d"
    # 10 maps are not a width the compiled layer takes: the CPU's eager route, recorded so
    assert not kernels.numerics("fused", "fp32", cpu, 10)["conv"].startswith("compiled")


@pytest.mark.parametrize(("vendor", "capability", "route"), [
    ("AuthenticAMD", "AVX512", "onednn"), ("AuthenticAMD", "AVX2", "mkl"),
    ("GenuineIntel", "AVX512", "mkl"), ("", "AVX512", "mkl")])
@pytest.mark.parametrize("compiled", [False, True])
def test_the_default_route_follows_the_cpu(monkeypatch, vendor, capability, route, compiled):
    """``fused`` takes the compiled layer where it builds and takes the layer's width, else
    oneDNN on AMD's CPUs with AVX-512 (where MKL runs AVX2 code) and MKL elsewhere; a forced
    route holds on any CPU, and a GPU stays channel-major."""
    monkeypatch.setattr(kernels, "cpu_vendor", lambda: vendor)
    monkeypatch.setattr(torch.backends.cpu, "get_cpu_capability", lambda: capability)
    monkeypatch.setattr(torch.backends.mkldnn, "is_available", lambda: True)
    monkeypatch.setattr(native, "available", lambda: compiled)
    cpu = torch.device("cpu")
    assert kernels.gemm_route("fused", cpu, 64) == ("native" if compiled else route)
    assert kernels.gemm_route("fused", cpu, 10) == route  # a width the C layer has no code for
    assert kernels.gemm_route("fused-mkl", cpu, 64) == "mkl"
    assert kernels.gemm_route("fused-onednn", cpu, 64) == "onednn"
    assert kernels.gemm_route("fused", torch.device("cuda"), 64) == "mkl"
    if compiled:
        assert kernels.gemm_route("fused-native", cpu, 32) == "native"
    for device, maps in ((cpu, 10), (torch.device("cuda"), 64)) + (((cpu, 64),) if not compiled else ()):
        with pytest.raises(GestureBenchError, match="fused-native runs on the CPU"):
            kernels.gemm_route("fused-native", device, maps)
    x = torch.zeros(1, 4, 5)
    assert kernels.runs_time_major(x, "fused", 64) is (compiled or route == "onednn")
    assert not kernels.runs_time_major(x, "reference", 64)
    assert not kernels.runs_time_major(x.to(torch.bfloat16), "fused-onednn", 64)
