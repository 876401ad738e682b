"""Supervised fine-tuning of a video backbone as a clip classifier (the paper's baselines).

The paper fine-tuned I3D and trained its 3D-ResNet on JIGSAWS clips with SGD (lr 0.1,
momentum 0.9, weight decay 1e-7, MultiStepLR at steps 300 and 1000) on one global split, so
the test user may have leaked into training. Here the caller hands in the fold's training
users only (:class:`TuningData`), each clip's label is the majority of its labelled frames
(clips with none are skipped), and the loss is cross-entropy.

Resumable and reproducible: the state is checkpointed atomically in ``workdir`` after every
epoch, and epoch ``e`` shuffles and draws dropout/augmentation from seeds derived from
``(seed, e)`` only — so a run killed after epoch 3 and resumed gives the same weights as one
that never stopped, and asking for more epochs later continues where it left off.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gesturebench.checkpoints import load_torch_checkpoint, save_torch_checkpoint
from gesturebench.device import autocast, resolve_precision
from gesturebench.errors import GestureBenchError
from gesturebench.interfaces import UNLABELED, Clip, TuningData

STATE_FILE = "supervised_tune.pt"


@dataclass(frozen=True)
class TuneConfig:
    """SGD settings (defaults: the paper's, per optimiser step) and the epoch count."""

    epochs: int = 5
    lr: float = 0.1
    momentum: float = 0.9
    weight_decay: float = 1e-7
    batch_size: int = 8
    lr_milestones: tuple[int, ...] = (300, 1000)
    dropout: float = 0.5
    precision: str = "auto"

    def resume_key(self) -> dict[str, Any]:
        """Everything but ``epochs``: a longer run may continue a shorter one's checkpoint."""
        d = asdict(self)
        d.pop("epochs")
        d["lr_milestones"] = list(self.lr_milestones)
        return d


@dataclass
class TuneInput:
    """How to turn a clip into the backbone's input."""

    frames_per_clip: int
    input_size: int
    mean: tuple[float, float, float]
    std: tuple[float, float, float]
    channels_last: bool = True
    crop_scale: float = 256 / 224  #: read a larger centre crop, then random-crop input_size
    extra: dict[str, Any] = field(default_factory=dict)


def majority_label(labels: Sequence[int]) -> int | None:
    """The most frequent labelled value (ties: the smallest), ``None`` if none is labelled."""
    counts = Counter(int(v) for v in labels if int(v) != UNLABELED)
    if not counts:
        return None
    best = max(counts.values())
    return min(v for v, c in counts.items() if c == best)


def training_items(clips: Sequence[Clip]) -> tuple[list[tuple[Clip, int]], int]:
    """``([(clip, label)], skipped)`` — clips without a labelled frame are skipped."""
    items, skipped = [], 0
    for clip in clips:
        label = majority_label(clip.labels)
        if label is None:
            skipped += 1
        else:
            items.append((clip, label))
    return items, skipped


def clip_tensor(frames: np.ndarray, spec: TuneInput, rng: np.random.Generator) -> Any:
    """``(T, h, w, 3)`` uint8 → normalised ``(3, F, S, S)`` float: ``F`` frames spread over the
    clip, a random ``S × S`` crop and a random horizontal flip."""
    import torch

    t = frames.shape[0]
    pick = np.linspace(0, t - 1, spec.frames_per_clip).round().astype(int)
    x = frames[pick]
    size = spec.input_size
    h, w = x.shape[1:3]
    top = int(rng.integers(0, h - size + 1))
    left = int(rng.integers(0, w - size + 1))
    x = x[:, top:top + size, left:left + size]
    if rng.random() < 0.5:
        x = x[:, :, ::-1]
    out = torch.from_numpy(np.ascontiguousarray(x)).permute(3, 0, 1, 2).float().div_(255)
    mean = torch.tensor(spec.mean).view(3, 1, 1, 1)
    std = torch.tensor(spec.std).view(3, 1, 1, 1)
    return (out - mean) / std


#: what a checkpoint must hold to be resumed from
STATE_KEYS = ("net", "classifier", "optimizer", "scheduler", "epoch")


def supervised_tune(net: Any, features: Any, feature_dim: int, data: TuningData, workdir: Path,
                    *, config: TuneConfig, spec: TuneInput, device: str = "cpu",
                    seed: int = 0, progress: Any = None) -> tuple[Any, dict[str, Any]]:
    """Fine-tune ``net`` (in place) with a new linear classifier over ``features(net, x)``.

    Returns ``(classifier, stats)``; ``net`` is left in eval mode on ``device``.
    """
    import torch
    from torch import nn

    if data.read_clip is None:
        raise GestureBenchError("supervised tuning needs TuningData.read_clip")
    items, skipped = training_items(data.clips)
    if not items:
        raise GestureBenchError(f"{data.dataset}/{data.task}: no tuning clip has a labelled "
                                f"frame ({len(data.clips)} clips)")
    num_classes = len(data.full_vocabulary)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        classifier = nn.Sequential(nn.Dropout(config.dropout), nn.Linear(feature_dim, num_classes))
    net.to(device)
    classifier.to(device)
    if spec.channels_last:
        net.to(memory_format=torch.channels_last_3d)
    params = [p for p in net.parameters() if p.requires_grad] + list(classifier.parameters())
    opt = torch.optim.SGD(params, lr=config.lr, momentum=config.momentum,
                          weight_decay=config.weight_decay)
    sched = torch.optim.lr_scheduler.MultiStepLR(opt, milestones=list(config.lr_milestones),
                                                 gamma=0.1)
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    state_path = workdir / STATE_FILE
    resume_key = {"config": config.resume_key(), "split_hash": data.split_hash,
                  "num_classes": num_classes, "seed": seed}
    start, losses, steps = 0, [], 0
    # a damaged checkpoint is skipped with a warning (the one before it, or from scratch)
    state = load_torch_checkpoint(state_path, STATE_KEYS)
    if state is not None and state.get("resume_key") == resume_key:
        net.load_state_dict(state["net"])
        classifier.load_state_dict(state["classifier"])
        opt.load_state_dict(state["optimizer"])
        sched.load_state_dict(state["scheduler"])
        start, losses, steps = state["epoch"], list(state["losses"]), state["steps"]

    read_size = max(spec.input_size, int(round(spec.input_size * spec.crop_scale)))
    batches_per_epoch = -(-len(items) // config.batch_size)
    task = None
    if progress is not None:
        task = progress.add_task(f"tune {data.task}", total=config.epochs * batches_per_epoch,
                                 completed=start * batches_per_epoch)
    loss_fn = nn.CrossEntropyLoss()
    for epoch in range(start, config.epochs):
        net.train()
        classifier.train()
        rng = np.random.default_rng([seed, epoch])
        torch.manual_seed(int(rng.integers(2**31)))
        order = rng.permutation(len(items))
        epoch_loss, n = 0.0, 0
        for b in range(0, len(order), config.batch_size):
            chosen = [items[i] for i in order[b:b + config.batch_size]]
            x = torch.stack([clip_tensor(data.read_clip(c, read_size), spec, rng)
                             for c, _ in chosen]).to(device)
            if spec.channels_last:
                x = x.contiguous(memory_format=torch.channels_last_3d)
            y = torch.tensor([label for _, label in chosen], device=device)
            with autocast(device, config.precision, work="training-3d"):
                logits = classifier(features(net, x))
            loss = loss_fn(logits.float(), y)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            sched.step()
            steps += 1
            epoch_loss += loss.item() * len(chosen)
            n += len(chosen)
            if task is not None:
                progress.advance(task)
        losses.append(epoch_loss / max(n, 1))
        save_torch_checkpoint(state_path, {
            "resume_key": resume_key, "epoch": epoch + 1, "steps": steps, "losses": losses,
            "net": net.state_dict(), "classifier": classifier.state_dict(),
            "optimizer": opt.state_dict(), "scheduler": sched.state_dict()})
    net.eval()
    classifier.eval()
    stats = {"epochs": config.epochs, "resumed_from_epoch": start, "steps": steps,
             "losses": losses, "clips": len(items), "skipped_clips": skipped,
             "num_classes": num_classes, "config": asdict(config),
             "precision": resolve_precision(str(device), config.precision, "training-3d")}
    return classifier, stats
