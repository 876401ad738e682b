"""Head training time: gesturebench's MS-TCN++ fit against a naive, reference-style loop.

The naive loop is written in the style of the MS-TCN / MS-TCN++ reference code: batch size 1,
each step reloads the video's ``(D, T)`` float32 ``.npy`` features and its ground-truth text
file from disk, maps label names through a dict, builds fresh zero tensors and a mask, moves
them to the device, syncs on ``loss.item()`` and a training accuracy every step, and saves a
model + optimiser checkpoint every epoch. Its model computes through ``nn.Conv1d`` and
``nn.Dropout`` (``kernels: reference``), as the reference code does, with the same loss,
initialisation and shuffle order as ``head.fit``. gesturebench's default fit holds the fold in
memory and computes through the fused kernels (``kernels.py``), whose dropout stream and float
rounding differ, so its weights differ and its metrics are compared instead. Optional rows:
``reference`` (gesturebench's fit with the reference kernels: the data path alone), ``bf16``
(autocast), ``seed`` (the default fit with the next seed: how far metrics move when only the
random stream changes) and ``batch4`` (batches of four with masks).

    .venv/bin/python bench/head.py                      # 30 videos x ~2000 frames x 768-D
    .venv/bin/python bench/head.py --epochs 1 --videos 6 --frames 500   # a quick look
    MSTCN2_DIR=~/MS-TCN2 .venv/bin/python bench/head.py --variants upstream --threads 1

``upstream`` runs the real MS-TCN2 training loop beside gesturebench's fit, in one process:
``MSTCN2_DIR`` names a checkout of https://github.com/sj-li/MS-TCN2 (nothing of it is copied
here). Its ``main.py --action train`` and then ``--action predict`` run as they are, on the
fold written in its layout (``data/<dataset>/features``, ``groundTruth``, ``mapping.txt``,
``splits``), with its own seed, model, loss, Adam and per-epoch checkpoints; its ``model.py``
imports ``loguru`` (``pip install loguru``). One line of that ``model.py`` is broken:
``MS_TCN.__init__`` calls ``super(MS_TCB, self)`` (a stray ``MS_TCB`` for ``MS_TCN``; line 86
of the version read here, reported as line 14 elsewhere). Python parses the file and only
``MS_TCN`` (which ``main.py``'s MS-TCN++ never builds) would fail, but mend it in your
checkout (``MS_TCB`` -> ``MS_TCN``) before running. The bench prints the fit ratio and the
fraction of the FLOP floor each fit reaches: the GEMM FLOPs of one MS-TCN++ training pass
over the fold (forward and backward, the dual-dilated layer counted at its five taps) at the
best fp32 GEMM rate this CPU reaches with the same threads (MKL's or oneDNN's, each measured
in the same run). gesturebench's fit runs twice per round: with its defaults and with the
route the defaults take where the compiled layer cannot run (``fused-onednn`` or
``fused-mkl``; the other GEMM route where that is already the default).

Figures go to ``bench/figures/head.md`` (with the machine description).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import platform
import random
import runpy
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from _machine import cpu_model  # noqa: E402  (bench/ is on sys.path)
from rich.console import Console
from rich.table import Table

import gesturebench
from gesturebench.cache import atomic_write_text
from gesturebench.metrics import score
from gesturebench_mstcn.kernels import eager_route, gemm_route

FIGURES = Path(__file__).parent / "figures" / "head.md"


# --------------------------------------------------------------------------------------------
# Data: JIGSAWS-like sizes, piecewise-constant gestures, class signal in noisy features
# --------------------------------------------------------------------------------------------


def make_fold(n_videos: int, frames: int, dim: int, classes: int, seed: int
              ) -> tuple[list[np.ndarray], list[np.ndarray]]:
    rng = np.random.default_rng(seed)
    means = rng.normal(size=(classes, dim)).astype(np.float32) * 0.5
    feats, labels = [], []
    for _ in range(n_videos):
        n = int(rng.integers(int(frames * 0.75), int(frames * 1.25)))
        y: list[int] = []
        while len(y) < n:
            c = int(rng.integers(classes))
            if not y or c != y[-1]:
                y += [c] * int(rng.integers(30, 300))
        y_arr = np.asarray(y[:n], dtype=np.int64)
        noise = rng.normal(size=(n, dim)).astype(np.float32)
        feats.append((means[y_arr] + noise).astype(np.float16))  # as the extract stage stores
        labels.append(y_arr)
    return feats, labels


def write_reference_layout(root: Path, feats: list[np.ndarray], labels: list[np.ndarray]
                           ) -> list[str]:
    """``features/<vid>.npy`` as (D, T) float32 and ``groundTruth/<vid>.txt`` name per line."""
    (root / "features").mkdir(parents=True)
    (root / "groundTruth").mkdir()
    ids = []
    for i, (f, y) in enumerate(zip(feats, labels, strict=True)):
        vid = f"video_{i:03d}"
        np.save(root / "features" / f"{vid}.npy", np.ascontiguousarray(f.T, dtype=np.float32))
        (root / "groundTruth" / f"{vid}.txt").write_text("".join(f"G{c + 1}\n" for c in y))
        ids.append(vid)
    return ids


# --------------------------------------------------------------------------------------------
# The naive loop (reference style)
# --------------------------------------------------------------------------------------------


def naive_fit(head: Any, root: Path, ids: list[str], seed: int, device: str
              ) -> dict[str, float]:
    cfg = head.config()
    dev = torch.device(device)
    actions = {f"G{c + 1}": c for c in range(cfg["num_classes"])}
    rate = cfg["sample_rate"]
    io_seconds = 0.0
    started = time.perf_counter()
    cuda = [dev.index or 0] if dev.type == "cuda" else []
    with torch.random.fork_rng(devices=cuda):
        torch.manual_seed(seed)
        head.reset_parameters()
        head.to(dev)
        head.train()
        optimizer = torch.optim.Adam(head.parameters(), lr=cfg["lr"],
                                     weight_decay=cfg["weight_decay"])
        order_rng = torch.Generator().manual_seed(seed)
        for epoch in range(cfg["epochs"]):
            order = torch.randperm(len(ids), generator=order_rng).tolist()
            epoch_loss = correct = total = 0.0
            for i in order:
                t0 = time.perf_counter()
                vid = ids[i]
                features = np.load(root / "features" / f"{vid}.npy")
                content = (root / "groundTruth" / f"{vid}.txt").read_text().split("\n")[:-1]
                classes = np.array([actions[name] for name in content])
                features, classes = features[:, ::rate], classes[::rate]
                n = classes.shape[0]
                batch_input = torch.zeros(1, features.shape[0], n, dtype=torch.float)
                batch_target = torch.full((1, n), -100, dtype=torch.long)
                mask = torch.zeros(1, cfg["num_classes"], n, dtype=torch.float)
                batch_input[0] = torch.from_numpy(features)
                batch_target[0] = torch.from_numpy(classes)
                mask[0, :, :n] = 1
                batch_input, batch_target = batch_input.to(dev), batch_target.to(dev)
                mask = mask.to(dev)
                io_seconds += time.perf_counter() - t0
                optimizer.zero_grad()
                predictions = head(batch_input)
                loss = head.loss(predictions, batch_target, mask[:, :1])
                epoch_loss += loss.item()
                loss.backward()
                optimizer.step()
                predicted = predictions[-1].detach().argmax(dim=1)
                correct += ((predicted == batch_target).float() * mask[:, 0]).sum().item()
                total += mask[:, 0].sum().item()
            t0 = time.perf_counter()
            torch.save(head.state_dict(), root / f"epoch-{epoch + 1}.model")
            torch.save(optimizer.state_dict(), root / f"epoch-{epoch + 1}.opt")
            io_seconds += time.perf_counter() - t0
    head.eval()
    return {"seconds": time.perf_counter() - started, "io_seconds": io_seconds}


@torch.inference_mode()
def naive_predict(head: Any, root: Path, ids: list[str], device: str) -> list[np.ndarray]:
    head.eval()
    head.to(device)
    out = []
    for vid in ids:
        features = torch.from_numpy(np.load(root / "features" / f"{vid}.npy"))[None]
        out.append(head(features.to(device))[-1, 0].argmax(dim=0).cpu().numpy())
    return out


# --------------------------------------------------------------------------------------------
# The reference training loop's own structure (sj-li/MS-TCN2 main.py + model.Trainer), on
# features exported by `gesturebench extract --format mstcn`
# --------------------------------------------------------------------------------------------


def export_fold(tmp: Path, args: argparse.Namespace, console: Console) -> tuple[Path, float]:
    """Generate a JIGSAWS-layout dataset and export its features with the real command:
    ``gesturebench extract ... --export DIR --format mstcn``. Returns the export and the
    seconds the extraction took."""
    data, out = tmp / "jigsaws", tmp / "mstcn"
    seconds = args.frames / 30
    gb = [sys.executable, "-m", "gesturebench"]
    console.print(f"export: generating {args.export_users} users x {args.export_trials} "
                  f"Suturing trials of ~{seconds:.0f} s at 30 fps ...")
    subprocess.run([*gb, "data", "synth", str(data), "--quiet", "--set",
                    f"users={args.export_users}", "--set", f"trials={args.export_trials}",
                    "--set", "tasks=[Suturing]", "--set", "fps=30",
                    "--set", f"min_seconds={0.75 * seconds:.1f}",
                    "--set", f"max_seconds={1.25 * seconds:.1f}"], check=True)
    console.print(f"export: gesturebench extract --encoder {args.export_encoder} "
                  f"(preset tiny) --format mstcn ...")
    t0 = time.perf_counter()
    subprocess.run([*gb, "extract", "--encoder", args.export_encoder, "--weights", "random",
                    "--option", "preset=tiny", "--dataset", "jigsaws", "--root", str(data),
                    "--task", "Suturing", "--cache", str(tmp / "cache"), "--export", str(out),
                    "--format", "mstcn", "--quiet"], check=True)
    return out, time.perf_counter() - t0


class ReferenceBatches:
    """The reference batch generator's behaviour: a split's video list, shuffled with Python's
    ``random``; each batch loads its videos' ``(D, T)`` features and ground-truth text from
    disk, maps class names to ids and pads them into zero tensors, -100 targets and a mask."""

    def __init__(self, num_classes: int, actions: dict[str, int], root: Path,
                 sample_rate: int) -> None:
        self.num_classes, self.actions, self.root = num_classes, actions, root
        self.sample_rate = sample_rate
        self.examples: list[str] = []
        self.index = 0

    def read_data(self, bundle: Path) -> None:
        self.examples = bundle.read_text().split("\n")[:-1]
        random.shuffle(self.examples)

    def reset(self) -> None:
        self.index = 0
        random.shuffle(self.examples)

    def has_next(self) -> bool:
        return self.index < len(self.examples)

    def next_batch(self, size: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        names = self.examples[self.index:self.index + size]
        self.index += size
        inputs, targets = [], []
        for name in names:
            features = np.load(self.root / "features" / f"{name.split('.')[0]}.npy")
            lines = (self.root / "groundTruth" / name).read_text().split("\n")[:-1]
            classes = np.array([self.actions[c] for c in lines[:features.shape[1]]])
            inputs.append(features[:, ::self.sample_rate])
            targets.append(classes[::self.sample_rate])
        longest = max(len(t) for t in targets)
        x = torch.zeros(len(inputs), inputs[0].shape[0], longest, dtype=torch.float)
        y = torch.full((len(inputs), longest), -100, dtype=torch.long)
        mask = torch.zeros(len(inputs), self.num_classes, longest, dtype=torch.float)
        for i, (f, t) in enumerate(zip(inputs, targets, strict=True)):
            x[i, :, :f.shape[1]] = torch.from_numpy(f)
            y[i, :len(t)] = torch.from_numpy(t)
            mask[i, :, :len(t)] = 1
        return x, y, mask


def reference_loss(predictions: torch.Tensor, target: torch.Tensor, mask: torch.Tensor,
                   num_classes: int) -> torch.Tensor:
    """Per stage: cross-entropy plus 0.15 x the clamped, masked smoothing MSE of neighbouring
    log-probabilities, summed over the stages, written out as the reference trainer does."""
    ce = torch.nn.CrossEntropyLoss(ignore_index=-100)
    mse = torch.nn.MSELoss(reduction="none")
    loss = torch.zeros((), device=predictions.device)
    for p in predictions:
        loss = loss + ce(p.transpose(2, 1).contiguous().view(-1, num_classes), target.view(-1))
        smooth = mse(torch.log_softmax(p[:, :, 1:], dim=1),
                     torch.log_softmax(p.detach()[:, :, :-1], dim=1))
        loss = loss + 0.15 * torch.mean(torch.clamp(smooth, min=0, max=16) * mask[:, :, 1:])
    return loss


def reference_structure_run(head: Any, root: Path, split: str, epochs: int, lr: float,
                            seed: int, device: str) -> dict[str, Any]:
    """Train and predict as ``main.py --action train`` then ``--action predict`` do: seed
    Python and torch, read ``mapping.txt``, train with a batch generator of size 1 and Adam,
    save the model and optimiser every epoch, then load the last epoch's model from disk,
    predict each test video from its ``.npy`` and write its recognition as text."""
    random.seed(seed)
    torch.manual_seed(seed)
    actions = {line.split()[1]: int(line.split()[0])
               for line in (root / "mapping.txt").read_text().split("\n")[:-1]}
    num_classes = len(actions)
    model_dir, results_dir = root / "models" / split, root / "results" / split
    model_dir.mkdir(parents=True, exist_ok=True)
    results_dir.mkdir(parents=True, exist_ok=True)
    dev = torch.device(device)
    head.reset_parameters()
    t0 = time.perf_counter()
    batches = ReferenceBatches(num_classes, actions, root, head.config()["sample_rate"])
    batches.read_data(root / "splits" / f"train.split.{split}.bundle")
    head.train()
    head.to(dev)
    optimizer = torch.optim.Adam(head.parameters(), lr=lr)
    for epoch in range(epochs):
        epoch_loss = correct = total = 0.0
        while batches.has_next():
            x, y, mask = batches.next_batch(1)
            x, y, mask = x.to(dev), y.to(dev), mask.to(dev)
            optimizer.zero_grad()
            predictions = head(x)
            loss = reference_loss(predictions, y, mask, num_classes)
            epoch_loss += loss.item()
            loss.backward()
            optimizer.step()
            predicted = torch.max(predictions[-1].data, 1)[1]
            correct += ((predicted == y).float() * mask[:, 0, :].squeeze(1)).sum().item()
            total += torch.sum(mask[:, 0, :]).item()
        batches.reset()
        torch.save(head.state_dict(), model_dir / f"epoch-{epoch + 1}.model")
        torch.save(optimizer.state_dict(), model_dir / f"epoch-{epoch + 1}.opt")
    fit_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    names = {v: k for k, v in actions.items()}
    head.eval()
    with torch.no_grad():
        head.load_state_dict(torch.load(model_dir / f"epoch-{epochs}.model"))
        for vid in (root / "splits" / f"test.split.{split}.bundle").read_text().split("\n")[:-1]:
            features = np.load(root / "features" / f"{vid.split('.')[0]}.npy")
            x = torch.tensor(features, dtype=torch.float).unsqueeze(0).to(dev)
            predicted = torch.max(head(x)[-1].data, 1)[1].squeeze()
            recognition = [names[int(c)] for c in predicted.tolist()]
            (results_dir / vid.split(".")[0]).write_text(
                "### Frame level recognition: ###\n" + " ".join(recognition))
    return {"seconds": fit_s, "predict_seconds": time.perf_counter() - t0,
            "actions": actions, "results": results_dir}


def read_export(root: Path, split: str, actions: dict[str, int]
                ) -> dict[str, tuple[list[np.ndarray], list[np.ndarray], list[str]]]:
    """The exported fold as arrays: ``(T, D)`` features and label ids, per side."""
    out = {}
    for side in ("train", "test"):
        ids = [v.split(".")[0] for v in
               (root / "splits" / f"{side}.split.{split}.bundle").read_text().split("\n")[:-1]]
        feats = [np.ascontiguousarray(np.load(root / "features" / f"{v}.npy").T) for v in ids]
        labels = [np.array([actions[c] for c in
                            (root / "groundTruth" / f"{v}.txt").read_text().split("\n")[:-1]],
                           dtype=np.int64) for v in ids]
        out[side] = (feats, labels, ids)
    return out


def export_rows(args: argparse.Namespace, console: Console) -> tuple[list[dict], dict]:
    """The reference structure and gesturebench's fit, on the same exported features."""
    with tempfile.TemporaryDirectory(prefix="gesturebench-head-export-") as tmp:
        root, extract_s = export_fold(Path(tmp), args, console)
        split = "Suturing.LOUO.B"
        actions = {line.split()[1]: int(line.split()[0])
                   for line in (root / "mapping.txt").read_text().split("\n")[:-1]}
        fold = read_export(root, split, actions)
        dim = fold["train"][0][0].shape[1]

        def new_head(**extra: Any) -> Any:
            return gesturebench.create_head("mstcn++", in_dim=dim, num_classes=len(actions),
                                            epochs=args.epochs, **extra)

        warm_up(new_head, (fold["train"][0][:2], fold["train"][1][:2]), args.device, False)
        console.print(f"export: MS-TCN2 main.py structure, {len(fold['train'][0])} videos x "
                      f"{args.epochs} epochs ...")
        ref = new_head(kernels="reference")
        wall, cpu = time.perf_counter(), time.process_time()
        out = reference_structure_run(ref, root, split, args.epochs, 0.0005, args.seed,
                                      args.device)
        ref_timing = {"seconds": out["seconds"], "cpu_seconds": time.process_time() - cpu,
                      "predict_seconds": out["predict_seconds"],
                      "wall": time.perf_counter() - wall}
        names = {v: k for k, v in actions.items()}
        preds = []
        for vid, y in zip(fold["test"][2], fold["test"][1], strict=True):
            text = (out["results"] / vid).read_text().split("\n", 1)[1].split()
            preds.append(np.array([actions[c] for c in text], dtype=np.int64)[:len(y)])
        rows = [{"variant": "MS-TCN2 main.py structure (reference kernels, batch 1, files "
                            "read every step, text results)", **ref_timing,
                 "metrics": score(preds, fold["test"][1])}]
        console.print("export: gesturebench fit (defaults) on the same features ...")
        ours = new_head()
        t0, c0 = time.perf_counter(), time.process_time()
        ours.fit(fold["train"][0], fold["train"][1], seed=args.seed, device=args.device)
        fit_s, fit_cpu = time.perf_counter() - t0, time.process_time() - c0
        t0 = time.perf_counter()
        predicted = ours.predict(fold["test"][0], device=args.device)
        rows.append({"variant": "gesturebench fit (defaults: fused kernels, fold in memory)",
                     "seconds": fit_s, "cpu_seconds": fit_cpu,
                     "predict_seconds": time.perf_counter() - t0,
                     "metrics": score(predicted, fold["test"][1])})
        del names
        info = {"extract_seconds": extract_s, "dim": dim, "classes": len(actions),
                "train_videos": len(fold["train"][0]), "test_videos": len(fold["test"][0]),
                "train_frames": sum(len(y) for y in fold["train"][1])}
    return rows, info


# --------------------------------------------------------------------------------------------
# The real MS-TCN2 loop (sj-li/MS-TCN2 main.py from the checkout MSTCN2_DIR names)
# --------------------------------------------------------------------------------------------


UPSTREAM_DATASET = "gesturebench"


def write_upstream_layout(root: Path, train: tuple[list[np.ndarray], list[np.ndarray]],
                          test: tuple[list[np.ndarray], list[np.ndarray]], classes: int
                          ) -> list[str]:
    """The fold as MS-TCN2's ``main.py`` reads it, under ``root/data/<dataset>``: ``(D, T)``
    float32 ``.npy`` features, one class name per line, ``mapping.txt`` and split 1's
    bundles. Returns the test videos' names."""
    data = root / "data" / UPSTREAM_DATASET
    for sub in ("features", "groundTruth", "splits"):
        (data / sub).mkdir(parents=True)
    (data / "mapping.txt").write_text("".join(f"{c} G{c + 1}\n" for c in range(classes)))
    names: dict[str, list[str]] = {"train": [], "test": []}
    for side, (feats, labels) in (("train", train), ("test", test)):
        for i, (f, y) in enumerate(zip(feats, labels, strict=True)):
            vid = f"{side}_{i:03d}"
            np.save(data / "features" / f"{vid}.npy",
                    np.ascontiguousarray(f.T, dtype=np.float32))
            (data / "groundTruth" / f"{vid}.txt").write_text("".join(f"G{c + 1}\n" for c in y))
            names[side].append(vid)
        (data / "splits" / f"{side}.split1.bundle").write_text(
            "".join(f"{v}.txt\n" for v in names[side]))
    return names["test"]


def run_upstream_main(checkout: Path, root: Path, action: str, args: argparse.Namespace,
                      dim: int) -> float:
    """``python main.py --action ACTION ...`` of the checkout, in this process (so that the
    torch threads and the warm-up are those of gesturebench's fit), from ``root``. Returns
    the seconds it took."""
    argv = [str(checkout / "main.py"), "--action", action, "--dataset", UPSTREAM_DATASET,
            "--split", "1", "--features_dim", str(dim), "--num_epochs", str(args.epochs),
            "--num_layers_PG", "11", "--num_layers_R", "10", "--num_R", "3"]
    saved_argv, saved_cwd = sys.argv, Path.cwd()
    sys.path.insert(0, str(checkout))
    try:
        sys.argv = argv
        os.chdir(root)
        with contextlib.redirect_stdout(io.StringIO()):  # its loguru epoch lines
            t0 = time.perf_counter()
            runpy.run_path(str(checkout / "main.py"), run_name="__main__")
            return time.perf_counter() - t0
    finally:
        sys.argv = saved_argv
        os.chdir(saved_cwd)
        sys.path.remove(str(checkout))


def read_upstream_predictions(root: Path, names: list[str], lengths: list[int]
                              ) -> list[np.ndarray]:
    """The recognitions ``main.py --action predict`` wrote, as class ids."""
    out = []
    for vid, n in zip(names, lengths, strict=True):
        path = root / "results" / UPSTREAM_DATASET / "split_1" / vid
        text = path.read_text().split("\n", 1)[1].split()
        out.append(np.array([int(c[1:]) - 1 for c in text], dtype=np.int64)[:n])
    return out


def training_flops(lengths: list[int], dim: int, classes: int, maps: int = 64,
                   layers_pg: int = 11, layers_r: int = 10, stages_r: int = 3,
                   five_taps: bool = True) -> float:
    """GEMM FLOPs of one MS-TCN++ training pass (forward and backward) over videos of
    ``lengths`` frames. A dilated tap that reads no frame of a video is not counted (neither
    kernel computes it); ``five_taps`` counts the dual-dilated layer as one five-tap conv
    (gesturebench), otherwise as two three-tap convs and a 1x1 fusion (the reference code).
    The backward of a product costs twice its forward (input and weight gradients), except
    for the first 1x1, whose input needs no gradient."""
    total = 0.0
    for t in lengths:
        def taps(*dilations: int, t: int = t) -> int:
            return 1 + sum(2 for d in dilations if d < t)

        fwd_in = 2 * dim * maps * t
        pg = 0
        for i in range(layers_pg):
            a, b = 2 ** (layers_pg - 1 - i), 2 ** i
            if five_taps:
                pg += 2 * (taps(a) if a == b else taps(a, b)) * maps * maps * t
            else:
                pg += 2 * (taps(a) + taps(b) + 2) * maps * maps * t
        r = sum(2 * (taps(2 ** i) + 1) * maps * maps * t for i in range(layers_r))
        ends = 2 * maps * classes * t * (1 + 2 * stages_r)  # PG's 1x1 out, each R's in and out
        forward = fwd_in + pg + stages_r * r + ends
        total += forward + 2 * (forward - fwd_in) + fwd_in
    return total


def gemm_rates(repeats: int = 5, n: int = 1024, shape: tuple[int, int] | None = None
               ) -> dict[str, float]:
    """The fp32 matrix-product rate per CPU-second (FLOP per second of one thread's time) of
    each library torch can run one through: MKL (``a @ bᵀ``) and oneDNN (its matmul, the one
    the fused kernels' time-major route takes). The best of ``repeats`` products of an
    ``n x k`` by a ``k x k`` matrix (``shape = (n, k)``; square ``n x n`` by default), timed
    in process CPU time, which other users of a shared machine disturb far less than wall
    time. Times the current thread count, it is the machine's rate when those cores are free.
    MKL runs its AVX2 code on AMD's CPUs, so there oneDNN's rate is the machine's."""
    rows, k = shape or (n, n)
    a, b = torch.randn(rows, k), torch.randn(k, k)
    products = {"mkl": lambda: a @ b.t()}
    if torch.backends.mkldnn.is_available():
        products["onednn"] = lambda: torch.ops.mkldnn._linear_pointwise(a, b, None, "none",
                                                                        [], "")
    rates = {}
    for name, product in products.items():
        product()
        best = float("inf")
        for _ in range(repeats):
            t0 = time.process_time()
            product()
            best = min(best, time.process_time() - t0)
        rates[name] = 2 * rows * k * k / best
    return rates


def sgemm_rate(repeats: int = 5, n: int = 1024) -> float:
    """The best fp32 GEMM rate of :func:`gemm_rates`: the floor's rate."""
    return max(gemm_rates(repeats, n).values())


def upstream_rows(args: argparse.Namespace, console: Console, new_head: Any,
                  train: tuple[list[np.ndarray], list[np.ndarray]],
                  test: tuple[list[np.ndarray], list[np.ndarray]]) -> list[str]:
    """The real MS-TCN2 ``main.py`` and gesturebench's default fit, alternately
    ``args.repeats`` times on the same fold; the table's lines."""
    checkout = Path(os.environ.get("MSTCN2_DIR", "")).expanduser()
    if not (checkout / "main.py").is_file():
        raise SystemExit("bench/head.py: upstream: set MSTCN2_DIR to a checkout of "
                         "sj-li/MS-TCN2 (its main.py was not found)")
    lengths = [len(y) for y in train[1]]
    flops = training_flops(lengths, args.dim, args.classes) * args.epochs
    flops_up = training_flops(lengths, args.dim, args.classes, five_taps=False) * args.epochs
    device = torch.device(args.device)
    route = gemm_route("fused", device, 64)
    # beside the default, the route it would take without the compiled layer (or the other)
    other = f"fused-{eager_route(device)}" if route == "native" else (
        "fused-mkl" if route == "onednn" else "fused-onednn")
    runs: dict[str, list[tuple[float, float]]] = {"upstream": [], "ours": [], "other": []}
    rates: list[dict[str, float]] = []
    loads = [os.getloadavg()[0]]
    results: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="gesturebench-head-upstream-") as tmp:
        root = Path(tmp)
        names = write_upstream_layout(root, train, test, args.classes)
        for repeat in range(args.repeats):
            rates.append(gemm_rates())
            console.print(f"[{repeat + 1}/{args.repeats}] MS-TCN2 main.py --action train "
                          f"({len(lengths)} videos x {args.epochs} epochs) ...")
            cpu = time.process_time()
            seconds = run_upstream_main(checkout, root, "train", args, args.dim)
            runs["upstream"].append((seconds, time.process_time() - cpu))
            fits = {"ours": ("gesturebench fit (defaults)", {}),
                    "other": (f"gesturebench fit, kernels: {other}", {"kernels": other})}
            for key, (label, extra) in fits.items():
                console.print(f"[{repeat + 1}/{args.repeats}] {label} ...")
                head = new_head(**extra)
                wall, cpu = time.perf_counter(), time.process_time()
                stats = head.fit(*train, seed=args.seed, device=args.device)
                runs[key].append((time.perf_counter() - wall, time.process_time() - cpu))
                results[f"numerics-{key}"] = stats["numerics"]
                results[key] = score(head.predict(test[0], device=args.device), test[1])
            loads.append(os.getloadavg()[0])
        run_upstream_main(checkout, root, "predict", args, args.dim)
        results["upstream"] = score(read_upstream_predictions(
            root, names, [len(y) for y in test[1]]), test[1])
    best_rates = {name: max(r[name] for r in rates) for name in rates[0]}
    rate = max(best_rates.values())
    floor = flops / rate  # CPU-seconds; / threads for the wall floor on free cores
    best = {k: min(v) for k, v in runs.items()}
    measured = ", ".join(f"{name} {r / 1e9:.0f}" for name, r in best_rates.items())
    lines = [
        "## gesturebench's fit beside the real MS-TCN2 training loop",
        "",
        f"`MSTCN2_DIR=... bench/head.py --variants upstream`: sj-li/MS-TCN2's own `main.py "
        f"--action train` (then `--action predict`) from a checkout, in the same process as "
        f"gesturebench's default fit and its fit on another route (`kernels: {other}`), "
        f"in turn {args.repeats} times each on the same fold "
        f"({len(lengths)} training videos, {sum(lengths)} frames, {args.dim}-D, "
        f"{args.classes} classes, {args.epochs} epochs, batch 1; fastest run kept, every "
        f"run's wall seconds in brackets). Load average (1 min) during the runs: "
        f"{min(loads):.1f}-{max(loads):.1f}. *Floor*: {flops / 1e12:.2f} TFLOP of GEMMs "
        f"(MS-TCN++ forward and backward, five-tap dual-dilated layers; the reference code's "
        f"own formulation is {flops_up / 1e12:.2f} TFLOP) at the best fp32 GEMM rate "
        f"measured beside the runs ({measured} GFLOP per CPU-second, 1024-square products) "
        f"= {floor:.1f} CPU-s "
        f"({floor / torch.get_num_threads():.1f} s on {torch.get_num_threads()} free "
        f"core(s)); *floor reached* = floor / the fit's CPU seconds. gesturebench's kernels: "
        f"`{results['numerics-ours']}` (defaults), `{results['numerics-other']}`.",
        "",
        "| variant | fit wall s (runs) | CPU s | ratio wall / CPU | floor reached | Acc | Edit "
        "| F1@10 / 25 / 50 |",
        "|---|---:|---:|---:|---:|---:|---:|---|",
    ]
    for key, label in (("upstream", "MS-TCN2 `main.py` (real loop, upstream code)"),
                       ("ours", "gesturebench fit (defaults)"),
                       ("other", f"gesturebench fit, `kernels: {other}`")):
        wall, cpu = best[key]
        m = rounded(results[key])
        every = ", ".join(f"{w:.1f}" for w, _ in runs[key])
        lines.append(
            f"| {label} | {wall:.1f} ({every}) | {cpu:.1f} | "
            f"{best['upstream'][0] / wall:.2f}x / {best['upstream'][1] / cpu:.2f}x | "
            f"{100 * floor / cpu:.0f}% | {m['acc']:.1f} | {m['edit']:.1f} | "
            f"{m['f1@10']:.1f} / {m['f1@25']:.1f} / {m['f1@50']:.1f} |")
    ratio = best["upstream"][0] / best["ours"][0]
    ratio_cpu = best["upstream"][1] / best["ours"][1]
    console.print(f"upstream / gesturebench fit: {ratio:.2f}x wall, {ratio_cpu:.2f}x CPU; "
                  f"floor {floor:.1f} CPU-s reached {100 * floor / best['ours'][1]:.0f}% "
                  f"(gesturebench) and {100 * floor / best['upstream'][1]:.0f}% (MS-TCN2) "
                  f"on {machine()}")
    return [*lines, ""]


# --------------------------------------------------------------------------------------------
# Runs
# --------------------------------------------------------------------------------------------


def warm_up(new_head: Any, train: tuple[list[np.ndarray], list[np.ndarray]], device: str,
            bf16: bool) -> None:
    """One untimed forward/backward per training length (and precision), so that the oneDNN
    primitives every run needs are built before any run is timed, not by whichever runs
    first."""
    for precision in ("fp32", "bf16") if bf16 else ("fp32",):
        for kernels in ("fused", "reference"):
            head = new_head(precision=precision, kernels=kernels).to(device)
            for f, y in zip(*train, strict=True):
                x = torch.from_numpy(np.ascontiguousarray(f.T, dtype=np.float32))[None]
                loss = head.loss(head.run(x.to(device), None),
                                 torch.from_numpy(y)[None].to(device), None)
                loss.backward()


def timed(fn: Any) -> dict[str, float]:
    """Wall and process-CPU seconds of ``fn()``, plus the data-path seconds it reports."""
    wall, cpu = time.perf_counter(), time.process_time()
    result = fn() or {}
    return {"seconds": time.perf_counter() - wall, "cpu_seconds": time.process_time() - cpu,
            "io_seconds": float(result.get("io_seconds", 0.0))}


def machine() -> str:
    cpu = cpu_model()
    gpu = (f", GPU {torch.cuda.get_device_name(0)}" if torch.cuda.is_available() else "")
    return (f"{cpu}, {os.cpu_count()} logical cores, torch {torch.__version__} "
            f"({torch.get_num_threads()} threads){gpu}, Python {platform.python_version()}")


def rounded(metrics: dict[str, float]) -> dict[str, float]:
    return {k: round(v, 2) for k, v in metrics.items()}


def export_table(rows: list[dict], info: dict, args: argparse.Namespace) -> list[str]:
    base, base_cpu = rows[0]["seconds"], rows[0]["cpu_seconds"]
    lines = [
        "## The reference training loop's structure, on exported features",
        "",
        f"A generated JIGSAWS-layout dataset ({args.export_users} users x "
        f"{args.export_trials} Suturing trials of about {args.frames} frames at 30 fps), its "
        f"features written by `gesturebench extract --encoder {args.export_encoder} --option "
        f"preset=tiny --format mstcn` ({info['dim']}-D, {info['extract_seconds']:.1f} s), fold "
        f"B: {info['train_videos']} training videos ({info['train_frames']} labelled frames), "
        f"{info['test_videos']} test videos, {info['classes']} classes. The first row trains "
        "with the structure of the public `sj-li/MS-TCN2` `main.py` (`--action train` then "
        "`--action predict`): Python `random` shuffles the split list, a batch generator of "
        "size 1 reads each video's `.npy` and ground-truth text at every step, Adam at 5e-4, "
        "the model and optimiser saved every epoch, the last epoch's model loaded back from "
        "disk to predict, recognitions written as text and read back to score. Its model is "
        "gesturebench's MS-TCN++ with `kernels: reference` (`nn.Conv1d`, `nn.Dropout`); "
        "the second row is gesturebench's default fit on the same exported arrays.",
        "",
        "| variant | fit wall s | CPU s | predict s | speed-up wall / CPU | Acc | Edit | "
        "F1@10 / 25 / 50 |",
        "|---|---:|---:|---:|---:|---:|---:|---|",
    ]
    for row in rows:
        m = rounded(row["metrics"])
        lines.append(f"| {row['variant']} | {row['seconds']:.1f} | {row['cpu_seconds']:.1f} | "
                     f"{row['predict_seconds']:.2f} | {base / row['seconds']:.2f}x / "
                     f"{base_cpu / row['cpu_seconds']:.2f}x | {m['acc']:.1f} | "
                     f"{m['edit']:.1f} | {m['f1@10']:.1f} / {m['f1@25']:.1f} / "
                     f"{m['f1@50']:.1f} |")
    return lines + [""]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--videos", type=int, default=30, help="videos in the fold")
    parser.add_argument("--test-videos", type=int, default=5)
    parser.add_argument("--frames", type=int, default=2000, help="mean frames per video")
    parser.add_argument("--dim", type=int, default=768)
    parser.add_argument("--classes", type=int, default=10)
    parser.add_argument("--epochs", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    parser.add_argument("--variants", default="reference,bf16,seed,mstcn2",
                        help="extra rows: reference (reference kernels), bf16 (autocast), "
                             "seed (defaults with the next seed), batch4 (batch size 4 with "
                             "masks), mstcn2 (the MS-TCN2 main.py training structure against "
                             "gesturebench's fit, both on features written by `gesturebench "
                             "extract --format mstcn`), upstream (the real MS-TCN2 main.py "
                             "from the checkout MSTCN2_DIR names, beside gesturebench's fit; "
                             "alone, only that comparison runs and goes to "
                             "figures/head-upstream.md); empty for none")
    parser.add_argument("--export-users", type=int, default=6,
                        help="mstcn2: users of the generated dataset (5 trials each); fold B "
                             "is tested")
    parser.add_argument("--export-trials", type=int, default=5)
    parser.add_argument("--export-encoder", default="clip-vit-b16",
                        help="mstcn2: the encoder (tiny preset, random weights) whose features "
                             "`gesturebench extract --format mstcn` exports")
    parser.add_argument("--repeats", type=int, default=2,
                        help="alternating runs of naive and gesturebench fp32 (fastest kept)")
    parser.add_argument("--threads", type=int, default=None,
                        help="torch intra-op threads (default: torch's choice); on a shared "
                             "machine 1 avoids OpenMP spin-wait collapse under oversubscription")
    parser.add_argument("--out", type=Path, default=FIGURES)
    args = parser.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    console = Console()

    feats, labels = make_fold(args.videos, args.frames, args.dim, args.classes, args.seed)
    n_train = args.videos - args.test_videos
    train = (feats[:n_train], labels[:n_train])
    test = (feats[n_train:], labels[n_train:])
    options = {"epochs": args.epochs}

    def new_head(**extra: Any) -> Any:
        return gesturebench.create_head("mstcn++", in_dim=args.dim, num_classes=args.classes,
                                        **options, **extra)

    warm_up(new_head, train, args.device, "bf16" in args.variants)
    extra = {v.strip() for v in args.variants.split(",") if v.strip()}
    if extra == {"upstream"}:
        lines = upstream_rows(args, console, new_head, train, test)
        out = args.out if args.out != FIGURES else FIGURES.with_name("head-upstream.md")
        atomic_write_text(out, "\n".join([
            "# MS-TCN++ fit: gesturebench against the real MS-TCN2 loop", "",
            f"Written by `bench/head.py {' '.join(argv if argv is not None else sys.argv[1:])}`"
            f" on {time.strftime('%Y-%m-%d %H:%M')}.", "",
            f"- Machine: {machine()}; device `{args.device}`.", "", *lines]))
        console.print(f"wrote {out}")
        return
    load_before = os.getloadavg()
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="gesturebench-head-bench-") as tmp:
        root = Path(tmp)
        ids = write_reference_layout(root, feats, labels)
        naive_runs, ours_runs = [], []
        # naive and ours alternate, each `repeats` times; the fastest run of each is reported
        # (the machine is shared: the minimum is the least disturbed measurement).
        for repeat in range(args.repeats):
            console.print(f"[{repeat + 1}/{args.repeats}] naive loop: {n_train} videos x "
                          f"{args.epochs} epochs, batch 1 ...")
            naive = new_head(kernels="reference")
            timing = timed(lambda h=naive: naive_fit(h, root, ids[:n_train], args.seed,
                                                     args.device))
            naive_runs.append((timing, naive))
            console.print(f"[{repeat + 1}/{args.repeats}] gesturebench fit (defaults) ...")
            head = new_head()
            ours_runs.append((timed(lambda h=head: h.fit(*train, seed=args.seed,
                                                         device=args.device)), head))
        timing, naive = min(naive_runs, key=lambda r: r[0]["seconds"])
        preds = [p[: len(y)] for p, y in zip(naive_predict(naive, root, ids[n_train:],
                                                           args.device), test[1], strict=True)]
        naive_state = {k: v.detach().cpu().clone() for k, v in naive.state_dict().items()}
        rows.append({"variant": "naive (reference style), batch 1, fp32", **timing,
                     "metrics": score(preds, test[1]), "same_weights": "—",
                     "runs": [r[0]["seconds"] for r in naive_runs]})

    def add_row(label: str, timing: dict[str, float], head: Any) -> None:
        preds = head.predict(test[0], device=args.device)
        state = head.state_dict()
        same = all(torch.equal(state[k].cpu(), naive_state[k]) for k in naive_state)
        rows.append({"variant": label, **timing, "io_seconds": 0.0,
                     "metrics": score(preds, test[1]), "same_weights": "yes" if same else "no",
                     "runs": [timing["seconds"]]})

    timing, head = min(ours_runs, key=lambda r: r[0]["seconds"])
    add_row("gesturebench fit (defaults: fused kernels, batch 1, fp32)", timing, head)
    rows[-1]["runs"] = [r[0]["seconds"] for r in ours_runs]
    variants: list[tuple[str, dict[str, Any]]] = []
    if "reference" in extra:
        variants.append(("gesturebench fit, reference kernels, fp32", {"kernels": "reference"}))
    if "bf16" in extra:
        variants.append(("gesturebench fit, fused kernels, bf16 autocast",
                         {"precision": "bf16"}))
    if "batch4" in extra:
        variants.append(("gesturebench fit, batch 4 + masks, fp32", {"batch_size": 4}))
    if "seed" in extra:
        variants.append((f"gesturebench fit (defaults), seed {args.seed + 1}: the spread a "
                         "change of seed alone gives", {"seed": args.seed + 1}))
    for label, extra_options in variants:
        console.print(f"{label} ...")
        seed = extra_options.pop("seed", args.seed)
        head = new_head(**extra_options)
        add_row(label, timed(lambda h=head, s=seed: h.fit(*train, seed=s,
                                                          device=args.device)), head)
    export_lines: list[str] = []
    if "mstcn2" in extra:
        export, info = export_rows(args, console)
        export_lines = export_table(export, info, args)
    if "upstream" in extra:
        export_lines += upstream_rows(args, console, new_head, train, test)
    load_after = os.getloadavg()

    base, base_cpu = rows[0]["seconds"], rows[0]["cpu_seconds"]
    header = ["variant", "fit wall s (runs)", "s/epoch", "CPU s", "data path s",
              "speed-up wall", "speed-up CPU", "Acc", "Edit", "F1@10 / 25 / 50",
              "weights = naive"]
    table = Table(title="MS-TCN++ fit, one fold")
    for col in header:
        table.add_column(col)
    lines = ["| " + " | ".join(header) + " |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---|---|"]
    for row in rows:
        m = rounded(row["metrics"])
        runs = ", ".join(f"{r:.1f}" for r in row["runs"])
        cells = [row["variant"], f"{row['seconds']:.1f} ({runs})",
                 f"{row['seconds'] / args.epochs:.1f}", f"{row['cpu_seconds']:.1f}",
                 f"{row['io_seconds']:.2f}", f"{base / row['seconds']:.2f}x",
                 f"{base_cpu / row['cpu_seconds']:.2f}x", f"{m['acc']:.1f}", f"{m['edit']:.1f}",
                 f"{m['f1@10']:.1f} / {m['f1@25']:.1f} / {m['f1@50']:.1f}",
                 row["same_weights"]]
        table.add_row(*cells)
        lines.append("| " + " | ".join(cells) + " |")
    console.print(table)

    total_frames = sum(len(y) for y in train[1])
    naive_io = rows[0]["io_seconds"]
    default_ratio = base / rows[1]["seconds"]
    doc = "\n".join([
        "# MS-TCN++ head: training time against a naive reference-style loop",
        "",
        f"Written by `bench/head.py {' '.join(argv if argv is not None else sys.argv[1:])}` "
        f"on {time.strftime('%Y-%m-%d %H:%M')}.",
        "",
        f"- Machine: {machine()}; device `{args.device}`.",
        f"- Load average (1 min) before/after: {load_before[0]:.1f} / {load_after[0]:.1f} "
        "(the machine is shared, so absolute times are noisy).",
        f"- Fold: {n_train} training videos ({total_frames} frames, mean "
        f"{total_frames // n_train} per video) and {args.test_videos} test videos, "
        f"{args.dim}-D features, {args.classes} classes; MS-TCN++ defaults (11 PG layers, "
        f"3 x 10 refinement layers, 64 maps, dropout 0.5, Adam 5e-4), {args.epochs} epochs, "
        f"seed {args.seed}. Synthetic piecewise-constant labels with class signal in noisy "
        "features.",
        "- Metrics: pooled (MS-TCN) over the test videos.",
        "- *data path*: seconds the naive loop spends loading `.npy` / label files, building "
        "tensors and saving per-epoch checkpoints; gesturebench converts each video once.",
        f"- naive and gesturebench's default fit ran alternately {args.repeats} times each "
        "(wall times of every run in brackets; the fastest is used); the other variants ran "
        "once. "
        "*CPU s* is process CPU time, less sensitive to other users of the machine.",
        "",
        *lines,
        "",
        f"- The naive loop's data path took {naive_io:.1f} s of its {base:.1f} s "
        f"({100 * naive_io / base:.0f}%): the most that holding features in memory can save "
        f"at batch size 1 on this device. Speed-up of the default fit: {default_ratio:.2f}x "
        f"wall; the >= 5x target is {'met' if default_ratio >= 5 else 'not met'} here.",
        "",
        *export_lines,
    ])
    atomic_write_text(args.out, doc)
    console.print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
