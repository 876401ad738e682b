"""GPU smoke test: every CUDA path of gesturebench once, small, with checks, before the benches.

- each encoder (tiny presets, random weights) extracts a synthetic video on ``cuda`` in bf16,
  and its features are finite, and close to fp32 (cosine > 0.99);
- MS-TCN++ trains on ``cuda`` with the fused kernels and with the reference kernels, which
  agree on outputs and gradients (dropout off);
- the card's name and memory are printed for BENCHMARKS.md.

    python bench/gpu_smoke.py          # well under a minute; exits 1 on the first failure
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np
import torch
from extract import write_video  # noqa: E402  (bench/ is on sys.path)

import gesturebench
from gesturebench.interfaces import Video
from gesturebench.stages.extract import extract_video

ENCODERS = ("clip-vit-b16", "clip-rn50", "i3d-r50", "resnet3d")
#: ``python bench/gpu_smoke.py cpu`` runs the same checks on the CPU (to test this script)
DEVICE = sys.argv[1] if len(sys.argv) > 1 else "cuda"


def check(ok: bool, what: str) -> None:
    print(("ok    " if ok else "FAIL  ") + what, flush=True)
    if not ok:
        sys.exit(1)


def encoders(video: Video) -> None:
    for name in ENCODERS:
        encoder = gesturebench.create_encoder(name, weights="random", preset="tiny")
        bf16 = extract_video(encoder, video, device=DEVICE, precision="bf16")
        fp32 = extract_video(encoder, video, device=DEVICE, precision="fp32")
        a, b = bf16.astype(np.float32).ravel(), fp32.astype(np.float32).ravel()
        cosine = float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b) + 1e-12))
        check(np.isfinite(bf16).all() and bf16.shape == fp32.shape and cosine > 0.99,
              f"{name}: {bf16.shape} features on {DEVICE}, bf16 vs fp32 cosine {cosine:.4f}")


def heads() -> None:
    torch.manual_seed(0)
    x = torch.randn(2, 64, 500, device=DEVICE)
    y = torch.randint(0, 10, (2, 500), device=DEVICE)
    mask = torch.ones(2, 1, 500, device=DEVICE)
    mask[1, :, 300:] = 0
    y[1, 300:] = -100
    grads = []
    for kernels in ("fused", "reference"):
        # heads build from a fixed seed: both start from the same weights
        head = gesturebench.create_head("mstcn++", in_dim=64, num_classes=10, dropout=0.0,
                                        kernels=kernels).to(DEVICE).train()
        loss = head.loss(head(x, mask), y, mask)
        loss.backward()
        grads.append((loss.item(), torch.cat([p.grad.flatten() for p in head.parameters()])))
    (loss_f, g_f), (loss_r, g_r) = grads
    rel = float((g_f - g_r).norm() / g_r.norm())
    check(abs(loss_f - loss_r) < 1e-4 * abs(loss_r) and rel < 1e-3,
          f"mstcn++ fused vs reference kernels on {DEVICE}: loss {loss_f:.6f} / {loss_r:.6f}, "
          f"gradient rel. difference {rel:.1e}")
    head = gesturebench.create_head("mstcn++", in_dim=64, num_classes=10, epochs=2)
    feats = [np.random.default_rng(i).normal(size=(400, 64)).astype(np.float32)
             for i in range(3)]
    labels = [np.repeat(np.arange(10), 40) for _ in range(3)]
    stats = head.fit(feats, labels, device=DEVICE)
    preds = head.predict(feats, device=DEVICE)
    check(stats["device"].startswith(DEVICE) and [len(p) for p in preds] == [400] * 3,
          f"mstcn++ fit + predict on {DEVICE} ({stats['seconds']:.2f} s)")


def main() -> int:
    if DEVICE == "cuda":
        check(torch.cuda.is_available(), "CUDA is available")
        props = torch.cuda.get_device_properties(0)
        print(f"GPU: {props.name}, {props.total_memory / 2**30:.0f} GiB, bf16 "
              f"{'yes' if torch.cuda.is_bf16_supported() else 'no'}; torch "
              f"{torch.__version__}", flush=True)
    with tempfile.TemporaryDirectory(prefix="gb-gpu-smoke-") as tmp:
        path = write_video(Path(tmp) / "smoke.avi", 40, 320, 240)
        encoders(Video("smoke", "smoke", "X", "001", path, 30.0, 40))
    heads()
    print("GPU smoke test passed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
