"""``gesturebench calibrate``: measure this machine's throughputs for ``run --estimate``.

In a few minutes (less on a GPU) it times, on the chosen device: decoding (a synthetic 640x480
video, per decode worker), each encoder's model (full size, random weights: frames or clips
per second), a training step of its model (forward and backward: window frames per second),
and each head's fit and prediction (frame-epochs and frames per second). A suite limits it to
the encoders and heads the suite names, as it writes them. Everything goes to one JSON file
(:func:`gesturebench.estimate.calibration_path`), which ``run SUITE --dry-run --estimate``
reads.
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import tempfile
import time
from pathlib import Path
from typing import Any

import yaml

from gesturebench import __version__
from gesturebench.errors import GestureBenchError

#: frames of a tuning window (the clip sampler's default)
WINDOW = 16


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("calibrate", help="measure this machine's throughputs (for "
                                         "run --dry-run --estimate)")
    p.add_argument("suite", nargs="?", help="only the encoders and heads this suite names "
                                            "(default: every installed one)")
    p.add_argument("--device", default="auto", help="auto, cpu or cuda[:N]")
    p.add_argument("--seconds", type=float, default=1.0,
                   help="timed seconds per measurement (default 1)")
    p.add_argument("--encoder-option", action="append", default=[], metavar="K=V",
                   help="an option for every encoder (YAML value), e.g. preset=tiny: the "
                        "figures are then those of that variant, and serve suite entries "
                        "written with it")
    p.add_argument("--out", type=Path, default=None,
                   help="calibration file (default $GESTUREBENCH_CALIBRATION or "
                        "~/.cache/gesturebench/calibration.json)")
    p.set_defaults(func=run)


def _timed(step: Any, seconds: float, minimum: int = 1, warm_up: bool = True) -> float:
    """Seconds per call of ``step`` (after one untimed warm-up call: kernel selection)."""
    if warm_up:
        step()
    n, t0 = 0, time.perf_counter()
    while n < minimum or time.perf_counter() - t0 < seconds:
        step()
        n += 1
    return (time.perf_counter() - t0) / n


def _sync(device: str) -> Any:
    import torch

    return torch.cuda.synchronize if device.startswith("cuda") else (lambda: None)


def measure_decode(seconds: float) -> dict[str, float]:
    """Frames/s of one decoder: grab only, and grab + convert + resize to 224 px."""
    import cv2
    import numpy as np

    from gesturebench.data.video import count_frames, iter_frames

    with tempfile.TemporaryDirectory(prefix="gesturebench-calibrate-") as tmp:
        path = Path(tmp) / "decode.avi"
        writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (640, 480))
        rng = np.random.default_rng(0)
        yy, xx = np.mgrid[0:480, 0:640]
        for i in range(90):
            frame = np.stack([(xx + 3 * i) % 256, (yy + i) % 256,
                              np.full_like(xx, 5 * i % 256)], axis=2).astype(np.uint8)
            writer.write(cv2.add(frame, rng.integers(0, 40, frame.shape, dtype=np.uint8)))
        writer.release()
        grab = _timed(lambda: count_frames(path), seconds / 2, 1)
        full = _timed(lambda: sum(1 for _ in iter_frames(path, size=224)), seconds / 2, 1)
    return {"grab": 90 / grab, "decode": 90 / full}


def measure_encoder(name: str, device: str, precision: str, seconds: float,
                    options: dict[str, Any] | None = None, key: str | None = None,
                    batch_size: int | None = None) -> dict[str, tuple[float, str]]:
    """``encode:<key>`` (inputs/s at the extraction batch size) and ``train:<key>``: a
    training step of its model, in window frames/s (each frame of a 16-frame window through
    a frame encoder, as prompt tuning does; one clip per window through a clip encoder, as
    supervised tuning does)."""
    import torch

    from gesturebench import create_encoder
    from gesturebench.device import autocast, resolve_precision
    from gesturebench.stages.extract import _channels_last

    try:
        # random weights always: speed does not depend on them, and nothing is downloaded
        enc = create_encoder(name, **{**(options or {}), "weights": "random"})
    except GestureBenchError:  # an encoder without weights (or options) to choose
        enc = create_encoder(name)
    spec = enc.spec
    clip = spec.frames_per_clip > 1
    cpu = device == "cpu"  # a CPU must get through every model in a few minutes
    # batches as extraction has them (autocast casts the weights at every call, which small
    # batches would pay far more often), capped on a CPU
    bs = int(batch_size or enc.batch_size or 64)
    bs = max(1, min(bs, (4 if clip else 32) if cpu else 256))
    train_bs = max(1, min(bs, (1 if clip else 8) if cpu else (8 if clip else 192)))
    side = spec.input_size
    module = enc.module.to(device).eval()
    fmt = _channels_last(module) if spec.channels_last else None
    if fmt is not None:
        module.to(memory_format=fmt)

    def batch(n: int) -> torch.Tensor:
        shape = (n, 3, spec.frames_per_clip, side, side) if clip else (n, 3, side, side)
        x = torch.randn(*shape, device=device)
        if fmt is not None:
            x = x.contiguous(memory_format=torch.channels_last_3d if clip
                             else torch.channels_last)
        return x

    sync = _sync(device)
    x = batch(bs)

    def infer() -> None:
        with torch.inference_mode(), autocast(device, precision):
            enc.encode(x)
        sync()

    key = key or name
    out = {f"encode:{key}": (bs / _timed(infer, seconds),
                             f"measured, batch {bs}, {precision}")}
    # tuning trains the model: every weight takes a gradient (frozen ones too, for the figure)
    frozen = [p for p in module.parameters() if not p.requires_grad]
    for p in frozen:
        p.requires_grad_(True)
    module.train()
    xt = batch(train_bs)
    # training a clip encoder runs 3D convolutions backward: bf16 only where that is correct
    work = "training-3d" if clip else "training"
    train_precision = resolve_precision(device, "fp32" if precision == "fp32" else "auto", work)

    def train() -> None:
        module.zero_grad(set_to_none=True)
        with torch.enable_grad(), autocast(device, train_precision, work):
            y = enc.encode(xt)
            if not y.requires_grad:  # an encode() that detaches: its model directly
                y = module(xt)
        y = y[0] if isinstance(y, (tuple, list)) else y
        y.float().pow(2).mean().backward()
        sync()

    try:
        per_step = _timed(train, seconds)
        frames = train_bs * (WINDOW if clip else 1)
        how = ("one clip per 16-frame window" if clip else
               "each window frame; a text tower or fusion module is not counted")
        out[f"train:{key}"] = (frames / per_step, f"measured forward+backward of the model, "
                                                   f"batch {train_bs}, {how}, "
                                                   f"{train_precision}")
    except (RuntimeError, TypeError, AttributeError) as exc:  # no training figure, then
        out[f"skip:train:{key}"] = (0.0, str(exc).splitlines()[0] if str(exc) else "failed")
    finally:
        for p in frozen:
            p.requires_grad_(False)
        module.eval()
    return out


def measure_head(name: str, device: str, seconds: float, options: dict[str, Any] | None = None,
                 key: str | None = None) -> dict[str, tuple[float, str]]:
    """``fit:<key>`` (frame-epochs/s) and ``predict:<key>`` (frames/s)."""
    import numpy as np

    from gesturebench import create_head

    rng = np.random.default_rng(0)
    feats = [rng.normal(size=(n, 768)).astype(np.float32) for n in (400, 600)]
    labels = [np.repeat(np.arange(10), -(-len(f) // 10))[:len(f)].astype(np.int64)
              for f in feats]
    frames = sum(len(f) for f in feats)
    options = {k: v for k, v in (options or {}).items() if k != "epochs"}
    try:
        head = create_head(name, in_dim=768, num_classes=10, **options, epochs=1)
    except GestureBenchError:  # a head without epochs (or that needs more): its defaults
        head = create_head(name, in_dim=768, num_classes=10, **options)
    key = key or name
    fit = _timed(lambda: head.fit(feats, labels, seed=0, device=device, progress=None),
                 seconds / 2, warm_up=False)  # a fit is long: its first epoch is the figure
    predict = _timed(lambda: head.predict(feats, device=device), seconds / 2)
    return {f"fit:{key}": (frames / fit, "measured, 1 epoch on 2 videos x ~500 frames x "
                                         "768-D"),
            f"predict:{key}": (frames / predict, "measured on the same videos")}


def _wanted(suite: str | None) -> tuple[list[tuple[str, dict[str, Any]]],
                                        list[tuple[str, dict[str, Any]]], int | None]:
    """``(name, options)`` of the encoders and heads to measure, as the suite writes them (or
    every installed one with its defaults), and the suite's extraction batch size."""
    from gesturebench.plugins import registry

    if suite is None:
        return ([(n, {}) for n in registry("encoders").names()],
                [(n, {}) for n in registry("heads").names()], None)
    from gesturebench.estimate import variant
    from gesturebench.suite import combine_parts, encoder_entries, load_suite

    s = load_suite(suite, strict_env=False)
    encoders: dict[str, tuple[str, dict[str, Any]]] = {}
    heads: dict[str, tuple[str, dict[str, Any]]] = {}
    for entry in [s.config.head] + [e.head for _, e in s.experiments() if e.head]:
        heads.setdefault(variant(entry.name, entry.options), (entry.name, entry.options))
    for _, exp in s.experiments():
        for entry in encoder_entries(exp):
            for part in combine_parts(entry) or [entry]:
                if part.name:
                    encoders.setdefault(variant(part.name, part.options),
                                        (part.name, part.options))
    return list(encoders.values()), list(heads.values()), s.config.extract.batch_size


def run(args: argparse.Namespace) -> int:
    import torch
    from rich.markup import escape
    from rich.table import Table

    from gesturebench.cache import atomic_write_json
    from gesturebench.console import make_console
    from gesturebench.device import numerics_record, resolve_device, resolve_precision
    from gesturebench.estimate import SCHEMA, calibration_path, variant
    from gesturebench.stages.extract import default_workers

    if args.seconds <= 0:
        raise GestureBenchError(f"--seconds must be positive, got {args.seconds}")
    options = {}
    for item in args.encoder_option:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise GestureBenchError(f"--encoder-option: expected K=V, got {item!r}")
        options[key.strip()] = yaml.safe_load(value)
    device = resolve_device(args.device)
    precision = resolve_precision(device, "auto")
    console = make_console(stderr=True)
    encoders, heads, batch_size = _wanted(args.suite)
    rates: dict[str, dict[str, Any]] = {}
    skipped: list[str] = []
    t0 = time.perf_counter()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None

    def keep(found: dict[str, tuple[float, str]], unit: dict[str, str]) -> None:
        for key, (value, source) in found.items():
            if key.startswith("skip:"):
                skipped.append(f"{key[5:]}: {source}")
                continue
            rates[key] = {"value": round(value, 3), "unit": unit[key.split(":")[0]],
                          "source": source}

    units = {"grab": "frames/s per decode worker (grab only)",
             "decode": "frames/s per decode worker (640x480 -> 224)",
             "encode": f"inputs/s ({precision})", "train": "window frames/s per device",
             "fit": "frame-epochs/s", "predict": "frames/s"}
    with console.status("decoding") as status:
        keep({k: (v, "measured: synthetic 640x480 MJPG") for k, v in
              measure_decode(args.seconds).items()}, units)
        for name, written in encoders:
            status.update(f"encoder {name}")
            try:
                chosen = {**written, **options}
                keep(measure_encoder(name, device, precision, args.seconds, chosen,
                                     variant(name, chosen), batch_size), units)
            except Exception as exc:  # noqa: BLE001 - one encoder must not stop the rest
                skipped.append(f"encoder {name}: {str(exc).splitlines()[0] if str(exc) else exc}")
            finally:
                if device.startswith("cuda"):
                    torch.cuda.empty_cache()
        for name, written in heads:
            status.update(f"head {name}")
            try:
                keep(measure_head(name, device, args.seconds, written, variant(name, written)),
                     units)
            except Exception as exc:  # noqa: BLE001
                skipped.append(f"head {name}: {str(exc).splitlines()[0] if str(exc) else exc}")
    machine = (torch.cuda.get_device_name(0) if device.startswith("cuda") else
               f"{platform.processor() or platform.machine()} CPU")
    doc = {"schema": SCHEMA, "name": "this machine", "device": device, "machine": machine,
           "precision": precision, "numerics": numerics_record(device),
           "workers": default_workers(device),
           "date": datetime.datetime.now().isoformat(timespec="seconds"),
           "gesturebench": __version__, "torch": torch.__version__,
           "torch_threads": torch.get_num_threads(), "seconds": time.perf_counter() - t0,
           "encoder_options": options,
           "load_average": [load, os.getloadavg()[0] if load is not None else None],
           "notes": [f"measured by gesturebench calibrate on {machine} ({device})"
                     + (f" with encoder options {options}" if options else "")
                     + (f", load average {load:.1f} at the start (other work on the machine "
                        "slows every figure)" if load is not None else "")]
                    + [f"skipped {s}" for s in skipped],
           "rates": rates}
    out = args.out or calibration_path()
    atomic_write_json(out, doc)
    table = Table(title=f"calibration of {machine} ({device}, {precision}; auto: "
                        + ", ".join(f"{w} {v['auto']}" for w, v in
                                    doc["numerics"]["bf16"].items()) + ")")
    for col in ("rate", "value", "unit"):
        table.add_column(col, justify="right" if col == "value" else "left")
    for key, entry in rates.items():
        table.add_row(key, f"{entry['value']:,.1f}", entry["unit"])
    make_console().print(table)
    for line in skipped:
        console.print(f"[yellow]skipped[/yellow] {escape(line)}", highlight=False)
    console.print(f"wrote {out} ({doc['seconds']:.0f} s)", highlight=False)
    return 0
