"""Where an MS-TCN++ training step spends its time, and what it costs whatever its length.

Per phase, per layer kind and per op; then the default fit's step at short lengths beside the
fold's, whose line's intercept is the cost that no video length changes.

Steps of batch 1 on a synthetic fold of the bench's size (``head.make_fold``), for
gesturebench's default kernels, the eager route they take without the compiled layer (where
the default is the compiled layer), the other GEMM route and ``kernels: reference``
(``nn.Conv1d``), interleaved step by step so that both see the same machine load. Times are this thread's CPU seconds
(``time.thread_time``), which other processes on a shared machine disturb less than wall
time; the per-op table comes from ``torch.profiler`` (its self times, as shares).

    .venv/bin/python bench/head_profile.py --threads 1 --steps 6

Prints markdown tables (the MS-TCN++ section of BENCHMARKS.md quotes them).
"""

from __future__ import annotations

import argparse
import os
import time
from collections import defaultdict
from collections.abc import Callable
from types import SimpleNamespace
from typing import Any

import torch
from _machine import cpu_model  # noqa: E402  (bench/ is on sys.path)
from head import gemm_rates, make_fold, sgemm_rate, training_flops

import gesturebench
from gesturebench_mstcn import kernels
from gesturebench_mstcn.base import collate
from gesturebench_mstcn.kernels import eager_route, gemm_route
from gesturebench_mstcn.layers import DilatedResidualLayer, DualDilatedLayer
from gesturebench_mstcn.optim import FlatAdam

COMPILED_STAGE = kernels.compiled_stage
#: the layer kinds timed one by one, by the module classes that compute them
LAYER_KINDS = {DualDilatedLayer: "PG dual-dilated layer (x11)",
               DilatedResidualLayer: "R dilated residual layer (x30)"}


class LayerClock:
    """Thread CPU seconds spent in each layer kind's forward and backward.

    The forward is timed by module hooks; the backward from the moment the gradient of a
    layer's output arrives to the moment its input's gradient is complete (tensor hooks)."""

    def __init__(self, model: torch.nn.Module) -> None:
        self.seconds: dict[str, float] = defaultdict(float)
        self.enabled = False
        for module in model.modules():
            kind = LAYER_KINDS.get(type(module))
            if kind is not None:
                module.register_forward_pre_hook(self._pre(kind))
                module.register_forward_hook(self._post(kind))
                module.time_major = self._timed(module, kind, module.time_major)

    def _pre(self, kind: str) -> Callable[..., None]:
        def hook(module: Any, inputs: tuple[torch.Tensor, ...]) -> None:
            module._clock_started = time.thread_time()
            x = inputs[0]
            if self.enabled and x.requires_grad:
                x.register_hook(lambda g, m=module: self._stop(m, f"{kind} backward"))
        return hook

    def _post(self, kind: str) -> Callable[..., None]:
        def hook(module: Any, inputs: Any, out: torch.Tensor) -> None:
            if self.enabled:
                self.seconds[f"{kind} forward"] += time.thread_time() - module._clock_started
                out.register_hook(lambda g, m=module: self._start(m))
        return hook

    def _timed(self, module: Any, kind: str, method: Callable[..., torch.Tensor]
               ) -> Callable[..., torch.Tensor]:
        """``method`` (a layer's time-major forward, which bypasses module hooks) timed as
        its forward hooks time ``forward``."""
        pre, post = self._pre(kind), self._post(kind)

        def timed(x: torch.Tensor, mask: torch.Tensor | None, *route: str) -> torch.Tensor:
            pre(module, (x, mask))
            out = method(x, mask, *route)
            post(module, (x, mask), out)
            return out
        return timed

    def stage(self, run: Callable[..., torch.Tensor]) -> Callable[..., torch.Tensor]:
        """``run`` (:func:`~kernels.compiled_stage`, a stage's layers as one node, which
        bypasses their hooks) timed as the layers of its kind: all of one stage's are."""
        def timed(x: torch.Tensor, layers: Any) -> torch.Tensor:
            kind = LAYER_KINDS[DilatedResidualLayer if layers[0].pointwise is not None
                               else DualDilatedLayer]
            stage = SimpleNamespace()
            self._pre(kind)(stage, (x,))
            out = run(x, layers)
            self._post(kind)(stage, (x,), out)
            return out
        return timed

    def _start(self, module: Any) -> None:
        module._clock_backward = time.thread_time()

    def _stop(self, module: Any, key: str) -> None:
        self.seconds[key] += time.thread_time() - module._clock_backward


class Trainer:
    """One head, its fused Adam and its fold, stepping one video at a time."""

    def __init__(self, videos: Any, clock: bool, **options: Any) -> None:
        self.head = gesturebench.create_head("mstcn++", in_dim=videos.dim,
                                             num_classes=videos.classes, **options)
        self.head.train()
        self.videos = self.head._training_tensors(videos.feats, videos.labels,
                                                  torch.device("cpu"))
        self.optimiser = FlatAdam(list(self.head.parameters()), lr=5e-4, weight_decay=0.0)
        self.phases: dict[str, float] = defaultdict(float)
        self.clock = LayerClock(self.head) if clock else None

    def step(self, i: int, timed: bool) -> None:
        kernels.compiled_stage = self.clock.stage(COMPILED_STAGE) if self.clock \
            else COMPILED_STAGE
        marks = [time.thread_time()]
        x, y, mask = collate([self.videos[i % len(self.videos)]])
        marks.append(time.thread_time())
        with torch.profiler.record_function("## forward"):
            out = self.head.run(x, mask)
        marks.append(time.thread_time())
        with torch.profiler.record_function("## loss"):
            loss = self.head.loss(out, y, mask)
        marks.append(time.thread_time())
        with torch.profiler.record_function("## backward"):
            self.optimiser.zero_grad()
            loss.backward()
        marks.append(time.thread_time())
        with torch.profiler.record_function("## optimiser"):
            self.optimiser.step()
        marks.append(time.thread_time())
        if timed:
            for name, a, b in zip(("data (collate)", "forward", "loss", "backward",
                                   "Adam step"), marks, marks[1:], strict=False):
                self.phases[name] += b - a


class Fold:
    def __init__(self, n: int, frames: int, dim: int, classes: int) -> None:
        self.feats, self.labels = make_fold(n, frames, dim, classes, 0)
        self.dim, self.classes = dim, classes


def fixed_cost(args: argparse.Namespace, frames: tuple[int, ...] = (50, 500)) -> None:
    """Thread CPU ms per step of the default fit at a few short lengths beside the fold's,
    and the line through them: its intercept is what a step costs whatever the video's
    length (Python, dispatch and autograd around ~40 layers), its slope what a frame adds."""
    lengths, costs = [], []
    for n in (*frames, args.frames):
        trainer = Trainer(Fold(args.videos, n, args.dim, args.classes), False)
        for i in range(args.videos):
            trainer.step(i, timed=False)
        for i in range(args.steps):
            trainer.step(i, timed=True)
        steps = [len(trainer.videos[i % len(trainer.videos)][1]) for i in range(args.steps)]
        lengths.append(sum(steps) / len(steps))
        costs.append(1e3 * sum(trainer.phases.values()) / args.steps)
    slope = (costs[-1] - costs[0]) / (lengths[-1] - lengths[0])
    print("\n| frames per step (default kernels) | thread CPU ms per step |\n|---:|---:|")
    for n, ms in zip(lengths, costs, strict=True):
        print(f"| {n:.0f} | {ms:.1f} |")
    print(f"\nFixed cost per step (intercept): {costs[0] - slope * lengths[0]:.1f} ms; "
          f"per frame: {1e3 * slope:.1f} µs.")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--videos", type=int, default=6)
    parser.add_argument("--frames", type=int, default=1970)
    parser.add_argument("--dim", type=int, default=768)
    parser.add_argument("--classes", type=int, default=10)
    parser.add_argument("--steps", type=int, default=6, help="timed steps per variant")
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    fold = Fold(args.videos, args.frames, args.dim, args.classes)
    cpu = torch.device("cpu")
    route, eager = gemm_route("fused", cpu, 64), eager_route(cpu)
    others = [f"fused-{eager}"] if route == "native" else []
    others.append("fused-mkl" if eager == "onednn" else "fused-onednn")
    trainers = {f"fused (default: {route} here)": Trainer(fold, True),
                **{k: Trainer(fold, True, kernels=k) for k in others},
                "reference (nn.Conv1d)": Trainer(fold, True, kernels="reference")}
    load = [os.getloadavg()[0]]
    for i in range(len(fold.feats)):  # every length once: oneDNN primitives built untimed
        for t in trainers.values():
            t.step(i, timed=False)
    for t in trainers.values():
        if t.clock:
            t.clock.enabled = True
    for i in range(args.steps):
        for t in trainers.values():
            t.step(i, timed=True)
    load.append(os.getloadavg()[0])
    frames = sum(len(fold.labels[i % len(fold.labels)]) for i in range(args.steps))
    lengths = [len(fold.labels[i % len(fold.labels)]) for i in range(args.steps)]
    flops = training_flops(lengths, args.dim, args.classes)
    rate = sgemm_rate()
    # one layer-shaped product, (2000, 64) @ (64, 64)ᵀ, on the eager route's library
    shaped = gemm_rates(200, shape=(2000, 64))[eager]
    print(f"CPU: {cpu_model()}, torch {torch.__version__}, {args.threads} thread(s), "
          f"dispatch {torch.backends.cpu.get_cpu_capability()}; load average "
          f"{min(load):.1f}-{max(load):.1f}; {args.steps} steps of {frames / args.steps:.0f} "
          f"frames on average; sgemm {rate / 1e9:.0f} GFLOP per CPU-second; GEMM floor "
          f"{1e3 * flops / rate / args.steps:.0f} CPU-ms/step; at a layer's shape "
          f"((2000, 64) @ (64, 64)ᵀ, {eager}) {shaped / 1e9:.0f} GFLOP per CPU-second, "
          f"{1e3 * flops / shaped / args.steps:.0f} CPU-ms/step\n")
    names = list(trainers)
    print("| per step (thread CPU ms) | " + " | ".join(names) + " |")
    print("|---|" + "---:|" * len(names))
    keys = list(trainers[names[0]].phases)
    for key in keys:
        print(f"| {key} | " + " | ".join(
            f"{1e3 * trainers[n].phases[key] / args.steps:.0f}" for n in names) + " |")
    print("| **step** | " + " | ".join(
        f"**{1e3 * sum(trainers[n].phases.values()) / args.steps:.0f}**" for n in names)
        + " |")
    print("\n| per layer kind, all layers of a step (thread CPU ms) | "
          + " | ".join(names) + " |")
    print("|---|" + "---:|" * len(names))
    for key in trainers[names[0]].clock.seconds:
        print(f"| {key} | " + " | ".join(
            f"{1e3 * trainers[n].clock.seconds[key] / args.steps:.0f}" for n in names) + " |")
    for name, t in trainers.items():
        if t.clock:
            t.clock.enabled = False
        with torch.profiler.profile(activities=[torch.profiler.ProfilerActivity.CPU]) as prof:
            for i in range(args.steps):
                t.step(i, timed=False)
        events = [e for e in prof.key_averages() if not e.key.startswith("## ")]
        total = sum(e.self_cpu_time_total for e in events)
        print(f"\n| op, {name} | share of self time | calls/step |")
        print("|---|---:|---:|")
        for e in sorted(events, key=lambda e: -e.self_cpu_time_total)[:14]:
            print(f"| `{e.key}` | {100 * e.self_cpu_time_total / total:.1f}% | "
                  f"{e.count / args.steps:.0f} |")
    fixed_cost(args)


if __name__ == "__main__":
    main()
