"""``gesturebench calibrate``: measure this machine's throughputs for ``run --estimate``.

It times, on the chosen device, each stage kind's own work (a tuning, fit or scoring point
the median of three: a shared machine's bursts): decoding (synthetic MJPG at two frame sizes, per decode worker, and the
start of a pool of decoder processes), each encoder's inference (as the suite writes it,
random weights, at the threads an extract stage gives it: frames or clips per second) and
its building and sample check (a fixed cost per stage), each tuning encoder's own
``tune()`` with building and saving, on synthetic clips at two lengths and two epoch counts
(a fixed cost, a cost per epoch and per window frame; for Bridge-Prompt that is the image
and text towers and the fusion), each head's fit with building and saving at two lengths
and two epoch counts (a fixed cost, a cost per optimiser step and per frame) and its
scoring at two lengths (a fixed cost and a cost per frame). A suite limits it to the
encoders and heads the suite names. It says each measurement in one line as it goes and rewrites its JSON file
(:func:`gesturebench.stages.estimate.calibration_path`) after each, so an interrupted calibration
keeps what it measured (``"complete": false``). On a CPU the default is the quick set (fewer
clips and frames, shorter timings); ``--full`` is the default on a GPU.
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

from gesturebench import __version__
from gesturebench.commands.pairs import add_pairs_option
from gesturebench.errors import GestureBenchError

#: how many times the short tuning's clips the long one has
MORE_CLIPS = 4


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("calibrate", help="measure this machine's throughputs (for "
                                         "run --dry-run --estimate)")
    p.add_argument("suite", nargs="?", help="only the encoders and heads this suite names "
                                            "(default: every installed one)")
    p.add_argument("--device", default="auto", help="auto, cpu or cuda[:N]")
    p.add_argument("--seconds", type=float, default=None,
                   help="timed seconds per measurement (default 1, quick set 0.3)")
    p.add_argument("--full", action=argparse.BooleanOptionalAction, default=None,
                   help="the full set: longer tuning and fit runs (default on a GPU; on a "
                        "CPU the quick set: about a minute for tiny encoders, but each "
                        "full-size encoder's own tuning takes minutes there)")
    add_pairs_option(p, "--encoder-option",
                     help="an option for every encoder (YAML value), e.g. preset=tiny: the "
                        "figures are then those of that variant, and serve suite entries "
                        "written with it")
    p.add_argument("--class-name", default=None, metavar="NAME",
                   help="write a GPU class file named NAME (for run --estimate NAME once it "
                        "is in gesturebench/calibration/), not this machine's file")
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


#: the frame sizes decoding is timed at: a cost per frame and per pixel (JIGSAWS is 640x480)
DECODE_SIZES = ((640, 480), (160, 120))


def measure_decode(seconds: float, workers: int = 1) -> dict[str, dict[str, Any]]:
    """Frames/s of one decoder at 640x480, grab only and grab + convert + resize to 224 px,
    and the cost per pixel of each (``per_pixel_s``), from the same timing at 160x120: the
    estimate scales a dataset's decoding by its frame size. With several decoders, an
    extraction first starts their processes: ``start_s`` is the time to start ``workers``
    of them at once (each imports the decoder module before its first frame)."""
    import cv2
    import numpy as np

    from gesturebench.data.video import count_frames, iter_frames

    per_frame: dict[str, list[float]] = {"grab": [], "decode": []}
    with tempfile.TemporaryDirectory(prefix="gesturebench-calibrate-") as tmp:
        for width, height in DECODE_SIZES:
            path = Path(tmp) / f"decode-{width}.avi"
            writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30.0,
                                     (width, height))
            rng = np.random.default_rng(0)
            yy, xx = np.mgrid[0:height, 0:width] * (640 // width)
            for i in range(90):
                frame = np.stack([(xx + 3 * i) % 256, (yy + i) % 256,
                                  np.full_like(xx, 5 * i % 256)], axis=2).astype(np.uint8)
                writer.write(cv2.add(frame, rng.integers(0, 40, frame.shape, dtype=np.uint8)))
            writer.release()
            per_frame["grab"].append(_timed(lambda p=path: count_frames(p), seconds / 4) / 90)
            per_frame["decode"].append(_timed(
                lambda p=path: sum(1 for _ in iter_frames(p, size=224)), seconds / 4) / 90)
    (w0, h0), (w1, h1) = DECODE_SIZES
    sizes = ", ".join(f"{w}x{h}" for w, h in DECODE_SIZES)
    out: dict[str, dict[str, Any]] = {
        kind: {"value": 1.0 / t[0], "pixels": w0 * h0,
               "per_pixel_s": _line((t[1], t[0]), (w1 * h1, w0 * h0))[1],
               "source": f"synthetic MJPG at {sizes}: frames/s at {w0}x{h0}, and the slope "
                         "per pixel"} for kind, t in per_frame.items()}
    if workers > 1:
        out["decode"]["start_s"] = _decoder_start(workers)
        out["decode"]["source"] += f"; start: {workers} decoder processes at once"
    return out


def _decoder_start(workers: int) -> float:
    """Seconds that an extraction's pool of ``workers`` decoder processes costs beyond its
    decoding: the pool itself, started and closed with nothing to decode (each process
    imports the decoder module, reads the end of its input and exits)."""
    from gesturebench.data.decoder_pool import ProcessPool

    t0 = time.perf_counter()
    ProcessPool(workers, 1).close()
    return time.perf_counter() - t0


def measure_encoder(name: str, device: str, precision: str, seconds: float,
                    options: dict[str, Any] | None = None, key: str | None = None,
                    batch_size: int | None = None) -> dict[str, dict[str, Any]]:
    """``encode:<key>``: inputs/s of the extract stage's own batch path
    (:meth:`~gesturebench.stages.extract.BatchModel.features`: decoded frames normalised,
    encoded and copied back) at the extraction batch size, on the threads an extract stage
    gives the model (``threads``); and its ``fixed_s``, what an extract stage pays before its
    first frame: building the encoder and the kit's sample check (how tuning costs is
    measured by :func:`measure_tune`, through the encoder's own tuning)."""
    import numpy as np
    import torch

    from gesturebench import create_encoder
    from gesturebench.stages import checks
    from gesturebench.stages.direct import reads_pixels
    from gesturebench.stages.extract import BatchModel, model_threads

    def build() -> Any:
        try:
            # random weights always: speed does not depend on them, and nothing is downloaded
            return create_encoder(name, **{**(options or {}), "weights": "random"})
        except GestureBenchError:  # an encoder without weights (or options) to choose
            return create_encoder(name)

    if not reads_pixels(name):
        raise GestureBenchError(f"{name} reads no pixels (its features come from "
                                "encode_video): no batch path to time")
    build()  # once untimed: imports and file caches are paid once per process, not per stage
    started = time.perf_counter()
    enc = build()
    clip = enc.spec.frames_per_clip > 1
    cpu = device == "cpu"  # a CPU must get through every model in a few minutes
    # batches as extraction has them (autocast casts the weights at every call, which small
    # batches would pay far more often), capped on a CPU
    bs = int(batch_size or enc.batch_size or 64)
    bs = max(1, min(bs, (4 if clip else 32) if cpu else 256))
    model = BatchModel(enc, device, precision, bs)
    checks.encoder_sample(enc, name)
    fixed = time.perf_counter() - started
    model.batch[...] = np.random.default_rng(0).integers(0, 256, model.batch.shape,
                                                         dtype=np.uint8)
    threads = torch.get_num_threads()
    used = model_threads(model.module, device)  # a small model gets one thread beside the decoders
    torch.set_num_threads(used)
    try:
        per_batch = _timed(model.features, seconds)  # features() copies back: synced
    finally:
        torch.set_num_threads(threads)
    key = key or name
    return {f"encode:{key}": {"value": bs / per_batch, "fixed_s": fixed, "threads": used,
                              "source": f"batch {bs}, {precision}, {used} torch threads, "
                                        "normalised from decoded bytes and copied back; "
                                        "fixed: building the encoder and the sample check"}}


def _median(measure: Any, repeats: int = 3) -> float:
    """The median of ``repeats`` timings: one timing on a shared machine can catch another
    job's burst (a tuning slope from single timings came out 7x short), and a stage in a run
    is a typical moment, not the best one."""
    import statistics

    return statistics.median(measure() for _ in range(repeats))


def _line(t: tuple[float, float], lengths: tuple[float, float]) -> tuple[float, float]:
    """``(intercept, slope)`` of the line through two ``(length, seconds)`` measurements;
    neither is negative (timing noise on a loaded machine can tilt a short line)."""
    slope = max(0.0, (t[1] - t[0]) / (lengths[1] - lengths[0]))
    return max(0.0, t[0] - slope * lengths[0]), slope


def measure_head(name: str, device: str, seconds: float, options: dict[str, Any] | None = None,
                 key: str | None = None, *, lengths: tuple[int, int] = (300, 900)
                 ) -> dict[str, dict[str, Any]]:
    """``fit:<key>``: a fit stage's own work (building the head, the fit, saving it) as a
    fixed cost plus, per epoch, a cost per optimiser step and per frame, from fits of two
    videos at two lengths, each at several epochs, and of the shorter at one;
    ``predict:<key>``: a score stage's (building and loading the head, predicting, the
    metrics) as a fixed cost plus a cost per frame, from scoring two videos at two lengths."""
    import numpy as np

    from gesturebench import create_head, metrics

    options = {k: v for k, v in (options or {}).items() if k != "epochs"}
    batch = int(options.get("batch_size") or 1)
    steps = -(-2 // batch)  # two videos per epoch

    def data(n: int) -> tuple[list[Any], list[Any]]:
        rng = np.random.default_rng(n)
        feats = [rng.normal(size=(n, 768)).astype(np.float32) for _ in range(2)]
        labels = [np.repeat(np.arange(10), -(-n // 10))[:n].astype(np.int64) for _ in range(2)]
        return feats, labels

    takes_epochs = True  #: False for a head without ``epochs``: one fit, whatever is asked

    def make(epochs: int | None = None) -> Any:
        nonlocal takes_epochs
        try:
            return create_head(name, in_dim=768, num_classes=10, **options,
                               **({} if epochs is None else {"epochs": epochs}))
        except GestureBenchError:  # a head without epochs: its defaults, one fit
            takes_epochs = takes_epochs and epochs is None
            return create_head(name, in_dim=768, num_classes=10, **options)

    tmp = Path(tempfile.mkdtemp(prefix="gesturebench-calibrate-"))
    saved = tmp / "head.pt"

    def fit(n: int, epochs: int) -> float:
        feats, labels = data(n)
        t0 = time.perf_counter()
        head = make(epochs)
        head.fit(feats, labels, seed=0, device=device, progress=None)
        head.save(saved)
        return time.perf_counter() - t0

    def score(n: int) -> float:
        feats, labels = data(n)
        t0 = time.perf_counter()
        head = make()
        head.load(saved)
        preds = head.predict(feats, device=device)
        for pooling in ("pooled", "per_video"):
            metrics.score(preds, labels, pooling=pooling)
        return time.perf_counter() - t0

    def best(n: int, epochs: int) -> float:
        return _median(lambda: fit(n, epochs))

    many = 10  # epochs of the second short fit: the per-epoch cost stands out of the noise
    try:
        fit(lengths[0], 1)  # kernels, allocator; the saved head that scoring loads
        short1, short_many, long_many = (best(lengths[0], 1), best(lengths[0], many),
                                         best(lengths[1], many))
        score(lengths[0])  # warm-up
        reps = min(20, max(2, int(seconds / max(1e-3, score(lengths[1])))))
        scored = (_median(lambda: score(lengths[0]), reps),
                  _median(lambda: score(lengths[1]), reps))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    epoch_short = max(0.0, (short_many - short1) / (many - 1))
    fixed = max(0.0, short1 - epoch_short)
    # the long fit's epochs, from as many epochs as the short one's (a single epoch left the
    # slope to one noisy timing: trials 2.5 and 4.3 s apart on the same suite)
    epoch_long = max(0.0, long_many - fixed) / (many if takes_epochs else 1)
    per_step, per_frame = _line((epoch_short, epoch_long), (2.0 * lengths[0], 2.0 * lengths[1]))
    per_step = per_step / steps  # the line's intercept is the epoch's steps' fixed cost
    score_fixed, score_frame = _line(scored, (2.0 * lengths[0], 2.0 * lengths[1]))
    key = key or name
    frames = 2 * lengths[0]
    return {f"fit:{key}": {"value": 1.0 / per_frame if per_frame > 0
                           else frames / max(epoch_short, short1, 1e-9),
                           "fixed_s": fixed, "per_step_s": per_step, "per_frame_s": per_frame,
                           "source": f"fits of 2 videos x {lengths[0]} frames x 768-D (1 and "
                                     f"{many} epochs) and x {lengths[1]} ({many} epochs), "
                                     "the median of three each, "
                                     f"batch {batch}: fixed + per step + per frame"},
            f"predict:{key}": {"value": 1.0 / score_frame if score_frame > 0
                               else frames / scored[0],
                               "fixed_s": score_fixed, "per_frame_s": score_frame,
                               "source": f"scoring 2 videos x {lengths[0]} and {lengths[1]} "
                                         "frames (building and loading the head, predicting, "
                                         "the pooled and per-video metrics), the median of "
                                         f"{reps} each: fixed + per frame"}}


def synthetic_tuning(n_clips: int, size: int, seed: int = 0) -> Any:
    """Tuning data of ``n_clips`` 16-frame windows of random pixels over a 10-gesture
    vocabulary: what an encoder's own tuning is timed on (no dataset is read)."""
    import numpy as np

    from gesturebench.data.clips import WINDOW_FRAMES, sample_clips
    from gesturebench.interfaces import UNLABELED, Gesture, TuningData, Vocabulary

    vocab = Vocabulary(tuple(Gesture(f"G{i}", f"performing motion number {i} with the tools",
                                     f"Gesture {i}") for i in range(1, 11)),
                       "the tools approach the tissue", "the tools withdraw")
    rng = np.random.default_rng(seed)
    parts = [np.full(60, UNLABELED)]
    while sum(len(x) for x in parts) < n_clips * WINDOW_FRAMES * 16:
        parts.append(np.full(int(rng.integers(30, 200)), int(rng.integers(0, len(vocab)))))
    labels = np.concatenate(parts).astype(np.int64)
    clips = sample_clips({"video0": labels}, frames=WINDOW_FRAMES, strides=(4, 8, 16))
    clips = [clips[i] for i in np.random.default_rng(seed).permutation(len(clips))[:n_clips]]

    def read_clip(clip: Any, size: int = size) -> Any:
        g = np.random.default_rng(clip.frames[0])
        return g.integers(0, 256, (len(clip.frames), size, size, 3), dtype=np.uint8)

    return TuningData("calibration", "calibration", vocab, vocab, clips, "description",
                      ("video0",), "calibration", read_clip, seed=seed,
                      meta={"frames": WINDOW_FRAMES, "strides": [4, 8, 16]})


def measure_tune(name: str, device: str, options: dict[str, Any] | None = None,
                 key: str | None = None, *, clips: int = 4) -> dict[str, dict[str, Any]]:
    """``tune:<mode>:<key>``: a tune stage's own work (building the encoder, its own tuning:
    every part its step trains, for Bridge-Prompt the image and text towers and the fusion;
    saving it), as the suite writes it, on ``clips`` synthetic windows for one and for two
    epochs and on four times as many for one (a wide base for the slope, which the quick
    set's short timings make noisy): a fixed cost per stage, a cost per epoch
    (its checkpoint) and a cost per window frame (16 per clip per epoch)."""
    from gesturebench import create_encoder
    from gesturebench.data.clips import WINDOW_FRAMES
    from gesturebench.plugins import registry
    from gesturebench.stages.direct import reads_pixels

    options = {**(options or {}), "weights": "random"}
    mode = registry("encoders").get(name).tuning_mode(options)
    if mode == "none":
        return {}
    if not reads_pixels(name):
        raise GestureBenchError(f"{name} reads no pixels: its tuning ({mode}) reads its own "
                                "files, not clips, so synthetic clips cannot time it")

    def tune(epochs: int, n_clips: int = clips) -> float:
        """Seconds of a tune stage's own work: building the encoder, tuning, saving."""
        with tempfile.TemporaryDirectory(prefix="gesturebench-calibrate-") as tmp:
            t0 = time.perf_counter()
            enc = create_encoder(name, **{**options, "epochs": epochs})
            data = synthetic_tuning(n_clips, enc.spec.input_size)
            work = Path(tmp) / "work"
            work.mkdir()
            enc.tune(data, work, device=device, progress=None)
            _sync(device)()
            enc.save_tuned(Path(tmp) / "weights.pt")
            return time.perf_counter() - t0

    tune(1)  # kernels, tokenizer, allocator
    one, two, more = _median(lambda: tune(1)), _median(lambda: tune(2)), \
        _median(lambda: tune(1, MORE_CLIPS * clips))
    frames = clips * WINDOW_FRAMES  # window frames of one epoch
    per_frame = _line((one, more), (frames, MORE_CLIPS * frames))[1]
    per_epoch = max(0.0, two - one - frames * per_frame)
    fixed = max(0.0, one - per_epoch - frames * per_frame)
    key = key or name
    return {f"tune:{mode}:{key}": {
        "value": 1.0 / per_frame if per_frame > 0 else frames / one,
        "fixed_s": fixed, "per_epoch_s": per_epoch, "per_frame_s": per_frame,
        "source": f"the encoder's own tuning ({mode}) on {clips} synthetic 16-frame clips, 1 "
                  f"and 2 epochs, and {MORE_CLIPS * clips} clips 1 epoch, the median of three each, "
                  "with building the encoder and saving it: fixed + per epoch + per window "
                  "frame"}}


def _wanted(suite: str | None) -> tuple[list[tuple[str, dict[str, Any]]],
                                        list[tuple[str, dict[str, Any]]], int | None]:
    """``(name, options)`` of the encoders and heads to measure, as the suite writes them (or
    every installed one with its defaults), and the suite's extraction batch size."""
    from gesturebench.plugins import registry

    if suite is None:
        return ([(n, {}) for n in registry("encoders").names()],
                [(n, {}) for n in registry("heads").names()], None)
    from gesturebench.stages.estimate import variant
    from gesturebench.suite.model import combine_parts, encoder_entries, load_suite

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
    from gesturebench.faults import check_output_file
    from gesturebench.stages.estimate import SCHEMA, calibration_path, variant
    from gesturebench.stages.extract import available_cores, default_workers

    options = dict(args.encoder_option)
    device = resolve_device(args.device)
    full = args.full if args.full is not None else device != "cpu"
    seconds = args.seconds if args.seconds is not None else (1.0 if full else 0.3)
    if seconds <= 0:
        raise GestureBenchError(f"--seconds must be positive, got {seconds}")
    tune_clips = 24 if full else 12
    precision = resolve_precision(device, "auto")
    console = make_console(stderr=True)
    encoders, heads, batch_size = _wanted(args.suite)
    rates: dict[str, dict[str, Any]] = {}
    skipped: list[str] = []
    t0 = time.perf_counter()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    machine = (torch.cuda.get_device_name(0) if device.startswith("cuda") else
               f"{platform.processor() or platform.machine()} CPU")
    out = args.out or calibration_path()
    check_output_file(Path(out), "--out" if args.out else "the calibration file")
    units = {"grab": "frames/s per decode worker (grab only)",
             "decode": "frames/s per decode worker (640x480 -> 224)",
             "encode": f"inputs/s ({precision})", "tune": "window frames/s per device",
             "fit": "frame-epochs/s", "predict": "frames/s"}

    def write(complete: bool) -> dict[str, Any]:
        """The file as measured so far: an interrupted calibration keeps what it measured."""
        doc = {"schema": SCHEMA, "name": args.class_name or "this machine",
               "device": f"{machine} (measured)" if args.class_name else device,
               "machine": machine,
               "precision": precision, "numerics": numerics_record(device),
               "workers": default_workers(device), "cores": available_cores(),
               "date": datetime.datetime.now().isoformat(timespec="seconds"),
               "gesturebench": __version__, "torch": torch.__version__,
               "torch_threads": torch.get_num_threads(), "seconds": time.perf_counter() - t0,
               "set": "full" if full else "quick", "complete": complete,
               "encoder_options": options,
               "load_average": [load, os.getloadavg()[0] if load is not None else None],
               "notes": [f"measured by gesturebench calibrate on {machine} ({device}, "
                         f"{'full' if full else 'quick'} set)"
                         + (f" with encoder options {options}" if options else "")
                         + (f", load average {load:.1f} at the start (other work on the "
                            "machine slows every figure)" if load is not None else "")]
                        + ([] if complete else ["interrupted: not every rate was measured"])
                        + [f"skipped {s}" for s in skipped],
               "rates": rates}
        atomic_write_json(out, doc)
        return doc

    def keep(what: str, found: dict[str, Any], started: float) -> None:
        """Record one measurement, say it in one line, and write the file."""
        for key, entry in found.items():
            entry = {"value": entry[0], "source": entry[1]} if isinstance(entry, tuple) \
                else dict(entry)
            rates[key] = {**{k: float(f"{v:.6g}") if isinstance(v, float) else v
                             for k, v in entry.items()},
                          "unit": units[key.split(":")[0]], "basis": "measured",
                          "source": f"measured on {machine} ({device}): {entry['source']}"}
        shown = "; ".join(f"{k} {rates[k]['value']:,.1f}" + (
            f" (fixed {rates[k]['fixed_s']:.2f} s)" if "fixed_s" in rates[k] else "")
            for k in found) or "nothing to measure"
        console.print(f"calibrate: {escape(what)}: {escape(shown)} "
                      f"({time.perf_counter() - started:.1f} s)", highlight=False,
                      soft_wrap=True)
        write(False)

    def attempt(what: str, measure: Any) -> None:
        started = time.perf_counter()
        try:
            keep(what, measure(), started)
        except Exception as exc:  # noqa: BLE001 - one model must not stop the rest
            line = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            skipped.append(f"{what}: {line}")
            console.print(f"calibrate: {escape(what)}: [yellow]skipped[/yellow] "
                          f"{escape(line)}", highlight=False, soft_wrap=True)
            write(False)
        finally:
            if device.startswith("cuda"):
                torch.cuda.empty_cache()

    console.print(f"calibrate: {len(encoders)} encoders, {len(heads)} heads on {machine} "
                  f"({device}, {'full' if full else 'quick'} set, {seconds:g} s per "
                  f"measurement); writing {out} as it goes", highlight=False, soft_wrap=True)
    attempt("decode", lambda: measure_decode(seconds, default_workers(device)))
    for name, written in encoders:
        chosen = {**written, **options}
        key = variant(name, chosen)
        attempt(f"encoder {name}", lambda n=name, c=chosen, k=key: measure_encoder(
            n, device, precision, seconds, c, k, batch_size))
        attempt(f"tuning {name}", lambda n=name, c=chosen, k=key: measure_tune(
            n, device, c, k, clips=tune_clips))
    for name, written in heads:
        attempt(f"head {name}", lambda n=name, w=written: measure_head(
            n, device, seconds, w, variant(n, w),
            lengths=(300, 900) if full else (150, 450)))
    doc = write(True)
    table = Table(title=f"calibration of {machine} ({device}, {precision}; auto: "
                        + ", ".join(f"{w} {v['auto']}" for w, v in
                                    doc["numerics"]["bf16"].items()) + ")")
    for col in ("rate", "value", "unit"):
        table.add_column(col, justify="right" if col == "value" else "left")
    for key, entry in rates.items():
        table.add_row(key, f"{entry['value']:,.1f}", entry["unit"])
    if console.is_terminal:
        make_console().print(table)
    console.print(f"wrote {out} ({doc['seconds']:.0f} s)", highlight=False)
    return 0
