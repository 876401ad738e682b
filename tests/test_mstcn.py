"""The built-in heads: MS-TCN++ size, masks, loss, determinism, sample rate, checkpoints,
and that the temporal model really models time on synthetic features."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
import torch
from rich.progress import Progress

import gesturebench
from gesturebench.errors import DataError, GestureBenchError
from gesturebench.metrics import score
from gesturebench.plugins import registry
from gesturebench_mstcn.base import collate
from gesturebench_mstcn.loss import segmentation_loss

TINY = {"num_f_maps": 8, "num_layers_pg": 4, "num_layers_r": 3, "num_r": 2}


def n_params(module: torch.nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


def random_videos(lengths, dim, classes, seed=0):
    rng = np.random.default_rng(seed)
    feats = [rng.normal(size=(n, dim)).astype(np.float32) for n in lengths]
    labels = [rng.integers(0, classes, size=n) for n in lengths]
    return feats, labels


def piecewise_videos(n_videos, rng, classes=4, dim=16, noise=1.5):
    """Piecewise-constant labels; each frame's feature is its class mean plus noise."""
    means = rng.normal(size=(classes, dim))
    feats, labels = [], []
    for _ in range(n_videos):
        n = int(rng.integers(200, 320))
        y: list[int] = []
        while len(y) < n:
            c = int(rng.integers(classes))
            if not y or c != y[-1]:
                y += [c] * int(rng.integers(15, 50))
        y_arr = np.array(y[:n])
        labels.append(y_arr)
        feats.append((means[y_arr] + rng.normal(size=(n, dim)) * noise).astype(np.float32))
    return feats, labels


# --------------------------------------------------------------------------------------------
# Registration and size
# --------------------------------------------------------------------------------------------


def test_heads_are_registered_lazily():
    assert {"mstcn++", "mstcn", "linear"} <= set(registry("heads").names())
    code = "import sys, gesturebench_mstcn; print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "False"


@pytest.mark.parametrize(("classes", "expected"), [(10, 993_768), (11, 994_220),
                                                   (19, 997_836), (48, 1_010_944)])
def test_mstcn_plus_plus_parameter_count(classes, expected):
    head = gesturebench.create_head("mstcn++", in_dim=2048, num_classes=classes)
    assert isinstance(head, torch.nn.Module)
    assert isinstance(head, gesturebench.interfaces.Head)
    assert n_params(head) == expected


def test_architecture_follows_the_paper():
    head = gesturebench.create_head("mstcn++", in_dim=2048, num_classes=10)
    layers = head.pg.layers
    assert len(layers) == 11 and len(head.refinements) == 3
    assert [(layer.conv_a.dilation[0], layer.conv_b.dilation[0]) for layer in layers] \
        == [(2 ** (10 - i), 2 ** i) for i in range(11)]
    assert all(len(r.layers) == 10 for r in head.refinements)
    assert [layer.conv_dilated.dilation[0] for layer in head.refinements[0].layers] \
        == [2 ** i for i in range(10)]
    assert layers[0].dropout.p == 0.5
    mstcn = gesturebench.create_head("mstcn", in_dim=2048, num_classes=10)
    assert 1 + len(mstcn.stages) == 4 and len(mstcn.stage1.layers) == 10
    assert mstcn(torch.zeros(1, 2048, 5)).shape == (4, 1, 10, 5)
    assert head(torch.zeros(1, 2048, 5)).shape == (4, 1, 10, 5)


def test_options_are_checked():
    with pytest.raises(GestureBenchError, match=r"unknown mstcn\+\+ option 'epoch' "
                                                r"\(did you mean 'epochs'\?\)"):
        gesturebench.create_head("mstcn++", in_dim=8, num_classes=3, epoch=5)
    with pytest.raises(GestureBenchError, match="batch_size must be a positive integer"):
        gesturebench.create_head("mstcn++", in_dim=8, num_classes=3, batch_size=0)
    with pytest.raises(GestureBenchError, match="precision must be one of"):
        gesturebench.create_head("linear", in_dim=8, num_classes=3, precision="fp8")
    head = gesturebench.create_head("mstcn++", in_dim=8, num_classes=3, epochs=7, **TINY)
    cfg = head.config()
    assert cfg["epochs"] == 7 and cfg["lr"] == 5e-4 and cfg["lambda_smooth"] == 0.15
    assert cfg["clamp"] == 16.0 and cfg["batch_size"] == 1 and cfg["weight_decay"] == 0.0
    assert cfg["in_dim"] == 8 and cfg["num_classes"] == 3 and cfg["head"] == "mstcn++"
    assert gesturebench.create_head("mstcn++", in_dim=8, num_classes=3).config()["epochs"] \
        == 100


# --------------------------------------------------------------------------------------------
# Loss
# --------------------------------------------------------------------------------------------


def hand_loss(stages, targets, lam=0.15, clamp=16.0):
    total = 0.0
    for z in stages:  # z[c][t]
        classes, frames = len(z), len(z[0])
        logp = [[z[c][t] - math.log(sum(math.exp(z[k][t]) for k in range(classes)))
                 for t in range(frames)] for c in range(classes)]
        ce = -sum(logp[targets[t]][t] for t in range(frames)) / frames
        tmse = sum(min((logp[c][t] - logp[c][t - 1]) ** 2, clamp)
                   for c in range(classes) for t in range(1, frames)) / (classes * (frames - 1))
        total += ce + lam * tmse
    return total


def test_loss_equals_hand_computation():
    stages = [[[0.0, 10.0, -3.0, 0.5], [1.0, -10.0, 2.0, 0.2], [0.3, 0.1, 0.0, -1.0]],
              [[2.0, 2.0, 1.0, -0.5], [0.0, 0.5, 1.5, 3.0], [-1.0, 0.0, 0.0, 0.0]]]
    targets = [0, 0, 1, 2]
    logits = torch.tensor(stages, dtype=torch.float64)[:, None]  # (S, B=1, C, T)
    got = segmentation_loss(logits, torch.tensor([targets]))
    want = hand_loss(stages, targets)
    assert got.item() == pytest.approx(want, rel=1e-12)
    # the jump from 10 to -10 is large enough that the clamp at 16 matters
    assert hand_loss(stages, targets, clamp=1e9) > want + 0.1


def test_smoothing_term_detaches_the_previous_frame():
    logits = torch.randn(2, 1, 3, 5, dtype=torch.float64, requires_grad=True)
    targets = torch.zeros(1, 5, dtype=torch.long)
    smooth = (segmentation_loss(logits, targets, lambda_smooth=1.0)
              - segmentation_loss(logits, targets, lambda_smooth=0.0))
    (grad,) = torch.autograd.grad(smooth, logits)
    assert torch.all(grad[..., 0] == 0)  # frame 0 is only ever the detached "previous" frame
    assert torch.any(grad[..., 1:] != 0)


def test_one_frame_video_has_no_smoothing_term():
    logits = torch.tensor([[[[2.0], [0.0]]]])
    loss = segmentation_loss(logits, torch.tensor([[0]]))
    assert loss.item() == pytest.approx(math.log(1 + math.exp(-2.0)))


# --------------------------------------------------------------------------------------------
# Masks
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["mstcn++", "mstcn", "linear"])
def test_padded_batch_equals_videos_one_by_one(name):
    options = TINY if name == "mstcn++" else {"num_f_maps": 8, "num_layers": 4} \
        if name == "mstcn" else {}
    head = gesturebench.create_head(name, in_dim=6, num_classes=3, **options).double().eval()
    lengths = [37, 5, 60]
    feats, labels = random_videos(lengths, 6, 3)
    videos = [(torch.from_numpy(f.T).double(), torch.from_numpy(y)) for f, y in
              zip(feats, labels, strict=True)]
    x, y, mask = collate(videos)
    assert mask is not None and x.shape == (3, 6, 60)
    batched = head(x, mask)
    losses = []
    for b, (f, t) in enumerate(videos):
        alone = head(f[None], None)
        n = t.shape[0]
        torch.testing.assert_close(batched[:, b, :, :n], alone[:, 0], rtol=1e-9, atol=1e-9)
        assert torch.all(batched[:, b, :, n:] == 0)
        losses.append(head.loss(alone, t[None], None))
    torch.testing.assert_close(head.loss(batched, y, mask), torch.stack(losses).mean(),
                               rtol=1e-9, atol=1e-12)


def test_padded_batch_gradient_equals_mean_of_single_gradients():
    head = gesturebench.create_head("mstcn++", in_dim=6, num_classes=3, dropout=0.0,
                                    **TINY).double()
    feats, labels = random_videos([23, 9], 6, 3, seed=1)
    videos = [(torch.from_numpy(f.T).double(), torch.from_numpy(y)) for f, y in
              zip(feats, labels, strict=True)]

    def grads(loss):
        return torch.autograd.grad(loss, list(head.parameters()))

    x, y, mask = collate(videos)
    batched = grads(head.loss(head(x, mask), y, mask))
    singles = [grads(head.loss(head(f[None]), t[None], None)) for f, t in videos]
    for g_b, g_1, g_2 in zip(batched, *singles, strict=True):
        torch.testing.assert_close(g_b, (g_1 + g_2) / 2, rtol=1e-8, atol=1e-10)


# --------------------------------------------------------------------------------------------
# Training, prediction, checkpoints
# --------------------------------------------------------------------------------------------


def test_fit_is_deterministic_for_a_seed():
    feats, labels = random_videos([30, 45, 20], 6, 3)

    def trained(seed, **extra):
        head = gesturebench.create_head("mstcn++", in_dim=6, num_classes=3, epochs=1,
                                        **TINY, **extra)
        head.fit(feats, labels, seed=seed)
        return head.state_dict()

    first, again, other = trained(3), trained(3), trained(4)
    assert all(torch.equal(first[k], again[k]) for k in first)
    assert not all(torch.equal(first[k], other[k]) for k in first)
    batched, batched_again = trained(3, batch_size=2), trained(3, batch_size=2)
    assert all(torch.equal(batched[k], batched_again[k]) for k in first)
    assert not all(torch.equal(first[k], batched[k]) for k in first)


def test_fit_reports_epochs_on_a_progress_bar():
    feats, labels = random_videos([12, 8], 4, 2)
    head = gesturebench.create_head("linear", in_dim=4, num_classes=2, epochs=3)
    with Progress(disable=True) as progress:
        stats = head.fit(feats, labels, seed=0, progress=progress)
        (task,) = progress.tasks
        assert task.completed == 3 and task.total == 3
    assert stats["epochs"] == 3 and stats["steps"] == 6 and len(stats["loss"]) == 3


def test_fit_rejects_bad_input():
    head = gesturebench.create_head("linear", in_dim=4, num_classes=2, epochs=1)
    feats, labels = random_videos([5], 4, 2)
    with pytest.raises(DataError, match=r"labels must be in 0\.\.1"):
        head.fit(feats, [np.array([0, 1, 2, 0, 1])])
    with pytest.raises(DataError, match=r"features must be \(T, 4\)"):
        head.fit([np.zeros((5, 3))], labels)
    with pytest.raises(DataError, match="labels of shape"):
        head.fit(feats, [np.zeros(4, dtype=int)])


def test_sample_rate_trains_on_every_kth_frame_and_predicts_to_length():
    head = gesturebench.create_head("linear", in_dim=4, num_classes=2, epochs=1,
                                    sample_rate=3)
    feats, labels = random_videos([10, 7], 4, 2)
    stats = head.fit(feats, labels, seed=0)
    assert stats["frames"] == 4 + 3  # ceil(10 / 3) + ceil(7 / 3)
    preds = head.predict(feats + [np.zeros((0, 4), dtype=np.float32)])
    assert [len(p) for p in preds] == [10, 7, 0]
    sub = gesturebench.create_head("linear", in_dim=4, num_classes=2)
    sub.load_state_dict(head.state_dict())
    for f, p in zip(feats, preds[:2], strict=True):
        at_rate = sub.predict([f[::3]])[0]
        np.testing.assert_array_equal(p, np.repeat(at_rate, 3)[: len(f)])


def test_save_and_load_round_trip(tmp_path):
    feats, labels = random_videos([25, 14], 6, 3)
    head = gesturebench.create_head("mstcn++", in_dim=6, num_classes=3, epochs=1, **TINY)
    head.fit(feats, labels, seed=0)
    path = tmp_path / "sub" / "head.pt"
    head.save(path)
    assert sorted(p.name for p in path.parent.iterdir()) == ["head.pt"]  # no temp left
    other = gesturebench.create_head("mstcn++", in_dim=6, num_classes=3, epochs=1, **TINY)
    other.load(path)
    for a, b in zip(head.predict(feats), other.predict(feats), strict=True):
        np.testing.assert_array_equal(a, b)
    wrong = gesturebench.create_head("mstcn++", in_dim=6, num_classes=4, **TINY)
    with pytest.raises(GestureBenchError, match="num_classes=3 \\(this head: 4\\)"):
        wrong.load(path)
    with pytest.raises(GestureBenchError, match="not found"):
        other.load(tmp_path / "missing.pt")
    (tmp_path / "junk.pt").write_bytes(b"junk")
    with pytest.raises(GestureBenchError, match="junk.pt: not a mstcn\\+\\+ checkpoint"):
        other.load(tmp_path / "junk.pt")


def test_mstcn_plus_plus_models_time_better_than_a_linear_probe():
    rng = np.random.default_rng(0)
    feats, labels = piecewise_videos(9, rng)
    train, test = slice(0, 6), slice(6, 9)
    results = {}
    small = {"num_f_maps": 16, "num_layers_pg": 6, "num_layers_r": 6, "num_r": 2}
    for name, options in [("linear", {}), ("mstcn++", small)]:
        head = gesturebench.create_head(name, in_dim=16, num_classes=4, epochs=10, lr=5e-3,
                                        **options)
        head.fit(feats[train], labels[train], seed=0)
        preds = head.predict(feats[test])
        results[name] = score(preds, labels[test])
    assert results["mstcn++"]["acc"] >= 95
    assert results["mstcn++"]["edit"] >= 85
    assert results["mstcn++"]["edit"] > results["linear"]["edit"] + 30
    assert results["mstcn++"]["f1@50"] > results["linear"]["f1@50"]
