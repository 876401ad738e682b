"""Bridge-Prompt tuning loop: both CLIP towers and the fusion module train together.

Reproducibility: every random draw of a sample (its template choices, its augmentation) comes
from a generator seeded by ``(seed, epoch, sample)``, the epoch's shuffle from ``(seed, epoch)``
and dropout from the global torch RNG reseeded at each epoch (inside ``fork_rng``, so the
caller's RNG is untouched). A checkpoint is written atomically after every epoch with the model,
optimizer, scheduler and RNG states, so a killed run that resumes from it ends bit-identical to
an uninterrupted one on the CPU.

Multi-GPU: under ``torchrun`` (``WORLD_SIZE`` > 1) the process group is initialised from the
environment, the model is wrapped in DDP, every global batch is split across ranks
(``batch[rank::world]``), the embeddings are all-gathered with gradients so the contrastive loss
sees the whole global batch (as the paper's DataParallel did), and only rank 0 writes.

Numerics: ``mixed`` (default) trains fp32 weights under ``amp``; ``fp16-weights`` holds the CLIP
towers' weights in fp16 and steps fp32 masters that are rounded back after every step, as the
paper's code did (:mod:`.numerics`).
"""

from __future__ import annotations

import contextlib
import math
import os
import random
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from gesturebench.cache import content_key
from gesturebench.checkpoints import load_torch_checkpoint, save_torch_checkpoint
from gesturebench.device import resolve_precision
from gesturebench.errors import GestureBenchError
from gesturebench.interfaces import TuningData

from .augment import AugmentConfig, augment_clip, normalize
from .fusion import BridgePromptFusion
from .loss import LossTerms, bridge_prompt_loss
from .numerics import HalfWeights, fp16_parameters
from .options import BridgePromptOptions
from .prompts import ClipPrompts, PromptBuilder
from .samples import Sample, make_samples
from .text import PromptTokens, dedupe, encode_text

CHECKPOINT = "checkpoint.pt"
CHECKPOINT_FORMAT = 1
#: Options that do not change the result, left out of the run key.
_NOT_IN_RUN_KEY = ("workers", "cache_dir")


def derive_seed(*parts: int) -> int:
    """A 63-bit seed mixed from integers (stable across processes and platforms)."""
    state = np.random.SeedSequence([int(p) & 0xFFFFFFFF for p in parts]).generate_state(2)
    return (int(state[0]) << 31 ^ int(state[1])) & ((1 << 63) - 1)


class BridgePromptModel(nn.Module):
    """CLIP + fusion in one module, so that DDP sees every trained parameter in forward."""

    def __init__(self, clip: nn.Module, fusion: BridgePromptFusion) -> None:
        super().__init__()
        self.clip = clip
        self.fusion = fusion

    def forward(self, images: torch.Tensor, tokens: torch.Tensor, ordinal_rows: torch.Tensor,
                *, trim: bool = True, bucket: int = 16
                ) -> tuple[torch.Tensor, ...]:
        """``images``: (B, T, 3, H, W); ``tokens``: (U, 77) distinct prompts; returns
        ``z_k, z_c, z_count, text (U, D), logit_scale``."""
        b, t = images.shape[:2]
        frames = self.clip.encode_image(images.flatten(0, 1)).reshape(b, t, -1)
        text = encode_text(self.clip, tokens, trim=trim, bucket=bucket)
        out = self.fusion(frames, text[ordinal_rows])
        return out.z_k, out.z_c, out.z_count, text, self.clip.logit_scale


@dataclass
class WarmupCosine:
    """Linear warm-up from 0, then cosine to 0 at ``epochs``; updated every ``every`` steps
    of an epoch, as the reference scheduler was (a callable object so its state saves)."""

    steps_per_epoch: int
    epochs: float
    warmup: float
    every: int

    def __call__(self, step: int) -> float:
        epoch, it = divmod(step, self.steps_per_epoch)
        t = epoch + (it - it % self.every) / self.steps_per_epoch
        if t < self.warmup:
            return t / self.warmup
        if self.epochs <= self.warmup:
            return 1.0
        return 0.5 * (1 + math.cos(math.pi * min(1.0, (t - self.warmup)
                                                 / (self.epochs - self.warmup))))


def param_groups(clip: nn.Module, fusion: nn.Module, opts: BridgePromptOptions
                 ) -> list[dict[str, Any]]:
    """Visual tower, text tower (+ logit_scale), fusion; weight decay on every parameter."""
    visual = list(clip.visual.parameters())
    visual_ids = {id(p) for p in visual}
    text = [p for p in clip.parameters() if id(p) not in visual_ids]
    return [{"params": visual, "lr": opts.lr, "name": "visual"},
            {"params": text, "lr": opts.lr, "name": "text"},
            {"params": list(fusion.parameters()), "lr": opts.fusion_lr, "name": "fusion"}]


def amp_dtype(mode: str, device: torch.device, numerics: str = "mixed") -> torch.dtype | None:
    """bf16 for ``auto`` where the device computes training fast and correctly; ``None`` =
    full precision; fp16 whatever ``mode`` says when the weights are fp16 (the paper code's
    forward). An explicit ``bf16`` that this machine computes wrongly is refused."""
    if numerics == "fp16-weights":
        return torch.float16
    if mode == "off":
        return None
    chosen = resolve_precision(str(device), "bf16" if mode == "bf16" else "auto", "training")
    return torch.bfloat16 if chosen == "bf16" else None


def autocast(device: torch.device, dtype: torch.dtype | None) -> contextlib.AbstractContextManager:
    if dtype is None:
        return contextlib.nullcontext()
    return torch.autocast(device.type, dtype=dtype)


# ---- distributed ---------------------------------------------------------------------------


@dataclass(frozen=True)
class DistInfo:
    rank: int = 0
    world: int = 1
    local_rank: int = 0

    @property
    def main(self) -> bool:
        return self.rank == 0


def init_distributed(device: str) -> DistInfo:
    """Join the torchrun process group when ``WORLD_SIZE`` > 1 (env:// initialisation)."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return DistInfo()
    import torch.distributed as dist

    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    if not dist.is_initialized():
        use_cuda = torch.cuda.is_available() and not device.startswith("cpu")
        dist.init_process_group("nccl" if use_cuda else "gloo")
    return DistInfo(dist.get_rank(), dist.get_world_size(), local_rank)


def resolve_device(device: str, dist_info: DistInfo) -> torch.device:
    if device == "auto":
        device = "cuda" if torch.cuda.is_available() else "cpu"
    dev = torch.device(device)
    if dev.type == "cuda" and dist_info.world > 1:
        dev = torch.device("cuda", dist_info.local_rank)
    if dev.type == "cuda":
        torch.cuda.set_device(dev)
    return dev


def _gather(tensors: Sequence[torch.Tensor], dist_info: DistInfo) -> list[torch.Tensor]:
    """All-gather along dim 0 with gradients flowing back to each rank's part."""
    if dist_info.world == 1:
        return list(tensors)
    from torch.distributed.nn.functional import all_gather

    return [torch.cat(all_gather(t.contiguous()), dim=0) for t in tensors]


# ---- data ----------------------------------------------------------------------------------


class SampleLoader:
    """Decodes samples in threads, one batch ahead of the step that needs it; augments a
    batch on the training device (vectorised per clip, so it is cheap on a GPU too)."""

    def __init__(self, data: TuningData, samples: Sequence[Sample], opts: BridgePromptOptions,
                 input_size: int, mean: Sequence[float], std: Sequence[float], seed: int) -> None:
        if data.read_clip is None:
            raise GestureBenchError("tuning data has no read_clip: cannot decode clips")
        self.data = data
        self.samples = samples
        self.opts = opts
        self.seed = seed
        self.mean, self.std = tuple(mean), tuple(std)
        self.aug = AugmentConfig(size=input_size, scales=tuple(opts.scales), hflip=opts.hflip,
                                 jitter_p=opts.jitter_p, jitter_per=opts.jitter_per,  # type: ignore[arg-type]
                                 jitter_factors=opts.jitter_factors,  # type: ignore[arg-type]
                                 grayscale_p=opts.grayscale_p)
        #: what read_clip decodes: the read_size square, or whole frames (``crop_area: frame``)
        self.read_size = None if opts.crop_area == "frame" else opts.read_size
        self._frame_shape: tuple[int, ...] | None = None

    def read(self, sample_id: int) -> torch.Tensor:
        """(frames, read_size, read_size, 3) uint8 of one sample (``crop_area: frame``:
        (frames, H, W, 3), every video of one resolution so that a batch stacks)."""
        sample = self.samples[sample_id]
        raw = np.asarray(self.data.read_clip(sample.clip, self.read_size))
        n = len(sample.clip.frames)
        if self.read_size is not None:
            expected: tuple[int, ...] = (n, self.read_size, self.read_size, 3)
        else:
            expected = (n, *(self._frame_shape or raw.shape[1:]))
        if raw.shape != expected or raw.dtype != np.uint8:
            what = "" if self.read_size is not None else \
                " (crop_area: frame needs every tuning video at one resolution)"
            raise GestureBenchError(f"read_clip returned {raw.dtype}{raw.shape} for a clip of "
                                    f"{sample.clip.video_id}; expected uint8{expected}{what}")
        self._frame_shape = tuple(raw.shape[1:])
        return torch.from_numpy(np.ascontiguousarray(raw))[list(sample.index)]

    def augment(self, raw: torch.Tensor, sample_ids: Sequence[int], epoch: int) -> torch.Tensor:
        """(B, T, H, W, 3) uint8 -> (B, T, 3, size, size) normalised floats, same device."""
        out = []
        for clip, sample_id in zip(raw, sample_ids, strict=True):
            gen = torch.Generator().manual_seed(derive_seed(self.seed, epoch, sample_id, 2))
            out.append(normalize(augment_clip(clip, self.aug, gen), self.mean, self.std))
        return torch.stack(out)

    def batches(self, batches: Sequence[Sequence[int]]) -> Iterator[torch.Tensor]:
        """Raw uint8 batches, decoded ahead in ``opts.workers`` threads."""
        if self.opts.workers == 0:
            for ids in batches:
                yield torch.stack([self.read(i) for i in ids])
            return
        with ThreadPoolExecutor(self.opts.workers, thread_name_prefix="bp-read") as pool:
            def submit(ids: Sequence[int]) -> list[Future]:
                return [pool.submit(self.read, i) for i in ids]

            pending = submit(batches[0]) if batches else []
            for n in range(len(batches)):
                current = pending
                pending = submit(batches[n + 1]) if n + 1 < len(batches) else []
                yield torch.stack([f.result() for f in current])


# ---- the trainer ---------------------------------------------------------------------------


@dataclass
class StepText:
    """The text inputs of one step: distinct prompts and where each use finds its row."""

    strings: list[str]
    ordinal_rows: list[int]  #: (K,)
    semantic_rows: list[list[int]]  #: (b, K)
    integrated_rows: list[int]  #: (b,)
    count_rows: list[int]  #: (b,)


def step_text(ordinals: Sequence[str], prompts: Sequence[ClipPrompts]) -> StepText:
    k = len(ordinals)
    flat = (list(ordinals) + [s for p in prompts for s in p.semantic]
            + [p.integrated for p in prompts] + [p.count for p in prompts])
    strings, inv = dedupe(flat)
    b = len(prompts)
    sem = inv[k:k + b * k]
    return StepText(strings, inv[:k], [sem[i * k:(i + 1) * k] for i in range(b)],
                    inv[k + b * k:k + b * k + b], inv[k + b * k + b:])


class BridgePromptTrainer:
    """Owns one tuning run: samples, prompts, model, optimiser, schedule, checkpoints."""

    def __init__(self, clip: nn.Module, tokenizer: Callable, data: TuningData,
                 opts: BridgePromptOptions, *, input_size: int, mean: Sequence[float],
                 std: Sequence[float], device: str = "cpu") -> None:
        self.opts = opts
        self.data = data
        for p in clip.parameters():  # nothing is frozen: both towers train
            p.requires_grad_(True)
        #: training randomness: the encoder's seed mixed with the tuning data's (cell) seed
        self.seed = derive_seed(opts.seed, data.seed)
        self.dist = init_distributed(device)
        self.device = resolve_device(device, self.dist)
        self.sample_set = make_samples(data.clips, data.vocabulary, data.full_vocabulary,
                                       frames=opts.frames, max_act=opts.max_act,
                                       overflow=opts.overflow)  # type: ignore[arg-type]
        self.samples = self.sample_set.samples
        if not self.samples:
            raise GestureBenchError(
                f"no tuning clips for {data.dataset}/{data.task}: {len(data.clips)} clips given,"
                f" {self.sample_set.dropped} dropped for more than max_act={opts.max_act} "
                "actions (try overflow: split or shorter strides)")
        self.builder = PromptBuilder(data.vocabulary, data.full_vocabulary,
                                     label_text=data.label_text, max_act=opts.max_act,
                                     sil_text=opts.sil_text,  # type: ignore[arg-type]
                                     gap_text=opts.gap_text,
                                     index_phrase=opts.index_phrase,  # type: ignore[arg-type]
                                     positives=opts.positives)  # type: ignore[arg-type]
        self.tokens = PromptTokens(tokenizer, getattr(clip, "context_length", 77))
        self.loader = SampleLoader(data, self.samples, opts, input_size, mean, std, self.seed)
        self.amp = amp_dtype(opts.amp, self.device, opts.numerics)
        #: the paper code's fp16 towers (numerics.py); None under ``numerics: mixed``
        self.half = HalfWeights(fp16_parameters(clip)) if opts.numerics == "fp16-weights" \
            else None

        batch = min(opts.batch_size, len(self.samples))
        if batch % self.dist.world:
            raise GestureBenchError(f"batch_size {batch} is not divisible by the "
                                    f"{self.dist.world} processes")
        self.batch_size = batch
        n = len(self.samples)
        self.steps_per_epoch = n // batch if opts.drop_last else -(-n // batch)

        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(derive_seed(self.seed, 0xF05E))
            fusion = BridgePromptFusion(
                clip.text_projection.shape[1] if isinstance(clip.text_projection, torch.Tensor)
                else clip.text_projection.out_features,
                opts.frames, layers=opts.fusion_layers, heads=opts.fusion_heads,  # type: ignore[arg-type]
                ffn=opts.fusion_ffn, dropout=opts.fusion_dropout)  # type: ignore[arg-type]
        self.model = BridgePromptModel(clip, fusion).to(self.device)
        groups = param_groups(clip, fusion, opts)
        if self.half is not None:
            groups = self.half.param_groups(groups)  # fp32 masters where weights are fp16
        self.optimizer = torch.optim.AdamW(groups, lr=opts.lr, betas=tuple(opts.betas),
                                           eps=opts.eps, weight_decay=opts.weight_decay)
        self.scheduler = torch.optim.lr_scheduler.LambdaLR(
            self.optimizer, WarmupCosine(self.steps_per_epoch, opts.epochs, opts.warmup_epochs,
                                         opts.lr_update_every))
        self.ddp: nn.Module = self.model
        if self.dist.world > 1:
            from torch.nn.parallel import DistributedDataParallel

            ids = [self.device.index] if self.device.type == "cuda" else None
            self.ddp = DistributedDataParallel(self.model, device_ids=ids)
        self.epoch = 0
        self.history: dict[str, Any] = {"loss": [], "loss_integrated": [], "loss_ordinal": [],
                                        "loss_count": [], "text_forwards": [], "seconds": []}
        self.steps_done = 0

    # ---- identity and checkpoints ------------------------------------------------------

    def run_key(self) -> str:
        """What identifies this run: a checkpoint of another run is never resumed."""
        if getattr(self, "_run_key", None):
            return self._run_key
        opts = {k: v for k, v in self.opts.to_json().items() if k not in _NOT_IN_RUN_KEY}
        clips = [[c.video_id, list(c.frames), list(c.labels), c.stride] for c in self.data.clips]
        self._run_key = content_key({
            "options": opts, "dataset": self.data.dataset, "task": self.data.task,
            "split_hash": self.data.split_hash, "label_text": self.data.label_text,
            "vocabulary": list(self.data.vocabulary.ids), "clips": content_key(clips),
            "seed": self.data.seed})
        return self._run_key

    def save_checkpoint(self, workdir: Path) -> None:
        if not self.dist.main:
            return
        state = {
            "format": CHECKPOINT_FORMAT, "run_key": self.run_key(), "epoch": self.epoch,
            "steps_done": self.steps_done, "history": self.history,
            "model": self.model.state_dict(), "optimizer": self.optimizer.state_dict(),
            "scheduler": self.scheduler.state_dict(), "rng": _rng_state(),
        }
        save_torch_checkpoint(Path(workdir) / CHECKPOINT, state)

    def try_resume(self, workdir: Path) -> bool:
        """Resume from the newest readable checkpoint (a damaged one is skipped, with a
        warning, for the one before it, or tuning starts from scratch)."""
        path = Path(workdir) / CHECKPOINT

        def same_run(state: dict[str, Any]) -> None:
            if state.get("format") != CHECKPOINT_FORMAT or state.get("run_key") != self.run_key():
                raise GestureBenchError(f"{path}: checkpoint of another tuning run (different "
                                        "options or data); delete it or use another workdir")

        state = load_torch_checkpoint(path, ("model", "optimizer", "scheduler", "rng", "epoch"),
                                      check=same_run)
        if state is None:
            return False
        self.model.load_state_dict(state["model"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.scheduler.load_state_dict(state["scheduler"])
        _set_rng_state(state["rng"])
        self.epoch = int(state["epoch"])
        self.steps_done = int(state["steps_done"])
        self.history = state["history"]
        return True

    # ---- training ----------------------------------------------------------------------

    def epoch_batches(self, epoch: int) -> list[list[int]]:
        order = np.random.default_rng(derive_seed(self.seed, epoch, 1)).permutation(
            len(self.samples)).tolist()
        b = self.batch_size
        out = [order[i:i + b] for i in range(0, len(order), b)][:self.steps_per_epoch]
        w = self.dist.world
        return [ids[:len(ids) - len(ids) % w] for ids in out if len(ids) >= w]

    def prompts_for(self, sample_id: int, epoch: int) -> ClipPrompts:
        rng = random.Random(derive_seed(self.seed, epoch, sample_id, 3))
        return self.builder.build(self.samples[sample_id].slots, rng)

    def batch_loss(self, raw: torch.Tensor, global_ids: Sequence[int], epoch: int
                   ) -> tuple[LossTerms, int]:
        """The loss of this rank's ``raw`` uint8 clips within the global batch ``global_ids``
        (prompts and augmentation as drawn for ``epoch``), and the text forwards it took."""
        w, r = self.dist.world, self.dist.rank
        images = self.loader.augment(raw.to(self.device, non_blocking=True),
                                     global_ids[r::w], epoch)
        gathered = [i for rank in range(w) for i in global_ids[rank::w]]  # all_gather order
        prompts = {i: self.prompts_for(i, epoch) for i in gathered}
        text = step_text(self.builder.ordinals, [prompts[i] for i in global_ids[r::w]])
        tokens = self.tokens(text.strings).to(self.device)
        with autocast(self.device, self.amp):
            z_k, z_c, z_count, emb, logit_scale = self.ddp(
                images, tokens, torch.tensor(text.ordinal_rows, device=self.device),
                bucket=self.opts.text_bucket)
        emb = emb.float()
        sem = emb[torch.tensor(text.semantic_rows, device=self.device)]
        integ = emb[torch.tensor(text.integrated_rows, device=self.device)]
        cnt = emb[torch.tensor(text.count_rows, device=self.device)]
        z_k, z_c, z_count, sem, integ, cnt = _gather(
            [z_k.float(), z_c.float(), z_count.float(), sem, integ, cnt], self.dist)
        terms = bridge_prompt_loss(
            z_k, z_c, z_count, sem, integ, cnt,
            [prompts[i].keys for i in gathered], [prompts[i].n_actions for i in gathered],
            logit_scale, self.opts.target_sharpness)
        return terms, len(text.strings)

    def train_step(self, raw: torch.Tensor, global_ids: Sequence[int], epoch: int
                   ) -> tuple[float, list[float], int]:
        """One optimiser step; returns the loss, its three parts and the text forwards."""
        terms, n_text = self.batch_loss(raw, global_ids, epoch)
        self.optimizer.zero_grad(set_to_none=True)
        if self.half is not None:
            self.half.zero_grad()
        terms.total.backward()
        if self.half is not None:
            self.half.step(self.optimizer)
        else:
            self.optimizer.step()
        self.scheduler.step()
        self.steps_done += 1
        parts = [float(terms.integrated.detach()), float(terms.ordinal.detach().sum()),
                 float(terms.count.detach())]
        return float(terms.total.detach()), parts, n_text

    def fit(self, workdir: Path, *, progress: Any = None,
            stop_after_epoch: int | None = None) -> dict[str, Any]:
        workdir = Path(workdir)
        if self.dist.main:
            workdir.mkdir(parents=True, exist_ok=True)
        task = None
        if progress is not None and hasattr(progress, "add_task"):
            task = progress.add_task("bridge-prompt tuning",
                                     total=self.opts.epochs * self.steps_per_epoch)
        devices = [self.device.index or 0] if self.device.type == "cuda" else []
        with torch.random.fork_rng(devices=devices):
            resumed_from = self.epoch if self.try_resume(workdir) else None
            if task is not None:
                progress.update(task, completed=self.epoch * self.steps_per_epoch)
            self.model.train()
            while self.epoch < self.opts.epochs:
                if stop_after_epoch is not None and self.epoch >= stop_after_epoch:
                    break
                self._run_epoch(progress, task)
                self.epoch += 1
                self.save_checkpoint(workdir)
                if self.dist.world > 1:
                    torch.distributed.barrier()
        self.model.eval()
        return self.stats(resumed_from)

    def _run_epoch(self, progress: Any, task: Any) -> None:
        epoch = self.epoch
        torch.manual_seed(derive_seed(self.seed, epoch, self.dist.rank, 4))
        batches = self.epoch_batches(epoch)
        local = [ids[self.dist.rank::self.dist.world] for ids in batches]
        start = time.perf_counter()
        losses: list[float] = []
        parts: list[list[float]] = []
        forwards = 0
        for ids, raw in zip(batches, self.loader.batches(local), strict=True):
            loss, terms, n_text = self.train_step(raw, ids, epoch)
            losses.append(loss)
            parts.append(terms)
            forwards += n_text
            if task is not None:
                progress.advance(task)
        mean = np.mean(parts, axis=0).tolist() if parts else [float("nan")] * 3
        self.history["loss"].append(float(np.mean(losses)) if losses else float("nan"))
        self.history["loss_integrated"].append(mean[0])
        self.history["loss_ordinal"].append(mean[1])
        self.history["loss_count"].append(mean[2])
        self.history["text_forwards"].append(forwards)
        self.history["seconds"].append(time.perf_counter() - start)

    def stats(self, resumed_from: int | None) -> dict[str, Any]:
        forwards = sum(self.history["text_forwards"])
        return {
            **self.history,
            "epochs_done": self.epoch, "finished": self.epoch >= self.opts.epochs,
            "steps": self.steps_done, "steps_per_epoch": self.steps_per_epoch,
            "text_forwards_total": forwards,
            "text_forwards_per_step": forwards / self.steps_done if self.steps_done else 0.0,
            "clips": self.sample_set.input_clips, "samples": len(self.samples),
            "dropped_clips": self.sample_set.dropped, "split_clips": self.sample_set.split,
            "batch_size": self.batch_size, "world_size": self.dist.world,
            "amp": str(self.amp).replace("torch.", "") if self.amp else "off",
            "numerics": self.opts.numerics,
            "resumed_from_epoch": resumed_from, "split_hash": self.data.split_hash,
            "run_key": self.run_key(),
        }


def _rng_state() -> dict[str, Any]:
    np_state = np.random.get_state()
    state: dict[str, Any] = {
        "torch": torch.get_rng_state(),
        "numpy": [np_state[0], torch.from_numpy(np_state[1].astype(np.int64)), int(np_state[2]),
                  int(np_state[3]), float(np_state[4])],
        "python": random.getstate(),
    }
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def _set_rng_state(state: dict[str, Any]) -> None:
    torch.set_rng_state(state["torch"])
    name, keys, pos, has_gauss, cached = state["numpy"]
    np.random.set_state((name, keys.numpy().astype(np.uint32), pos, has_gauss, cached))
    random.setstate(_as_tuple(state["python"]))
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def _as_tuple(obj: Any) -> Any:
    """``random.setstate`` wants tuples where a round trip may give lists."""
    if isinstance(obj, (list, tuple)):
        return tuple(_as_tuple(o) for o in obj)
    return obj
