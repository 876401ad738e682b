"""How long a plan takes before it runs: the work of each stage, counted in frames from the
plan's datasets (their catalogues on a machine without the data), divided by throughputs from
a calibration file.

The work of a stage, and the throughput that divides it:

- **extract**: every frame of its videos is decoded (grabbed), the frames it encodes are also
  converted and resized, spread over the decode workers; and each feature is one model input
  (a frame, or a clip for a clip encoder). Decoding and the model overlap, so the stage takes
  the longer of the two, plus the encoder's fixed cost per stage (``fixed_s``: building it
  and the kit's sample check, as ``calibrate`` times them) and, with several decoders, the
  start of their processes (``start_s`` of ``decode``). On a CPU the decoders and the model
  share the calibration's ``cores``, so the stage takes at least their CPU seconds spread
  over the cores (the model's counted at its ``threads``). Rates ``grab`` and ``decode``
  (frames/s per worker; with ``per_pixel_s`` and the ``pixels`` they were measured at, scaled
  to the frame size of the dataset's videos where they are on disk) and ``encode:<encoder>``
  (inputs/s of the stage's batch path, normalising included, at the threads the stage gives
  the model).
- **tune**: the clip windows of its tuning videos, in window frames (each video gives
  ``16 x ceil(frames / (16 stride))`` per stride per epoch, the sampling of
  :mod:`gesturebench.data.clips`),
  times the epochs. Rate ``tune:<mode>:<encoder>`` (window frames/s per GPU), else
  ``tune:<mode>``: a fixed cost per stage (``fixed_s``), a cost per epoch (``per_epoch_s``:
  its checkpoint) and a cost per window frame (``per_frame_s``, else one over ``value``).
  ``gesturebench calibrate`` measures the three from the stage's own work (building the
  encoder, its own tuning: every part its step trains, saving it) at two lengths and two
  epoch counts; a ``torchrun: N`` stage has N GPUs. Reading the clips is counted apart, at
  the ``grab`` and ``decode`` rates (each clip seeks to its first frame, or is read from its
  video's first frame where it starts near it: ``grabs``; and one pass over every tuning
  video records its frames' hashes, ``hashed``, at the decode rate: kept in the cache, so an
  upper bound where stages share videos), overlapped with the steps over the decode
  workers on a GPU. On a CPU it is
  added to the steps, unless the encoder reads the next batch in threads during a step (its
  option ``workers``, as Bridge-Prompt's): then the steps (at the calibration's torch
  ``threads``) and the reading share the ``cores``;
  an entry with ``"reading": "not counted"`` (a rate from whole tunings) leaves it out.
- **fit**: a fixed cost, plus per epoch a cost per optimiser step (one per ``batch_size``
  training videos, ``per_step_s``) and per training frame (``per_frame_s``, else one over
  ``value`` in frame-epochs/s). ``calibrate`` measures the three from fits of two lengths
  and two epoch counts.
- **score**: a fixed cost (``fixed_s``: building and loading the head) plus a cost per test
  frame (``per_frame_s``, else one over ``value``: prediction and the metrics), from
  ``calibrate``'s scoring at two lengths. Rate ``predict:<head>``.

A fixed cost is what a stage pays whatever its size: on a small suite it is much of a stage,
on the paper's a rounding error. An assumed figure in a GPU class file marks each of its
terms: ``fixed_basis`` and ``fixed_source`` say where its ``fixed_s`` comes from (likewise
``start_`` for ``start_s``); a measured one has them all from the measurement its source
describes.

A calibration file is JSON: ``{"schema": 1, "device": ..., "workers": N, "cores": N,
"rates": {KEY:
{"value": ..., "unit": ..., "basis": "measured" | "assumed", "source": ...}}}``, where the
source says where a measured figure was measured and what an assumed one is assumed from. ``gesturebench calibrate`` writes one for
this machine (``$GESTUREBENCH_CALIBRATION``, default
``~/.cache/gesturebench/calibration.json``); named GPU classes ship in
``gesturebench/calibration/<name>.json``, each figure with its source.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gesturebench.errors import GestureBenchError

SCHEMA = 1
CALIBRATION_ENV = "GESTUREBENCH_CALIBRATION"
GPU_CLASSES_DIR = Path(__file__).parents[1] / "calibration"
__all__ = ["CALIBRATION_ENV", "Calibration", "Estimate", "calibration_path", "estimate_plan",
           "estimates_for", "gpu_class", "gpu_classes", "load_calibration", "print_estimate",
           "stage_work"]


def calibration_path() -> Path:
    """Where ``gesturebench calibrate`` writes this machine's file (and ``--estimate`` reads
    it)."""
    env = os.environ.get(CALIBRATION_ENV)
    return Path(env).expanduser() if env else Path.home() / ".cache" / "gesturebench" / \
        "calibration.json"


@dataclass
class Calibration:
    """Throughputs of one machine (or GPU class)."""

    name: str
    device: str
    workers: int
    rates: dict[str, dict[str, Any]]
    path: Path | None = None
    notes: list[str] = field(default_factory=list)
    cores: int | None = None  #: CPU cores a CPU calibration's processes shared
    threads: int | None = None  #: torch threads its steps ran on

    def rate(self, *keys: str) -> tuple[float, str] | None:
        """``(value, key)`` of the first of ``keys`` this calibration has."""
        found = self.entry(*keys)
        return None if found is None else (float(found[0]["value"]), found[1])

    def entry(self, *keys: str) -> tuple[dict[str, Any], str] | None:
        """``(entry, key)`` of the first of ``keys`` this calibration has."""
        for key in keys:
            entry = self.rates.get(key)
            if entry and float(entry.get("value") or 0) > 0:
                return entry, key
        return None


def load_calibration(path: Path | str, name: str | None = None) -> Calibration:
    """Read a calibration file; a malformed one is a one-line error naming the file (and
    line)."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except FileNotFoundError:
        raise GestureBenchError(f"{path}: no calibration file (gesturebench calibrate writes "
                                "one)") from None
    except json.JSONDecodeError as exc:
        raise GestureBenchError(f"{path}:{exc.lineno}: not JSON: {exc.msg}") from None
    if not isinstance(doc, dict) or doc.get("schema") != SCHEMA or \
            not isinstance(doc.get("rates"), dict):
        raise GestureBenchError(f"{path}: not a calibration file of schema {SCHEMA} "
                                "(needs \"schema\" and \"rates\")")
    for key, entry in doc["rates"].items():
        if not isinstance(entry, dict) or not isinstance(entry.get("value"), (int, float)):
            raise GestureBenchError(f"{path}: rates.{key}: needs a numeric \"value\"")
    cores = doc.get("cores")
    if cores is not None and _whole(cores) is None:
        raise GestureBenchError(f"{path}: \"cores\" must be a positive whole number, "
                                f"got {cores!r}")
    return Calibration(name=name or str(doc.get("name") or path.stem),
                       device=str(doc.get("device", "?")), workers=int(doc.get("workers", 1)),
                       rates=doc["rates"], path=path, notes=list(doc.get("notes", [])),
                       cores=cores, threads=_whole(doc.get("torch_threads")))


def _whole(value: Any) -> int | None:
    """A positive whole number, else ``None`` (an optional, informative field)."""
    return value if isinstance(value, int) and not isinstance(value, bool) and value > 0 \
        else None


def gpu_classes() -> dict[str, Path]:
    """The named GPU classes shipped with gesturebench."""
    return {p.stem: p for p in sorted(GPU_CLASSES_DIR.glob("*.json"))}


def gpu_class(name: str) -> Calibration:
    known = gpu_classes()
    key = name.strip().lower()
    if key not in known:
        from gesturebench.plugins import did_you_mean

        raise GestureBenchError(f"unknown GPU class {name!r}{did_you_mean(key, list(known))}; "
                                f"known: {', '.join(known) or 'none'}")
    return load_calibration(known[key], key)


# --------------------------------------------------------------------------------------------
# Work per stage
# --------------------------------------------------------------------------------------------


class _Frames:
    """Frames per video of the plan's datasets (opened once each, catalogues allowed)."""

    def __init__(self, allow_catalogue: bool) -> None:
        self.allow_catalogue = allow_catalogue
        self.datasets: dict[str, Any] = {}
        self.counts: dict[str, dict[str, int]] = {}
        self.sizes: dict[str, int | None] = {}

    def dataset(self, ref: Any) -> Any:
        from gesturebench.stages.plan import open_dataset

        if ref.key not in self.datasets:
            self.datasets[ref.key] = open_dataset(ref, allow_catalogue=self.allow_catalogue)[0]
        return self.datasets[ref.key]

    def __call__(self, ref: Any, video_ids: Any) -> list[int]:
        ds = self.dataset(ref)
        key = ref.key
        if key not in self.counts:
            listed = ds.pool_videos()
            self.counts[key] = {v.id: int(v.n_frames) for v in listed}
        known = self.counts[key]
        return [known[v] if v in known else int(ds.video(v).n_frames) for v in video_ids]

    def pixels(self, ref: Any, video_id: str) -> int | None:
        """Pixels per frame of the dataset's videos, read from one video's header (``None``
        for a catalogue, which has no video to read: decoding is then counted at the size
        it was calibrated at)."""
        from gesturebench.data.video import probe

        key = ref.key
        if key not in self.sizes:
            try:
                info = probe(self.dataset(ref).video(video_id).path)
                self.sizes[key] = info.width * info.height or None
            except Exception:  # noqa: BLE001 - a catalogue, or a video that will not open
                self.sizes[key] = None
        return self.sizes[key]


#: options that never change a model's speed per frame (``epochs`` multiplies the work instead)
NOT_SPEED = frozenset({"weights", "cache_dir", "epochs", "seed"})


def variant(name: str, options: dict[str, Any]) -> str:
    """``name``, or ``name[digest]`` of the options (as a suite writes them) that may change
    its speed: what ``calibrate SUITE`` measured, looked up before the plain name."""
    from gesturebench.cache import content_key

    rest = {k: v for k, v in sorted(options.items()) if k not in NOT_SPEED}
    return f"{name}[{content_key(rest)[:10]}]" if rest else name


def entry_options(kind: str, entry: dict[str, Any]) -> dict[str, Any]:
    """The plugin options of a suite entry (``encoders`` or ``heads``), as written."""
    from gesturebench.suite.model import EncoderConfig, HeadConfig

    model = EncoderConfig if kind == "encoders" else HeadConfig
    try:
        return model.model_validate(entry).options
    except Exception:  # noqa: BLE001 - not a suite entry: take it as written
        return {k: v for k, v in entry.items() if k != "name"}


def _options(kind: str, entry: Any) -> dict[str, Any]:
    """A suite entry's plugin options (an :class:`~gesturebench.stages.specs.EncoderRef` or
    ``HeadRef``) with the declared defaults filled in."""
    from gesturebench.options import resolved_options
    from gesturebench.plugins import registry

    options = entry.options
    try:
        return resolved_options(registry(kind).get(entry.name).options_model(), options)
    except Exception:  # noqa: BLE001 - an undeclared or odd plugin: the options as written
        return options


def stage_work(plan: Any) -> dict[str, dict[str, Any]]:
    """Per stage id: its kind, the names that pick its rates, and its work (see the module
    docstring). Frames of a video are its real count, or its catalogue's mean length."""
    from gesturebench.data.clips import DEFAULT_STRIDES

    frames = _Frames(allow_catalogue=not plan.data_available)
    out: dict[str, dict[str, Any]] = {}
    for s in plan.stages.values():
        w: dict[str, Any] = {"kind": s.kind, "gpu": bool(s.gpu), "gpus": 1}
        try:
            w.update(_work(s, frames, DEFAULT_STRIDES))
        except (KeyError, TypeError, ValueError, AttributeError):  # a stage of a new shape
            w["uncounted"] = True
        out[s.id] = w
    return out


def _windows(n: int, stride: int) -> int:
    """Clip windows of one video at ``stride``: :func:`gesturebench.data.clips.sample_clips`
    starts one every ``16 x stride`` frames, the last one padded."""
    from gesturebench.data.clips import WINDOW_FRAMES

    return math.ceil(n / (WINDOW_FRAMES * stride)) if n > 0 else 0


def _clip_grabs(n: int, stride: int) -> int:
    """Frames grabbed in one epoch to read a video's clips at ``stride``
    (:class:`gesturebench.data.seek.ClipReader`): window ``k`` spans frames ``16 k stride``
    to ``min(16 k stride + 15 stride, n - 1)``, grabbed after a seek to its first frame, or
    from the video's first frame where it starts within ``NEAR_START`` frames of it."""
    from gesturebench.data.clips import WINDOW_FRAMES
    from gesturebench.data.seek import NEAR_START

    span = WINDOW_FRAMES * stride
    total = 0
    for k in range(_windows(n, stride)):
        start, last = k * span, min(k * span + (WINDOW_FRAMES - 1) * stride, n - 1)
        total += last + 1 - (start if start >= NEAR_START else 0)
    return total


def _work(s: Any, frames: _Frames, default_strides: tuple[int, ...]) -> dict[str, Any]:
    """The work of one stage (see the module docstring)."""
    from gesturebench.data.clips import WINDOW_FRAMES
    from gesturebench.stages.specs import (
        CombineSpec,
        ExtractSpec,
        FitSpec,
        ScoreSpec,
        TuneSpec,
    )

    p = s.spec
    if isinstance(p, (ExtractSpec, CombineSpec)):
        stride = p.extract.stride
        per_input = int(_options("encoders", p.encoder).get("frames_per_clip") or 1)
        counts = frames(p.dataset, p.videos)
        outputs = sum(math.ceil(n / stride) for n in counts)
        return {"encoder": p.encoder.name, "dataset": p.dataset.name,
                "frames": sum(counts), "inputs": outputs,
                "variant": variant(p.encoder.name, p.encoder.options),
                "converted": min(sum(counts), outputs * per_input),
                "pixels": frames.pixels(p.dataset, p.videos[0]) if p.videos else None,
                "workers": p.extract.workers}
    if isinstance(p, TuneSpec):
        options = _options("encoders", p.encoder)
        strides = (options.get("strides") or frames.dataset(p.dataset).default_strides
                   or default_strides)
        counts = frames(p.dataset, p.plan.video_ids)
        epochs = float(options.get("epochs") or 1)
        return {"encoder": p.encoder.name, "mode": p.mode or "none",
                "dataset": p.dataset.name,
                "variant": variant(p.encoder.name, p.encoder.options),
                "frames": sum(counts), "epochs": epochs,
                "window_frames": WINDOW_FRAMES * epochs * sum(
                    _windows(n, int(d)) for n in counts for d in strides),
                "grabs": epochs * sum(_clip_grabs(n, int(d)) for n in counts for d in strides),
                "hashed": sum(counts),
                "pixels": frames.pixels(p.dataset, p.plan.video_ids[0])
                if p.plan.video_ids else None,
                "gpus": int(p.encoder.torchrun or 1),
                "readers": int(options.get("workers") or 0)}
    if isinstance(p, FitSpec):
        options = _options("heads", p.head)
        epochs = float(options.get("epochs") or 1)
        train = sum(math.ceil(n / p.stride) for n in frames(p.dataset, p.train))
        batch = int(options.get("batch_size") or 1)
        return {"head": p.head.name, "dataset": p.dataset.name, "frames": train,
                "frame_epochs": train * epochs,
                "epochs": epochs, "steps": epochs * math.ceil(len(p.train) / batch),
                "variant": variant(p.head.name, p.head.options)}
    if isinstance(p, ScoreSpec):
        test = sum(math.ceil(n / p.stride) for n in frames(p.dataset, p.test))
        return {"head": p.head.name, "dataset": p.dataset.name, "frames": test,
                "variant": variant(p.head.name, p.head.options)}
    return {"uncounted": True}


def _per_frame(entry: dict[str, Any]) -> float:
    """Seconds per frame of a rate: its measured slope, else one over its throughput."""
    slope = entry.get("per_frame_s")
    return float(slope) if isinstance(slope, (int, float)) else 1.0 / float(entry["value"])


def _per_decoded_frame(found: tuple[dict[str, Any], str] | None, pixels: int | None) -> float:
    """Seconds per frame of a decode rate at ``pixels`` per frame: its ``per_pixel_s`` slope
    from the size it was measured at (``pixels``), where both are known."""
    if found is None:
        return 0.0
    entry = found[0]
    at = 1.0 / float(entry["value"])
    slope, measured_at = entry.get("per_pixel_s"), entry.get("pixels")
    if pixels and isinstance(slope, (int, float)) and isinstance(measured_at, (int, float)):
        return max(at * 0.05, at + slope * (pixels - measured_at))  # a floor: the line's noise
    return at


def stage_seconds(work: dict[str, Any], cal: Calibration) -> tuple[float | None, str | None]:
    """Seconds of one stage on ``cal``'s machine, or ``(None, the rate it lacks)``."""
    kind = work["kind"]
    if work.get("uncounted"):
        return None, f"frames of a {kind} stage"
    if kind == "extract":
        model = cal.rate(f"encode:{work['variant']}", f"encode:{work['encoder']}")
        if model is None:
            return None, f"encode:{work['encoder']}"
        if cal.rate("decode") is None:
            return None, "decode"
        workers = max(1, int(work.get("workers") or cal.workers or 1))
        grab_each = _per_decoded_frame(cal.entry("grab"), work.get("pixels"))
        decode_each = _per_decoded_frame(cal.entry("decode"), work.get("pixels"))
        grab_s = work["frames"] * grab_each
        convert_s = work["converted"] * max(0.0, decode_each - grab_each)
        entry = cal.entry(model[1])[0]
        fixed = float(entry.get("fixed_s") or 0.0)
        if workers > 1:  # a pool of decoder processes starts first
            fixed += float((cal.entry("decode") or ({}, ""))[0].get("start_s") or 0.0)
        decode_s, model_s = grab_s + convert_s, work["inputs"] / model[0]
        busy = max(decode_s / workers, model_s)
        if cal.device == "cpu" and cal.cores:  # the decoders and the model share the cores
            threads = int(entry.get("threads") or 1)
            busy = max(busy, (decode_s + model_s * threads) / cal.cores)
        return fixed + busy, None
    if kind == "tune":
        mode = work["mode"]
        found = cal.entry(f"tune:{mode}:{work['variant']}", f"tune:{mode}:{work['encoder']}",
                          f"tune:{mode}")
        if found is None:
            return None, f"tune:{mode}:{work['encoder']}"
        entry = found[0]
        fixed = float(entry.get("fixed_s") or 0.0)
        steps = (work["epochs"] * float(entry.get("per_epoch_s") or 0.0)
                 + work["window_frames"] * _per_frame(entry) / work["gpus"])
        if entry.get("reading") == "not counted" or cal.rate("decode") is None:
            return fixed + steps, None
        grab = _per_decoded_frame(cal.entry("grab"), work.get("pixels"))
        decode = _per_decoded_frame(cal.entry("decode"), work.get("pixels"))
        reading = (work["grabs"] * grab + work["window_frames"] * max(0.0, decode - grab)
                   + work.get("hashed", 0) * decode)
        if cal.device == "cpu":  # the readers share the cores with the step
            readers = int(work.get("readers") or 0)
            if not readers or not cal.cores:  # read in the step itself
                return fixed + steps + reading, None
            threads = cal.threads or 1
            return fixed + max(steps, reading / readers,
                               (steps * threads + reading) / cal.cores), None
        return fixed + max(steps, reading / max(1, cal.workers)), None
    if kind == "fit":
        found = cal.entry(f"fit:{work['variant']}", f"fit:{work['head']}")
        if found is None:
            return None, f"fit:{work['head']}"
        entry = found[0]
        return (float(entry.get("fixed_s") or 0.0)
                + work.get("steps", 0) * float(entry.get("per_step_s") or 0.0)
                + work["frame_epochs"] * _per_frame(entry)), None
    if kind != "score":
        return None, f"a {kind} stage"
    found = cal.entry(f"predict:{work['variant']}", f"predict:{work['head']}")
    if found is None:
        return None, f"predict:{work['head']}"
    return float(found[0].get("fixed_s") or 0.0) + work["frames"] * _per_frame(found[0]), None


@dataclass
class Estimate:
    """Hours per stage kind on one calibration, with and without stage sharing."""

    calibration: Calibration
    kinds: dict[str, dict[str, float]]  #: kind -> stages, hours, gpu_hours, unknown
    hours: float
    gpu_hours: float
    unshared_hours: float
    missing: list[str]

    def to_json(self) -> dict[str, Any]:
        return {"calibration": self.calibration.name, "device": self.calibration.device,
                "file": str(self.calibration.path) if self.calibration.path else None,
                "kinds": self.kinds, "hours": self.hours, "gpu_hours": self.gpu_hours,
                "unshared_hours": self.unshared_hours, "missing_rates": self.missing}


def estimate_plan(plan: Any, cal: Calibration,
                  work: dict[str, dict[str, Any]] | None = None) -> Estimate:
    """Hours of every stage kind of ``plan`` on ``cal``; ``unshared_hours`` is what the cells
    would cost if each ran its own stages (no stage shared between cells)."""
    work = work if work is not None else stage_work(plan)
    seconds: dict[str, float] = {}
    missing: dict[str, None] = {}
    kinds: dict[str, dict[str, float]] = {}
    for sid, w in work.items():
        row = kinds.setdefault(w["kind"], {"stages": 0, "hours": 0.0, "gpu_hours": 0.0,
                                           "unknown": 0})
        row["stages"] += 1
        s, lacking = stage_seconds(w, cal)
        if s is None:
            row["unknown"] += 1
            missing[str(lacking)] = None
            continue
        seconds[sid] = s
        row["hours"] += s / 3600
        if w["gpu"]:
            row["gpu_hours"] += s * w["gpus"] / 3600
    unshared = 0.0
    for cell in plan.cells:
        for sid in cell.upstream.ids().values():
            if sid:
                unshared += seconds.get(sid, 0.0)
    return Estimate(cal, kinds, sum(r["hours"] for r in kinds.values()),
                    sum(r["gpu_hours"] for r in kinds.values()), unshared / 3600, list(missing))


def format_hours(hours: float) -> str:
    if hours < 1 / 60:
        return f"{hours * 3600:.0f} s"
    if hours < 1:
        return f"{hours * 60:.1f} min"
    return f"{hours:,.1f} h"


def estimates_for(plan: Any, gpu: str) -> tuple[list[Estimate], list[str]]:
    """Estimates on this machine's calibration file (when there is one) and on the GPU class
    ``gpu``; the notes say what is missing."""
    work = stage_work(plan)
    out, notes = [], []
    path = calibration_path()
    if path.is_file():
        out.append(estimate_plan(plan, load_calibration(path, "this machine"), work))
    else:
        notes.append(f"no calibration of this machine at {path}: `gesturebench calibrate` "
                     "writes it (a few minutes)")
    out.append(estimate_plan(plan, gpu_class(gpu), work))
    return out, notes


def print_estimate(plan: Any, estimates: list[Estimate], console: Any,
                   notes: list[str] | None = None) -> None:
    """The ``--estimate`` tables: hours per stage kind on each calibration."""
    from rich.markup import escape
    from rich.table import Table

    table = Table(title="expected compute time (--estimate)")
    table.add_column("stage")
    table.add_column("count", justify="right")
    for est in estimates:
        table.add_column(f"{est.calibration.name} ({est.calibration.device})", justify="right")
        # the hours of the stages a GPU machine runs on its GPUs (all of them, on a CPU)
        table.add_column("GPU-stage h" if est.calibration.device == "cpu" else "GPU-h",
                         justify="right")
    kinds = [k for k in ("tune", "extract", "fit", "score")
             if any(k in e.kinds for e in estimates)]
    for kind in kinds:
        cells = []
        for est in estimates:
            row = est.kinds.get(kind, {})
            hours = format_hours(row.get("hours", 0.0))
            if row.get("unknown"):
                hours += f" (+{int(row['unknown'])} unknown)"
            cells += [hours, f"{row.get('gpu_hours', 0.0):,.1f}"]
        count = int(next(e.kinds[kind]["stages"] for e in estimates if kind in e.kinds))
        table.add_row(kind, str(count), *cells)
    table.add_row("total", str(len(plan.stages)),
                  *[c for e in estimates for c in (format_hours(e.hours), f"{e.gpu_hours:,.1f}")])
    console.print(table)
    for est in estimates:
        name = est.calibration.name
        saved = est.unshared_hours - est.hours
        if est.unshared_hours > 0:
            console.print(f"{escape(name)}: without stage sharing the cells would take "
                          f"{format_hours(est.unshared_hours)}; sharing saves "
                          f"{format_hours(saved)} ({100 * saved / est.unshared_hours:.0f} %)",
                          highlight=False)
        if est.missing:
            console.print(f"[yellow]{escape(name)}: no rate for {escape(', '.join(est.missing))}"
                          " (those stages are left out)[/yellow]", highlight=False)
        notes_here = [n for n in est.calibration.notes if not n.startswith("skipped ")]
        skipped = len(est.calibration.notes) - len(notes_here)
        for note in notes_here:
            console.print(f"  {escape(name)}: {escape(note)}", highlight=False)
        if skipped:
            console.print(f"  {escape(name)}: {skipped} models could not be measured (see "
                          f"{escape(str(est.calibration.path))})", highlight=False)
    for note in notes or ():
        console.print(f"[yellow]note: {escape(note)}[/yellow]", highlight=False)
