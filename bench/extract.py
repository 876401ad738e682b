"""Extraction throughput: model-only against end-to-end, per encoder, in one run; peak RSS.

For each encoder (full-size architectures, random weights, bf16 autocast where the hardware
has it, the encoder's default batch size):

- **model-only**: ``encode`` on pre-decoded, pre-normalised tensors of one batch shape, in
  frames (for clip encoders: clips, one per frame feature) per second;
- **end-to-end**: :func:`gesturebench.stages.extract.extract_video` on a synthetic 640x480
  30 fps MJPG video (decode, resize, crop, normalise, batch, model), frames per second.

Model-only and end-to-end runs alternate (``--repeats`` end-to-end runs, each between two
model-only runs); each ratio divides by the mean of its two neighbours and the median ratio is
reported, so load that drifts while the bench runs does not fake a ratio.

Target: end-to-end >= 0.9 x model-only. Then the peak RSS of a fresh process extracting a short
and a long video (tiny presets: the model is not what is measured, the decode pipeline and
ring buffer are; flat memory means both peaks match). Writes ``bench/figures/extract.md``.

    .venv/bin/python bench/extract.py                 # about 5 minutes on 2 cores
    .venv/bin/python bench/extract.py --window 4 --encoders clip-rn50 --out /tmp/x.md
    .venv/bin/python bench/extract.py --device cuda   # on a GPU machine

With ``--workers 1 2`` it measures parallel decoding instead: ``extract_videos`` on several
640x480 videos with each number of decoder processes, alternating, frames/s and the ratio to
the first worker count (median over repeats), plus the peak RSS of the whole process tree for
a short and a long video. On a CPU the default encoder is a tiny preset, so the run is
decode-bound; ``bench/gpu.sh`` runs it with the full-size encoders on CUDA:

    .venv/bin/python bench/extract.py --workers 1 2                 # about 2 minutes
    .venv/bin/python bench/extract.py --workers 1 4 8 --device cuda --preset full
"""

from __future__ import annotations

import argparse
import contextlib
import datetime
import json
import multiprocessing
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from _machine import cpu_model  # noqa: E402  (bench/ is on sys.path)

ENCODERS = ("clip-vit-b16", "clip-rn50", "i3d-r50", "resnet3d")
WIDTH, HEIGHT, FPS = 640, 480, 30.0


def write_video(path: Path, n_frames: int, width: int = WIDTH, height: int = HEIGHT) -> Path:
    """Moving gradients, noise and a disc: decodes like real footage, not like a flat frame."""
    import cv2
    import numpy as np

    rng = np.random.default_rng(0)
    yy, xx = np.mgrid[0:height, 0:width]
    noise = rng.integers(0, 40, (8, height, width, 1), dtype=np.uint8)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), FPS, (width, height))
    for i in range(n_frames):
        base = ((xx + 3 * i) % 256).astype(np.uint8)[..., None]
        frame = np.concatenate([base, ((yy + i) % 256).astype(np.uint8)[..., None],
                                np.full_like(base, (5 * i) % 256)], axis=2)
        frame = cv2.add(frame, np.repeat(noise[i % 8], 3, axis=2))
        cv2.circle(frame, (int(width / 2 + width / 3 * np.sin(i / 15)), height // 2), 40,
                   (255, 255, 255), -1)
        writer.write(frame)
    writer.release()
    return path


def machine() -> str:
    cpu = cpu_model()
    import torch

    from gesturebench.device import cpu_has_bf16

    gpu = torch.cuda.get_device_name(0) if torch.cuda.is_available() else "no GPU"
    return (f"{cpu}, {os.cpu_count()} vCPU, bf16/AMX: {'yes' if cpu_has_bf16() else 'no'}, "
            f"{gpu}; torch {torch.__version__}, {torch.get_num_threads()} threads")


class PeakRSS:
    """Samples this process's RSS every 20 ms in a thread."""

    def __init__(self) -> None:
        import psutil

        self.proc = psutil.Process()
        self.peak = self.proc.memory_info().rss
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self._stop.wait(0.02):
            self.peak = max(self.peak, self.proc.memory_info().rss)

    def __enter__(self) -> PeakRSS:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()
        self.peak = max(self.peak, self.proc.memory_info().rss)


def model_only(encoder, device: str, precision: str, window: float) -> tuple[float, int]:
    """(inputs per second, batches timed) on a fixed pre-normalised batch."""
    import torch

    from gesturebench.device import autocast
    from gesturebench.stages.extract import _channels_last

    spec, bs = encoder.spec, int(encoder.batch_size)
    module = encoder.module.to(device).eval()
    side = spec.input_size
    if spec.frames_per_clip == 1:
        x = torch.randn(bs, 3, side, side, device=device)
        fmt = torch.channels_last
    else:
        x = torch.randn(bs, 3, spec.frames_per_clip, side, side, device=device)
        fmt = torch.channels_last_3d
    if spec.channels_last:
        module.to(memory_format=_channels_last(module))
        x = x.contiguous(memory_format=fmt)
    sync = torch.cuda.synchronize if device.startswith("cuda") else (lambda: None)
    with torch.inference_mode(), autocast(device, precision):
        encoder.encode(x)  # warm-up: kernel selection, oneDNN primitive creation
        sync()
        n, t0 = 0, time.perf_counter()
        while n == 0 or time.perf_counter() - t0 < window:
            encoder.encode(x)
            n += 1
        sync()
        dt = time.perf_counter() - t0
    return n * bs / dt, n


def end_to_end(encoder, video_path: Path, n_frames: int, device: str, precision: str
               ) -> tuple[float, int]:
    """(frames per second, peak RSS) of extract_video on the first ``n_frames`` frames."""
    from gesturebench.interfaces import Video
    from gesturebench.stages.extract import extract_video

    video = Video("bench", "bench", "X", "001", video_path, FPS, n_frames)
    with PeakRSS() as rss:
        t0 = time.perf_counter()
        out = extract_video(encoder, video, device=device, precision=precision)
        dt = time.perf_counter() - t0
    assert out.shape[0] == n_frames
    return n_frames / dt, rss.peak


def child_rss(name: str, path: str, n_frames: int, options: str) -> None:
    """Fresh process: extract and print JSON with seconds and RSS (baseline, peak)."""
    import psutil

    from gesturebench import create_encoder
    from gesturebench.interfaces import Video
    from gesturebench.stages.extract import extract_video

    encoder = create_encoder(name, **json.loads(options))
    video = Video("rss", "rss", "X", "001", Path(path), FPS, n_frames)
    base = psutil.Process().memory_info().rss
    with PeakRSS() as rss:
        t0 = time.perf_counter()
        out = extract_video(encoder, video)
        dt = time.perf_counter() - t0
    # not ru_maxrss: Linux carries it over from the parent across fork + exec
    print(json.dumps({"frames": int(out.shape[0]), "seconds": dt, "base": base,
                      "peak": rss.peak}))


def run_child(name: str, path: Path, n: int, options: dict) -> dict:
    cmd = [sys.executable, __file__, "--child-rss", name, str(path), str(n), json.dumps(options)]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=True)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def tree_rss() -> int:
    """RSS of this process and its children (the decoders), in bytes."""
    import psutil

    me = psutil.Process()
    total = me.memory_info().rss
    for child in me.children(recursive=True):
        with contextlib.suppress(psutil.Error):
            total += child.memory_info().rss
    return total


class PeakTreeRSS(PeakRSS):
    def _run(self) -> None:
        while not self._stop.wait(0.02):
            self.peak = max(self.peak, tree_rss())


def parallel_run(encoder, videos: list, workers: int, device: str, precision: str
                 ) -> tuple[float, dict]:
    """(frames per second, stats) of one ``extract_videos`` call over ``videos``."""
    from gesturebench.stages.extract import ExtractStats, extract_videos

    stats = ExtractStats()
    t0 = time.perf_counter()
    frames = sum(len(f) for _, f in extract_videos(encoder, videos, device=device,
                                                   precision=precision, workers=workers,
                                                   stats=stats))
    return frames / (time.perf_counter() - t0), stats.__dict__


def _decode_alone(args: tuple[str, int]) -> int:
    from gesturebench.data.video import iter_frames

    return sum(1 for _ in iter_frames(args[0], size=args[1]))


#: the bare decoders' gain below which a worker count's ratio is noise: the machine's other
#: load took the cores the extra decoders needed
MIN_BARE_GAIN = 1.5


def measurable(row: dict, workers: int) -> bool:
    """Whether a worker count's ratio says something about the pipeline: its own control (the
    same number of bare decoders) gained at least :data:`MIN_BARE_GAIN`."""
    return row["bare"][workers] >= MIN_BARE_GAIN


def bare_decode_rate(paths: list[Path], workers: int, size: int, pool: object) -> float:
    """Frames/s of ``workers`` bare decoders (processes, no model) on ``paths`` at once: how
    much parallel decoding the machine has to give right now."""
    t0 = time.perf_counter()
    frames = sum(pool.map(_decode_alone, [(str(p), size) for p in paths], chunksize=1))
    return frames / (time.perf_counter() - t0)


def child_tree_rss(name: str, options: str, paths: str, n_frames: int, workers: int) -> None:
    """Fresh process: extract ``paths`` with ``workers`` decoders; print JSON with the peak
    RSS of the process tree (model process + decoders)."""
    from gesturebench import create_encoder
    from gesturebench.interfaces import Video
    from gesturebench.stages.extract import extract_videos

    encoder = create_encoder(name, **json.loads(options))
    videos = [Video(f"v{k}", "rss", "X", "001", Path(p), FPS, n_frames)
              for k, p in enumerate(paths.split(","))]
    base = tree_rss()
    with PeakTreeRSS() as rss:
        t0 = time.perf_counter()
        n = sum(len(f) for _, f in extract_videos(encoder, videos, workers=workers))
        dt = time.perf_counter() - t0
    print(json.dumps({"frames": n, "seconds": dt, "base": base, "peak": rss.peak}))


def main_workers(args: argparse.Namespace) -> int:
    """The ``--workers`` mode (see the module docstring)."""
    import torch

    from gesturebench import create_encoder
    from gesturebench.device import resolve_device, resolve_precision

    device = resolve_device(args.device)
    precision = resolve_precision(device, args.precision)
    preset = args.preset or ("tiny" if device == "cpu" else "full")
    names = [n.strip() for n in (args.encoders if args.encoders_given else
                                 ("clip-vit-b16" if preset == "tiny" else ",".join(ENCODERS))
                                 ).split(",") if n.strip()]
    options = {"weights": "random", **({"preset": "tiny"} if preset == "tiny" else {})}
    started, load = time.perf_counter(), os.getloadavg()
    tmp = Path(tempfile.mkdtemp(prefix="gb-bench-workers-"))
    paths = [write_video(tmp / f"v{k}.avi", args.frames) for k in range(args.videos)]
    from gesturebench.interfaces import Video

    videos = [Video(f"v{k}", "bench", "X", "001", p, FPS, args.frames)
              for k, p in enumerate(paths)]
    rows = []
    for name in names:
        enc = create_encoder(name, **options)
        parallel_run(enc, videos[:1], 1, device, precision)  # warm-up: kernels, decoders
        for w in args.workers[1:]:
            parallel_run(enc, videos[:w], w, device, precision)
        runs: dict[int, list[float]] = {w: [] for w in args.workers}
        ratios: dict[int, list[float]] = {w: [] for w in args.workers}
        bare: dict[int, list[float]] = {w: [] for w in args.workers}
        for _ in range(args.repeats):  # alternate, so that drifting load hits every count
            rates, alone = {}, {}
            for w in args.workers:
                rates[w], stats = parallel_run(enc, videos, w, device, precision)
                runs[w].append(rates[w])
                with multiprocessing.get_context("spawn").Pool(w) as pool:
                    pool.map(_decode_alone, [(str(paths[0]), 8)])  # start-up, not timed
                    alone[w] = bare_decode_rate(paths[:max(w, 1)] * (len(paths) // w or 1),
                                                w, enc.spec.input_size, pool)
            for w in args.workers:
                ratios[w].append(rates[w] / rates[args.workers[0]])
                bare[w].append(alone[w] / alone[args.workers[0]])
        row = {"encoder": name, "preset": preset, "batch": int(enc.batch_size),
               "input": enc.spec.input_size, "fpc": enc.spec.frames_per_clip,
               "rates": {w: statistics.median(r) for w, r in runs.items()},
               "runs": runs, "ratio": {w: statistics.median(r) for w, r in ratios.items()},
               "ratios": ratios, "bare": {w: statistics.median(r) for w, r in bare.items()},
               "threads": stats["model_threads"]}
        rows.append(row)
        print(f"{name} ({preset}): " + "; ".join(
            f"{w} workers {row['rates'][w]:.0f} frames/s ("
            + (f"x{row['ratio'][w]:.2f}" if measurable(row, w) else "no ratio")
            + f"; bare decoders x{row['bare'][w]:.2f})" for w in args.workers), flush=True)
        for w in args.workers[1:]:
            if not measurable(row, w):
                print(f"  {w} workers: the bare decoders gained only x{row['bare'][w]:.2f} "
                      f"(< x{MIN_BARE_GAIN}): the machine had no free core to give, so no "
                      "ratio is reported", flush=True)
        del enc
    rss_rows = []
    if args.rss_frames:
        short, long = (int(v) for v in args.rss_frames.split(","))
        w = max(args.workers)
        rss_paths = [write_video(tmp / f"rss{k}.avi", long, 320, 240) for k in range(w)]
        for n in (short, long):
            cmd = [sys.executable, __file__, "--child-tree-rss", names[0], json.dumps(options),
                   ",".join(map(str, rss_paths)), str(n), str(w)]
            r = json.loads(subprocess.run(cmd, capture_output=True, text=True, check=True)
                           .stdout.strip().splitlines()[-1])
            rss_rows.append({**r, "frames": n, "workers": w})
            print(f"RSS, {w} workers x {n} frames: peak {r['peak'] / 2**20:.0f} MiB "
                  f"(baseline {r['base'] / 2**20:.0f} MiB)", flush=True)
    total = time.perf_counter() - started
    end_load = os.getloadavg()
    lines = [
        "# Parallel decoding (bench/extract.py --workers)",
        "",
        f"- Date: {datetime.date.today().isoformat()}; device `{device}`, precision "
        f"`{precision}`; `bench/extract.py {' '.join(sys.argv[1:])}`.",
        f"- Machine: {machine()}.",
        f"- Load average at start {load[0]:.1f} / end {end_load[0]:.1f} on {os.cpu_count()} "
        f"vCPUs; torch {torch.get_num_threads()} threads in the model process.",
        f"- {args.videos} synthetic 640x480 30 fps MJPG videos of {args.frames} frames, one "
        f"`extract_videos` call per run (each video whole to one decoder process; one "
        f"worker is a thread of the model's process), stride 1, random weights, preset "
        f"`{preset}`. {args.repeats} rounds, worker counts alternating; medians. Total "
        f"{total:.0f} s.",
        "",
        "- *bare decoders*: in each round, the same videos decoded by as many processes with "
        "no model and nothing else (their frames/s ratio): how much parallel decoding the "
        "machine had to give at that moment. On a shared machine it is below the worker "
        "count, and it bounds the pipeline's ratio. Where it is below "
        f"x{MIN_BARE_GAIN}, the machine had no free core to give and no ratio is reported "
        "(it would measure the load, not the pipeline).",
        "",
        "| encoder | input | batch | model threads | " + " | ".join(
            f"{w} workers frames/s" for w in args.workers)
        + " | " + " | ".join(f"ratio {w}/{args.workers[0]} (each round) | bare decoders "
                             f"{w}/{args.workers[0]}" for w in args.workers[1:]) + " |",
        "|---|---|---|---|" + "---|" * (len(args.workers) + 2 * (len(args.workers) - 1)),
    ]
    for r in rows:
        shape = f"{r['fpc']}x{r['input']}²" if r["fpc"] > 1 else f"{r['input']}²"
        lines.append(f"| {r['encoder']} ({r['preset']}) | {shape} | {r['batch']} | "
                     f"{r['threads']} | "
                     + " | ".join(f"{r['rates'][w]:.0f}" for w in args.workers) + " | "
                     + " | ".join((f"**{r['ratio'][w]:.2f}** ("
                                   + ", ".join(f"{x:.2f}" for x in r["ratios"][w]) + ")"
                                   if measurable(r, w) else
                                   f"not reported (bare decoders below x{MIN_BARE_GAIN})")
                                  + f" | {r['bare'][w]:.2f}" for w in args.workers[1:]) + " |")
    if rss_rows:
        lines += ["", "Peak RSS of the process tree (model process + decoders; fresh process, "
                  "320x240 videos, one per worker):", "",
                  "| workers | frames per video | seconds | baseline | peak |",
                  "|---|---|---|---|---|"]
        for r in rss_rows:
            lines.append(f"| {r['workers']} | {r['frames']} | {r['seconds']:.1f} | "
                         f"{r['base'] / 2**20:.0f} MiB | {r['peak'] / 2**20:.0f} MiB |")
    from gesturebench.cache import atomic_write_text

    out = args.out if args.out_given else args.out.with_name(
        f"extract-workers{'-cuda' if device.startswith('cuda') else ''}.md")
    atomic_write_text(out, "\n".join(lines) + "\n")
    print(f"wrote {out} ({total:.0f} s)")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--encoders", default=",".join(ENCODERS))
    ap.add_argument("--window", type=float, default=10.0,
                    help="model seconds per repeat (half model-only, half end-to-end)")
    ap.add_argument("--repeats", type=int, default=3,
                    help="end-to-end runs per encoder; the median ratio is reported")
    ap.add_argument("--min-batches", type=int, default=8,
                    help="end-to-end runs cover at least this many batches, so that filling "
                         "the decode pipeline (one batch decoded before the model starts) "
                         "weighs as little as in a real video of 30+ batches")
    ap.add_argument("--device", default="auto")
    ap.add_argument("--precision", default="auto", choices=("auto", "fp32", "bf16"))
    ap.add_argument("--rss-frames", default="300,3000",
                    help="short,long video lengths (frames) for the RSS check")
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "figures" / "extract.md")
    ap.add_argument("--workers", type=int, nargs="+", default=None,
                    help="parallel-decoding mode: these numbers of decoder processes")
    ap.add_argument("--preset", choices=("tiny", "full"), default=None,
                    help="--workers mode: tiny encoders (decode-bound; the CPU default) or "
                         "full-size ones (the CUDA default)")
    ap.add_argument("--videos", type=int, default=4, help="--workers mode: videos per run")
    ap.add_argument("--frames", type=int, default=600,
                    help="--workers mode: frames per video")
    ap.add_argument("--child-rss", nargs=4, help=argparse.SUPPRESS)
    ap.add_argument("--child-tree-rss", nargs=5, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    given = set(argv if argv is not None else sys.argv[1:])
    args.encoders_given = "--encoders" in given
    args.out_given = "--out" in given
    if args.child_tree_rss:
        a = args.child_tree_rss
        child_tree_rss(a[0], a[1], a[2], int(a[3]), int(a[4]))
        return 0
    if args.workers:
        if "--repeats" not in given:
            args.repeats = 5
        if "--rss-frames" not in given:
            args.rss_frames = "300,3000"
        return main_workers(args)
    if args.child_rss:
        child_rss(args.child_rss[0], args.child_rss[1], int(args.child_rss[2]),
                  args.child_rss[3])
        return 0

    from gesturebench import create_encoder
    from gesturebench.device import resolve_device, resolve_precision

    device = resolve_device(args.device)
    precision = resolve_precision(device, args.precision)
    started = time.perf_counter()
    load = os.getloadavg()
    tmp = Path(tempfile.mkdtemp(prefix="gb-bench-extract-"))
    rows = []
    for name in [n.strip() for n in args.encoders.split(",") if n.strip()]:
        enc = create_encoder(name, weights="random")
        bs = int(enc.batch_size)
        first, batches = model_only(enc, device, precision, args.window / 4)
        # frames for ~window/2 s of model time, whole batches, at least --min-batches
        n = max(args.min_batches * bs, int(round(first * args.window / 2 / bs)) * bs)
        video = tmp / f"{name}.avi"
        span = (enc.spec.frames_per_clip // 2 + 1) * enc.spec.clip_stride
        write_video(video, n + span)
        # repeats of (end-to-end, model-only); each ratio uses the model-only runs on both
        # sides of it, so load that drifts while the bench runs does not fake a ratio
        models, e2es, ratios, peak = [first], [], [], 0
        for _ in range(args.repeats):
            e2e, p = end_to_end(enc, video, n, device, precision)
            rate, b = model_only(enc, device, precision, args.window / 4)
            ratios.append(e2e / ((models[-1] + rate) / 2))
            models.append(rate)
            e2es.append(e2e)
            batches += b
            peak = max(peak, p)
        rate, e2e, ratio = (statistics.median(models), statistics.median(e2es),
                            statistics.median(ratios))
        rows.append({"encoder": name, "dim": enc.spec.feature_dim, "batch": bs,
                     "input": (f"{enc.spec.frames_per_clip}x{enc.spec.input_size}²"
                               if enc.spec.frames_per_clip > 1 else f"{enc.spec.input_size}²"),
                     "model": rate, "batches": batches, "e2e": e2e, "frames": n,
                     "ratio": ratio, "ratios": ratios, "peak": peak})
        print(f"{name}: model-only {rate:.2f}/s ({batches} batches of {bs}), end-to-end "
              f"{e2e:.2f} frames/s ({args.repeats} x {n} frames), ratio {ratio:.2f} "
              f"({', '.join(f'{r:.2f}' for r in ratios)}), peak RSS {peak / 2**30:.2f} GiB",
              flush=True)
        del enc

    short, long = (int(v) for v in args.rss_frames.split(","))
    rss_video = tmp / "long.avi"
    write_video(rss_video, long + 64, 320, 240)
    rss_rows = []
    for name, options in (("clip-rn50", {"weights": "random", "preset": "tiny"}),
                          ("i3d-r50", {"weights": "random", "preset": "tiny",
                                       "frames_per_clip": 8, "clip_stride": 8})):
        for n in (short, long):
            r = run_child(name, rss_video, n, options)
            rss_rows.append({"encoder": name, "options": options, **r})
            print(f"RSS {name} {n} frames: peak {r['peak'] / 2**20:.0f} MiB "
                  f"(baseline {r['base'] / 2**20:.0f} MiB)", flush=True)
    total = time.perf_counter() - started
    write_report(args.out, rows, rss_rows, device=device, precision=precision, load=load,
                 end_load=os.getloadavg(), total=total, window=args.window,
                 min_batches=args.min_batches)
    print(f"wrote {args.out} ({total:.0f} s)")
    return 0


def write_report(out: Path, rows: list[dict], rss_rows: list[dict], *, device: str,
                 precision: str, load: tuple, end_load: tuple, total: float,
                 window: float, min_batches: int) -> None:
    import torch

    threads = torch.get_num_threads()
    lines = [
        "# Extraction throughput (bench/extract.py)",
        "",
        f"- Date: {datetime.date.today().isoformat()}; device `{device}`, precision "
        f"`{precision}`.",
        f"- Machine: {machine()}.",
        f"- Load average at start {load[0]:.1f} / end {end_load[0]:.1f} on {os.cpu_count()} "
        f"vCPUs (the bench itself adds about {threads}): "
        + ("**the machine was shared while this ran, so figures are noisy**; rerun on a quiet "
           "machine for BENCHMARKS.md." if load[0] > 1.0 or end_load[0] > threads + 1.0
           else "quiet."),
        f"- Full-size architectures, random weights, the encoder's default batch size, "
        f"~{window:.0f} s of model time per repeat, model-only and end-to-end alternating "
        f"(median of the per-run ratios), at least {min_batches} batches end to end; video "
        f"640x480 30 fps MJPG (synthetic), whole batches only. Clip encoders: an 8-frame clip 8 frames apart "
        f"centred on every frame (stride 1). Total bench time {total:.0f} s.",
        "- model-only: `encode` on a pre-normalised tensor (clips/s for clip encoders — one "
        "clip per frame feature). end-to-end: `extract_video` (decode in a background thread, "
        "resize + centre crop, normalise, batch, model).",
        "",
        "| encoder | input | D | batch | model-only (/s) | end-to-end (frames/s) | ratio "
        "(median; each run) | target ≥ 0.9 | peak RSS |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(f"| {r['encoder']} | {r['input']} | {r['dim']} | {r['batch']} | "
                     f"{r['model']:.2f} | {r['e2e']:.2f} | {r['ratio']:.2f} "
                     f"({', '.join(f'{x:.2f}' for x in r['ratios'])}) | "
                     f"{'yes' if r['ratio'] >= 0.9 else 'no'} | {r['peak'] / 2**30:.2f} GiB |")
    lines += [
        "",
        "## Peak RSS against video length (fresh process each, 320x240 video)",
        "",
        "| encoder | options | frames | seconds | baseline RSS | peak RSS |",
        "|---|---|---|---|---|---|",
    ]
    for r in rss_rows:
        opts = ", ".join(f"{k}={v}" for k, v in r["options"].items())
        lines.append(f"| {r['encoder']} | {opts} | {r['frames']} | {r['seconds']:.1f} | "
                     f"{r['base'] / 2**20:.0f} MiB | {r['peak'] / 2**20:.0f} MiB |")
    from gesturebench.cache import atomic_write_text

    atomic_write_text(out, "\n".join(lines) + "\n")


if __name__ == "__main__":
    sys.exit(main())
