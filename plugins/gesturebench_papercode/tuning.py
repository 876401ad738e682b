"""The paper code's supervised recipe for its baselines, counted in optimiser steps.

``i3d/train_i3d.py`` and ``3DCNN_Resnet/train_3Dresnet.py`` both run SGD (lr 0.1, momentum 0.9,
weight decay 1e-7) for 2500 optimiser steps, each accumulating the gradients of 4 batches of
40 clips, with MultiStepLR (x0.1) after steps 300 and 1000. They differ in the loss:

- I3D (``loss: bce``): the logits of each output time step, linearly upsampled to the clip
  length, against one-hot frame labels (binary cross-entropy), averaged 0.5/0.5 with the BCE of
  the time-max logits against the time-max labels; each batch's loss divided by the
  accumulation (``accumulate: mean``).
- 3D-ResNet (``loss: ce``): cross-entropy on each clip's majority frame label, background
  (label 0) included (``background_class``); the undivided loss is backpropagated
  (``accumulate: sum``), so its effective step is 4x the I3D one.

Differences, all on purpose: the caller hands in the fold's tuning videos only (the code read
one global split); the code trained on frames with label 0 deleted, here clips keep their
unlabeled frames and, without ``background_class``, those frames are left out of the loss;
batches are an endless stream of epochs (each shuffled), so accumulation runs across an epoch
boundary where the code dropped the partial step; training stops at exactly ``steps`` (the code
overshot to the end of the epoch but extracted from the checkpoint of step 2500).

Resumable and reproducible: the state is checkpointed (``gesturebench.checkpoints``:
atomic, checksummed, the previous one kept) every ``checkpoint_every`` steps and at the end; batch ``b`` draws its clips, crops, flips and dropout from seeds derived
from ``(seed, b)`` only, so a resumed run ends where an uninterrupted one does, and a longer
``steps`` continues a shorter run's checkpoint. Clip decoding and augmentation reuse
``gesturebench_pytorchvideo.tuning`` (random crop and flip) and
``gesturebench_bridge_prompt.augment`` (the Bridge-Prompt augmentation the 3D-ResNet code used).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from gesturebench.checkpoints import load_torch_checkpoint, save_torch_checkpoint
from gesturebench.data.video import NATIVE_MARGIN, scale_up
from gesturebench.device import autocast, resolve_precision
from gesturebench.errors import GestureBenchError
from gesturebench.interfaces import UNLABELED, Clip, TuningData
from gesturebench_pytorchvideo.tuning import TuneInput, clip_tensor

STATE_FILE = "papercode_tune.pt"


@dataclass(frozen=True)
class StepRecipe:
    """The optimisation, loss and label rules of one tuning run (see the module doc)."""

    steps: int = 2500
    clip_batch: int = 40
    accumulation: int = 4
    accumulate: str = "mean"
    lr: float = 0.1
    momentum: float = 0.9
    weight_decay: float = 1e-7
    lr_milestones: tuple[int, ...] = (300, 1000)
    loss: str = "bce"
    background_class: bool = False
    augment: str = "crop-flip"  #: "crop-flip" (I3D code) or "bridge-prompt" (3D-ResNet code)
    #: "crop-flip" reads: "native" (the whole frame at its resolution, as the I3D code) or
    #: "resize" (the shorter side resized to input_size x crop_scale, centre square)
    crop: str = "resize"
    checkpoint_every: int = 50
    precision: str = "auto"

    def resume_key(self) -> dict[str, Any]:
        """Everything but ``steps`` and ``checkpoint_every``: a longer run may continue."""
        d = asdict(self)
        for key in ("steps", "checkpoint_every"):
            d.pop(key)
        d["lr_milestones"] = list(self.lr_milestones)
        return d


def class_count(data: TuningData, recipe: StepRecipe) -> int:
    """Gestures of the task, plus one background class when it is one."""
    return len(data.full_vocabulary) + (1 if recipe.background_class else 0)


def frame_targets(labels: Sequence[int], recipe: StepRecipe) -> np.ndarray:
    """Class per frame: gesture ``i`` -> ``i`` (``i + 1`` with a background class, which is
    0); unlabeled frames -> 0 with a background class, else -1 (left out of the loss)."""
    y = np.asarray(labels, dtype=np.int64)
    if recipe.background_class:
        return np.where(y == UNLABELED, 0, y + 1)
    return np.where(y == UNLABELED, -1, y)


def majority(targets: np.ndarray) -> int:
    """The most frequent class among the counted frames (ties: the smallest), as the code's
    ``bincount(...).argmax()``; -1 when no frame counts."""
    counted = targets[targets >= 0]
    return int(np.bincount(counted).argmax()) if counted.size else -1


def usable(clips: Sequence[Clip], recipe: StepRecipe) -> tuple[list[Clip], int]:
    """``(clips with at least one counted frame, number skipped)``."""
    keep = [c for c in clips if (frame_targets(c.labels, recipe) >= 0).any()]
    return keep, len(clips) - len(keep)


def _pick(n_frames: int, frames_per_clip: int) -> np.ndarray:
    """Which of a clip's frames are fed (all of them when the lengths agree)."""
    return np.linspace(0, n_frames - 1, frames_per_clip).round().astype(int)


def batch_inputs(clips: Sequence[Clip], data: TuningData, spec: TuneInput, recipe: StepRecipe,
                 rng: np.random.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """``(N, 3, F, S, S)`` augmented clips and their ``(N, F)`` frame targets."""
    read_size = max(spec.input_size, int(round(spec.input_size * spec.crop_scale)))
    native = recipe.augment == "crop-flip" and recipe.crop == "native"
    xs, ys = [], []
    for clip in clips:
        if native:  # the I3D code: a random input_size crop anywhere in the whole frame
            least = spec.input_size + NATIVE_MARGIN
            frames = np.stack([scale_up(f, least) for f in np.asarray(data.read_clip(clip, None))])
        else:
            frames = np.asarray(data.read_clip(clip, read_size))
        pick = _pick(frames.shape[0], spec.frames_per_clip)
        if recipe.augment == "bridge-prompt":
            from gesturebench_bridge_prompt.augment import AugmentConfig, augment_clip, normalize

            gen = torch.Generator().manual_seed(int(rng.integers(2**63 - 1)))
            x = augment_clip(torch.from_numpy(np.ascontiguousarray(frames[pick])),
                             AugmentConfig(size=spec.input_size), gen)
            xs.append(normalize(x, spec.mean, spec.std).permute(1, 0, 2, 3))
        else:
            xs.append(clip_tensor(frames, spec, rng))  # picks the same frames itself
        ys.append(frame_targets(np.asarray(clip.labels)[pick], recipe))
    return torch.stack(xs), torch.from_numpy(np.stack(ys))


def recipe_loss(logits: Callable[[torch.Tensor], torch.Tensor], x: torch.Tensor,
                targets: torch.Tensor, num_classes: int, recipe: StepRecipe) -> torch.Tensor:
    """The batch's loss under ``recipe.loss`` (see the module doc).

    ``logits(x)`` gives ``(N, C, T')`` per time step (``bce``) or ``(N, C)`` (``ce``)."""
    out = logits(x).float()
    if recipe.loss == "ce":
        y = torch.tensor([majority(t.numpy()) for t in targets], device=out.device)
        return F.cross_entropy(out, y)
    t = targets.shape[1]
    per_frame = F.interpolate(out, size=t, mode="linear")  # (N, C, T)
    counted = (targets >= 0).to(out.device)  # (N, T)
    onehot = F.one_hot(targets.clamp(min=0).to(out.device), num_classes).permute(0, 2, 1)
    weight = counted[:, None, :].expand_as(per_frame).float()
    onehot = onehot.float() * weight  # (N, C, T); frames left out are all-zero
    loc = F.binary_cross_entropy_with_logits(per_frame, onehot, weight=weight,
                                             reduction="sum") / weight.sum()
    masked = per_frame.masked_fill(~counted[:, None, :], float("-inf"))
    cls = F.binary_cross_entropy_with_logits(masked.max(dim=2).values,
                                             onehot.max(dim=2).values)
    return 0.5 * loc + 0.5 * cls


#: what a checkpoint must hold to be resumed from
STATE_KEYS = ("resume_key", "step", "net", "optimizer", "scheduler")


def step_tune(net: nn.Module, logits: Callable[[torch.Tensor], torch.Tensor], data: TuningData,
              workdir: Path, *, recipe: StepRecipe, spec: TuneInput, device: str = "cpu",
              seed: int = 0, progress: Any = None) -> dict[str, Any]:
    """Train ``net`` in place (its classifier already sized by :func:`class_count`).

    Returns the statistics; ``net`` is left in eval mode on ``device``.
    """
    if data.read_clip is None:
        raise GestureBenchError("supervised tuning needs TuningData.read_clip")
    clips, skipped = usable(data.clips, recipe)
    if not clips:
        raise GestureBenchError(f"{data.dataset}/{data.task}: no tuning clip has a labelled "
                                f"frame ({len(data.clips)} clips)")
    num_classes = class_count(data, recipe)
    net.to(device)
    if spec.channels_last:
        net.to(memory_format=torch.channels_last_3d)
    opt = torch.optim.SGD([p for p in net.parameters() if p.requires_grad], lr=recipe.lr,
                          momentum=recipe.momentum, weight_decay=recipe.weight_decay)
    sched = torch.optim.lr_scheduler.MultiStepLR(opt, milestones=list(recipe.lr_milestones),
                                                 gamma=0.1)
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    state_path = workdir / STATE_FILE
    resume_key = {"recipe": recipe.resume_key(), "split_hash": data.split_hash,
                  "num_classes": num_classes, "seed": seed, "frames": spec.frames_per_clip,
                  "size": spec.input_size, "clips": len(clips)}
    step, losses, resumed = 0, [], 0
    # a damaged checkpoint is skipped with a warning (the one before it, or from scratch)
    state = load_torch_checkpoint(state_path, STATE_KEYS)
    if state is not None and state["resume_key"] == resume_key and state["step"] <= recipe.steps:
        net.load_state_dict(state["net"])
        opt.load_state_dict(state["optimizer"])
        sched.load_state_dict(state["scheduler"])
        step, losses = int(state["step"]), list(state["losses"])
        resumed = step

    per_epoch = -(-len(clips) // recipe.clip_batch)
    scale = 1.0 / recipe.accumulation if recipe.accumulate == "mean" else 1.0
    task = None
    if progress is not None:
        task = progress.add_task(f"tune {data.task}", total=recipe.steps, completed=step)

    def batch(b: int) -> list[Clip]:
        epoch, i = divmod(b, per_epoch)
        order = np.random.default_rng([seed, epoch]).permutation(len(clips))
        return [clips[j] for j in order[i * recipe.clip_batch:(i + 1) * recipe.clip_batch]]

    def save() -> None:
        save_torch_checkpoint(state_path, {"resume_key": resume_key, "step": step, "losses": losses,
                           "net": net.state_dict(), "optimizer": opt.state_dict(),
                           "scheduler": sched.state_dict()})

    net.train()
    with torch.random.fork_rng(devices=[]):
        while step < recipe.steps:
            opt.zero_grad(set_to_none=True)
            total = 0.0
            for k in range(recipe.accumulation):
                b = step * recipe.accumulation + k
                rng = np.random.default_rng([seed, b, 1])
                torch.manual_seed(int(rng.integers(2**31)))  # dropout of this batch
                x, y = batch_inputs(batch(b), data, spec, recipe, rng)
                x = x.to(device)
                if spec.channels_last:
                    x = x.contiguous(memory_format=torch.channels_last_3d)
                with autocast(device, recipe.precision, work="training-3d"):
                    loss = recipe_loss(logits, x, y, num_classes, recipe)
                (loss * scale).backward()
                total += float(loss.detach()) * scale
            opt.step()
            sched.step()
            step += 1
            losses.append(total)
            if task is not None:
                progress.advance(task)
            if step % recipe.checkpoint_every == 0 or step == recipe.steps:
                save()
    net.eval()
    return {"steps": step, "resumed_from_step": resumed, "losses": losses,
            "clips": len(clips), "skipped_clips": skipped, "num_classes": num_classes,
            "batches_per_epoch": per_epoch, "recipe": asdict(recipe),
            "precision": resolve_precision(str(device), recipe.precision, "training-3d")}
