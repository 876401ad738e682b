"""What text matching costs per video (it trains nothing) beside an MS-TCN++ fit of one fold.

The fold is JIGSAWS-sized (``make_fold`` of ``bench/head.py``: 25 training and 5 test videos
of ~2000 frames, 10 classes), with 512-D features, the width of CLIP's joint space that text
matching needs (``feature: proj``), and 10 unit label-text embeddings. Measured, each the
fastest of ``--repeats`` runs (the machine is shared):

- ``text-match`` fit (the duration prior from the training labels' segment lengths) and its
  prediction per test video under each decoder (argmax, smooth, viterbi);
- the MS-TCN++ fit of the same fold (the paper's head, default settings), ``--epochs``
  epochs, reported per epoch and scaled to the paper's 100 epochs, and its prediction per
  video;
- ``gzsl``'s fit and prediction per video are MS-TCN++'s plus a text-scoring pass, which is
  the ``smooth`` row's cost.

    .venv/bin/python bench/openvocab.py                     # the default fold
    .venv/bin/python bench/openvocab.py --epochs 1 --repeats 1 --videos 8   # a quick look

Figures go to ``bench/figures/openvocab.md`` (with the machine description).
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from _machine import cpu_model  # noqa: E402  (bench/ is on sys.path)
from head import make_fold  # noqa: E402

import gesturebench
from gesturebench.cache import atomic_write_text
from gesturebench.interfaces import LabelTexts

FIGURES = Path(__file__).parent / "figures" / "openvocab.md"


def fastest(fn: Any, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--videos", type=int, default=30)
    parser.add_argument("--test-videos", type=int, default=5)
    parser.add_argument("--frames", type=int, default=2000)
    parser.add_argument("--dim", type=int, default=512)
    parser.add_argument("--classes", type=int, default=10)
    parser.add_argument("--epochs", type=int, default=2, help="MS-TCN++ epochs timed")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--out", type=Path, default=FIGURES)
    args = parser.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    feats, labels = make_fold(args.videos, args.frames, args.dim, args.classes, 0)
    n_train = args.videos - args.test_videos
    train, test = (feats[:n_train], labels[:n_train]), feats[n_train:]
    rng = np.random.default_rng(1)
    emb = rng.normal(size=(args.classes, args.dim)).astype(np.float32)
    texts = LabelTexts(emb / np.linalg.norm(emb, axis=1, keepdims=True),
                       tuple(f"G{i + 1}" for i in range(args.classes)), (True,) * args.classes)
    load_before = os.getloadavg()
    rows: list[tuple[str, float, str]] = []
    for decode in ("argmax", "smooth", "viterbi"):
        head = gesturebench.create_head("text-match", in_dim=args.dim,
                                        num_classes=args.classes, decode=decode)
        head.use_label_texts(texts)
        fit_s = fastest(lambda h=head: h.fit(*train), args.repeats)
        per_video = fastest(lambda h=head: h.predict(test), args.repeats) / len(test)
        rows.append((f"text-match, decode {decode}: fit (duration prior only)", fit_s, "fold"))
        rows.append((f"text-match, decode {decode}: predict", per_video, "video"))
    mstcn = gesturebench.create_head("mstcn++", in_dim=args.dim, num_classes=args.classes,
                                     epochs=args.epochs)
    fit_s = fastest(lambda: mstcn.fit(*train, seed=0), max(1, args.repeats - 1))
    per_video = fastest(lambda: mstcn.predict(test), args.repeats) / len(test)
    rows.append((f"MS-TCN++ fit, {args.epochs} epochs", fit_s, "fold"))
    rows.append(("MS-TCN++ fit, scaled to the paper's 100 epochs", fit_s / args.epochs * 100,
                 "fold"))
    rows.append(("MS-TCN++ predict", per_video, "video"))
    load_after = os.getloadavg()

    frames = int(np.mean([len(f) for f in test]))
    lines = ["# text-match beside an MS-TCN++ fit (`bench/openvocab.py`)", "",
             f"Machine: {cpu_model()}, {os.cpu_count()} logical cores, torch "
             f"{torch.__version__} ({torch.get_num_threads()} threads); load average "
             f"{load_before[0]:.1f} before, {load_after[0]:.1f} after.", "",
             f"Fold: {n_train} training videos, {len(test)} test videos of ~{frames} frames, "
             f"{args.dim}-D features, {args.classes} classes; fastest of {args.repeats} runs.",
             "", "| what | seconds | per |", "|---|---:|---|"]
    lines += [f"| {what} | {seconds:.4f} | {per} |" for what, seconds, per in rows]
    text = "\n".join(lines) + "\n"
    print(text)
    atomic_write_text(args.out, text)


if __name__ == "__main__":
    main()
