"""Bridge-Prompt tuning step: deduplicated, trimmed text vs the reference's per-clip prompts.

One run, same model state, same batches, same prompts and augmentation for both steps:

- ``ours``: every distinct prompt string of the step goes through the text tower once, at its
  own token length (:mod:`gesturebench_bridge_prompt.text`), and is gathered back;
- ``reference``: what the paper's code does -- each clip encodes its own K ordinal prompts,
  K semantic prompts, the integrated and the count prompt, all at the full 77-token context.

Both compute the same loss (checked per step), so the time ratio is the saving. Also measured:
text-tower forwards and tokens per step, and the peak resident memory of a training step per
batch size (one child process per point, ``ru_maxrss``; ``torch.cuda.max_memory_allocated`` on a
GPU).

Default configuration (runs in a few minutes on 2 CPU cores): the full-size ViT-B/16 *text*
tower (12 layers, width 512, 77-token context -- the part this optimisation touches) with the
tiny 64 px image tower plus a linear map to the 512-D joint space, batch 12, 16 frames, 6 slots,
bf16 autocast where the CPU has it. A full-size image tower (``--vision full``) adds the same
image cost to both steps (192 frames of ViT-B/16 per step), so its ratio is smaller; run it on a
GPU.

    .venv/bin/python bench/bridge_prompt.py [--steps 3] [--vision tiny|full] [--threads 1]
                                            [--memory-batches 4,8,12] [--out FILE]
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from _machine import cpu_model  # noqa: E402  (bench/ is on sys.path)
from torch import nn

from gesturebench.data.clips import sample_clips
from gesturebench.interfaces import UNLABELED, TuningData
from gesturebench_bridge_prompt.loss import bridge_prompt_loss
from gesturebench_bridge_prompt.options import BridgePromptOptions
from gesturebench_bridge_prompt.train import BridgePromptTrainer, autocast
from gesturebench_clip.models import build_clip, clip_preprocess_spec
from gesturebench_jigsaws.gestures import jigsaws_vocabulary

HERE = Path(__file__).resolve().parent


def build_model(vision: str) -> tuple[nn.Module, int, tuple, tuple]:
    """Full ViT-B/16 CLIP (random weights); ``vision="tiny"`` swaps in the tiny image tower."""
    clip = build_clip("ViT-B-16", "random")
    size, mean, std = clip_preprocess_spec(clip)
    if vision == "tiny":
        tiny = build_clip("ViT-B-16", "random", preset="tiny")
        torch.manual_seed(0)
        clip.visual = nn.Sequential(tiny.visual, nn.Linear(tiny.embed_dim, clip.embed_dim))
        size, _, _ = clip_preprocess_spec(tiny)
    return clip, size, mean, std


def synthetic_labels(rng: np.random.Generator, n_labels: int) -> np.ndarray:
    """A JIGSAWS-like 90 s video at 30 fps: lead-in, gestures of 1-10 s, tail."""
    parts = [np.full(int(rng.integers(30, 150)), UNLABELED)]
    for _ in range(int(rng.integers(20, 30))):
        parts.append(np.full(int(rng.integers(30, 300)), int(rng.integers(0, n_labels))))
    parts.append(np.full(int(rng.integers(30, 150)), UNLABELED))
    return np.concatenate(parts)


def make_data(frames: int, seed: int = 0) -> TuningData:
    vocab = jigsaws_vocabulary()
    rng = np.random.default_rng(seed)
    labels = {f"video{i}": synthetic_labels(rng, len(vocab)) for i in range(4)}
    clips = sample_clips(labels, frames=frames, strides=(4, 8, 16))
    order = np.random.default_rng(seed).permutation(len(clips))
    clips = [clips[i] for i in order]

    def read_clip(clip, size):
        g = np.random.default_rng(clip.frames[0])
        return g.integers(0, 256, (len(clip.frames), size, size, 3), dtype=np.uint8)

    return TuningData("synthetic", "Suturing", vocab, vocab, clips, "description",
                      tuple(labels), "bench", read_clip, seed=seed)


def reference_loss(trainer: BridgePromptTrainer, raw: torch.Tensor, ids: list[int], epoch: int):
    """The paper code's text path: per clip, K ordinal + K semantic + integrated + count
    prompts, each at the full context, no deduplication."""
    clip, fusion = trainer.model.clip, trainer.model.fusion
    images = trainer.loader.augment(raw.to(trainer.device), ids, epoch)
    prompts = [trainer.prompts_for(i, epoch) for i in ids]
    k = trainer.opts.max_act
    strings = [s for p in prompts
               for s in [*trainer.builder.ordinals, *p.semantic, p.integrated, p.count]]
    tokens = trainer.tokens(strings).to(trainer.device)
    b, t = images.shape[:2]
    with autocast(trainer.device, trainer.amp):
        frames = clip.encode_image(images.flatten(0, 1)).reshape(b, t, -1)
        emb = clip.encode_text(tokens).reshape(b, 2 * k + 2, -1)
        out = fusion(frames, emb[:, :k])
    emb = emb.float()
    terms = bridge_prompt_loss(out.z_k.float(), out.z_c.float(), out.z_count.float(),
                               emb[:, k:2 * k], emb[:, 2 * k], emb[:, 2 * k + 1],
                               [p.keys for p in prompts], [p.n_actions for p in prompts],
                               clip.logit_scale, trainer.opts.target_sharpness)
    return terms, len(strings), len(strings) * tokens.shape[1]


def our_tokens(trainer: BridgePromptTrainer, ids: list[int], epoch: int) -> tuple[int, int]:
    """Text forwards and tokens (after trimming to each bucket's length) of our step."""
    from gesturebench_bridge_prompt.train import step_text

    text = step_text(trainer.builder.ordinals, [trainer.prompts_for(i, epoch) for i in ids])
    tokens = trainer.tokens(text.strings)
    ends = tokens.argmax(dim=-1) + 1
    bucket = trainer.opts.text_bucket
    groups = (ends + bucket - 1) // bucket
    work = sum(int(ends[groups == g].max()) * int((groups == g).sum())
               for g in torch.unique(groups))
    return len(text.strings), work


def make_trainer(args: argparse.Namespace, batch: int) -> BridgePromptTrainer:
    clip, size, mean, std = build_model(args.vision)
    data = make_data(args.frames)
    opts = BridgePromptOptions(weights="random", frames=args.frames, batch_size=batch,
                               warmup_epochs=0, workers=0, amp=args.amp)
    opts = opts.resolve(embed_dim=clip.embed_dim, text_width=clip.transformer.width,
                        input_size=size)
    import open_clip

    return BridgePromptTrainer(clip, open_clip.get_tokenizer("ViT-B-16"), data, opts,
                               input_size=size, mean=mean, std=std, device=args.device)


def step(trainer: BridgePromptTrainer, mode: str, raw: torch.Tensor, ids: list[int]
         ) -> tuple[float, float, int, int]:
    """One optimiser step; returns (seconds, loss, text forwards, text tokens)."""
    sync = torch.cuda.synchronize if trainer.device.type == "cuda" else (lambda: None)
    torch.manual_seed(1234)  # same dropout masks in both modes
    sync()
    start = time.perf_counter()
    if mode == "reference":
        terms, n_text, n_tok = reference_loss(trainer, raw, ids, 0)
    else:
        terms, n_text = trainer.batch_loss(raw, ids, 0)
        n_tok = 0
    trainer.optimizer.zero_grad(set_to_none=True)
    terms.total.backward()
    trainer.optimizer.step()
    sync()
    seconds = time.perf_counter() - start
    if mode == "ours":
        n_text, n_tok = our_tokens(trainer, ids, 0)
    return seconds, float(terms.total.detach()), n_text, n_tok


def time_modes(args: argparse.Namespace) -> dict[str, Any]:
    trainer = make_trainer(args, args.batch)
    model0 = copy.deepcopy(trainer.model.state_dict())
    opt0 = copy.deepcopy(trainer.optimizer.state_dict())
    batches = [list(range(i * args.batch, (i + 1) * args.batch))
               for i in range(args.steps + 1)]
    raws = [torch.stack([trainer.loader.read(i) for i in ids]) for ids in batches]
    results: dict[str, Any] = {"amp": str(trainer.amp).replace("torch.", "") if trainer.amp
                               else "fp32"}
    # Equal loss, exactly: both text paths in fp32 on the first batch, no step taken.
    amp, trainer.amp = trainer.amp, None
    with torch.no_grad():
        torch.manual_seed(1234)
        ref32 = float(reference_loss(trainer, raws[0], batches[0], 0)[0].total)
        torch.manual_seed(1234)
        ours32 = float(trainer.batch_loss(raws[0], batches[0], 0)[0].total)
    trainer.amp = amp
    results["fp32_loss"] = {"reference": ref32, "ours": ours32}
    for mode in ("reference", "ours"):
        trainer.model.load_state_dict(model0)
        trainer.optimizer.load_state_dict(opt0)
        trainer.model.train()
        runs = [step(trainer, mode, raw, ids) for raw, ids in zip(raws, batches, strict=True)]
        timed = runs[1:]  # the first step warms up kernels and caches
        results[mode] = {
            "seconds_per_step": float(np.mean([r[0] for r in timed])),
            "seconds_each": [round(r[0], 3) for r in timed],
            "loss_each": [r[1] for r in runs],
            "text_forwards_per_step": float(np.mean([r[2] for r in runs])),
            "text_tokens_per_step": float(np.mean([r[3] for r in runs])),
        }
        print(f"{mode:9s} {results[mode]['seconds_per_step']:.2f} s/step, "
              f"{results[mode]['text_forwards_per_step']:.1f} text forwards/step", flush=True)
    ref, ours = results["reference"], results["ours"]
    results["speedup"] = ref["seconds_per_step"] / ours["seconds_per_step"]
    results["max_loss_difference"] = max(abs(a - b) for a, b in
                                         zip(ref["loss_each"], ours["loss_each"], strict=True))
    results["loss_scale"] = float(np.mean(ref["loss_each"]))
    return results


class PeakRSS:
    """Samples this process's resident memory every few milliseconds (``ru_maxrss`` would
    also count the parent's pages inherited at fork)."""

    def __init__(self) -> None:
        import psutil

        self.proc = psutil.Process()
        self.peak = self.proc.memory_info().rss
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._poll, daemon=True)
        self._thread.start()

    def _poll(self) -> None:
        while not self._stop.wait(0.002):
            self.peak = max(self.peak, self.proc.memory_info().rss)

    def stop(self) -> int:
        self._stop.set()
        self._thread.join()
        return max(self.peak, self.proc.memory_info().rss)


def memory_child(args: argparse.Namespace) -> None:
    """Two steps of one mode at one batch size; prints peak memory as JSON."""
    trainer = make_trainer(args, args.batch)
    cuda = trainer.device.type == "cuda"
    if cuda:
        torch.cuda.reset_peak_memory_stats()
        base = torch.cuda.memory_allocated()
    else:
        meter = PeakRSS()
        base = meter.peak
    for n in range(2):
        ids = list(range(n * args.batch, (n + 1) * args.batch))
        raw = torch.stack([trainer.loader.read(i) for i in ids])
        step(trainer, args.mode, raw, ids)
    peak = torch.cuda.max_memory_allocated() if cuda else meter.stop()
    print(json.dumps({"peak_bytes": peak, "base_bytes": base,
                      "kind": "CUDA memory allocated" if cuda else "process resident memory"}))


def memory_table(args: argparse.Namespace) -> list[dict[str, Any]]:
    rows = []
    for batch in args.memory_batches:
        row: dict[str, Any] = {"batch": batch}
        for mode in ("reference", "ours"):
            cmd = [sys.executable, __file__, "--memory-child", "--mode", mode, "--batch",
                   str(batch), "--vision", args.vision, "--frames", str(args.frames),
                   "--amp", args.amp, "--device", args.device]
            if args.threads:
                cmd += ["--threads", str(args.threads)]
            out = subprocess.run(cmd, capture_output=True, text=True, check=True)
            found = json.loads(out.stdout.strip().splitlines()[-1])
            row[mode] = found["peak_bytes"] / 2**30
            row["base"] = found["base_bytes"] / 2**30
            row["kind"] = found["kind"]
        print(f"batch {batch}: reference {row['reference']:.2f} GiB, ours {row['ours']:.2f} GiB",
              flush=True)
        rows.append(row)
    return rows


def write_markdown(path: Path, args: argparse.Namespace, timing: dict[str, Any],
                   memory: list[dict[str, Any]]) -> None:
    ref, ours = timing["reference"], timing["ours"]
    device = (torch.cuda.get_device_name() if args.device.startswith("cuda")
              else f"{cpu_model()} ({os.cpu_count()} cores, {torch.get_num_threads()} torch "
                   f"thread(s), load average {os.getloadavg()[0]:.1f} at the end)")
    lines = [
        "# Bridge-Prompt tuning step: deduplicated text vs per-clip prompts",
        "",
        f"Measured by `bench/bridge_prompt.py` on {device} (torch {torch.__version__}), "
        f"{time.strftime('%Y-%m-%d')}.",
        "",
        f"Configuration: ViT-B/16 text tower at full size (12 layers, width 512, 77 tokens), "
        f"{'tiny 64 px image tower + linear map to 512-D' if args.vision == 'tiny' else 'full ViT-B/16 image tower (224 px)'}, "
        f"batch {args.batch}, {args.frames} frames, max_act 6, autocast {timing['amp']}, "
        f"fusion dropout 0.1 (same masks in both); "
        f"{args.steps} timed steps after one warm-up step, same state, batches, prompts and "
        "augmentation for both.",
        "",
        "Why this configuration: the saving is on the text side, and the full ViT-B/16 text "
        "tower is what the paper trains. A full ViT-B/16 image tower costs both variants the "
        "same: 192 frames forward and backward per step, about 30 s on a 2-core CPU (from ~20 "
        "frames/s bf16 inference) -- it would make the run take an hour and only dilute the "
        "ratio (with it, the step would be roughly (30 + ref) / (30 + ours) faster: the text "
        "saving per step is the same). Use `--vision full` on a GPU for that figure.",
        "",
        "| step | s/step | text forwards/step | text tokens/step | loss (first step) |",
        "|---|---|---|---|---|",
        f"| reference (per clip, 77 tokens) | {ref['seconds_per_step']:.2f} | "
        f"{ref['text_forwards_per_step']:.0f} | {ref['text_tokens_per_step']:.0f} | "
        f"{ref['loss_each'][0]:.4f} |",
        f"| ours (distinct prompts, trimmed) | {ours['seconds_per_step']:.2f} | "
        f"{ours['text_forwards_per_step']:.1f} | {ours['text_tokens_per_step']:.0f} | "
        f"{ours['loss_each'][0]:.4f} |",
        "",
        f"**Speed-up: {timing['speedup']:.1f}x** per step.",
        "",
        f"Equal loss: in fp32 on the first batch, reference {timing['fp32_loss']['reference']:.6f}"
        f" vs ours {timing['fp32_loss']['ours']:.6f}; under {timing['amp']} over the "
        f"{len(ref['loss_each'])} training steps the largest difference is "
        f"{timing['max_loss_difference']:.2e} (loss about {timing['loss_scale']:.1f}; rounding of "
        "differently shaped matrix products).",
        "",
        f"Per-step seconds: reference {ref['seconds_each']}, ours {ours['seconds_each']}.",
        "",
        f"Peak memory over two training steps ({memory[0]['kind'] if memory else '-'}, sampled "
        "every 2 ms; the model alone, before the first step, is the last column):",
        "",
        "| batch | reference GiB | ours GiB | model before the steps GiB |",
        "|---|---|---|---|",
    ]
    lines += [f"| {r['batch']} | {r['reference']:.2f} | {r['ours']:.2f} | {r['base']:.2f} |"
              for r in memory]
    lines.append("")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines))
    print(f"wrote {path}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--vision", choices=("tiny", "full"), default="tiny")
    parser.add_argument("--batch", type=int, default=12)
    parser.add_argument("--frames", type=int, default=16)
    parser.add_argument("--steps", type=int, default=3)
    parser.add_argument("--amp", choices=("auto", "bf16", "off"), default="auto")
    parser.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    parser.add_argument("--memory-batches", type=lambda s: [int(x) for x in s.split(",") if x],
                        default=[4, 8, 12])
    parser.add_argument("--threads", type=int, default=None,
                        help="torch threads (default: torch's choice); 1 gives stable "
                             "timings on a shared machine")
    parser.add_argument("--out", type=Path, default=HERE / "figures" / "bridge_prompt.md")
    parser.add_argument("--memory-child", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--mode", choices=("reference", "ours"), default="ours",
                        help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    if args.memory_child:
        memory_child(args)
        return
    timing = time_modes(args)
    memory = memory_table(args)
    write_markdown(args.out, args, timing, memory)


if __name__ == "__main__":
    main()
