"""Streamed decode: throughput and peak memory against video length.

Generates a short and a long synthetic video (default 1 and 10 minutes, 320x240 at 30 fps),
then decodes each in a fresh process through every reader of :mod:`gesturebench.data.video`
and records frames per second and the process's peak RSS. Flat memory means the long video's
peak RSS matches the short one's although it has 10x the frames. Writes a Markdown table to
``bench/figures/video.md``.

    .venv/bin/python bench/video_decode.py            # about 2-3 minutes on 2 cores
    .venv/bin/python bench/video_decode.py --minutes 2 --short-minutes 0.5 --out /tmp/v.md
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _machine import cpu_model  # noqa: E402  (bench/ is on sys.path)

MODES = {
    "full-res": "iter_frames, every frame, full resolution",
    "224px": "iter_frames, every frame, resize+crop to 224",
    "batches-w1": "iter_frame_batches, 224 px, batch 64, 1 worker",
    "batches-w2": "iter_frame_batches, 224 px, batch 64, 2 workers",
    "stride8": "iter_frames, stride 8 (grab the rest), 224 px",
    "count": "count_frames (grab only)",
}


def child(mode: str, path: str) -> None:
    """Decode ``path`` one way; print frames, seconds, baseline and peak RSS as JSON."""
    import cv2
    import psutil

    from gesturebench.data import video as V

    proc = psutil.Process()
    fps = cv2.VideoCapture(path).get(cv2.CAP_PROP_FPS) or 30.0
    base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    base_now = proc.memory_info().rss
    high = base_now
    t0 = time.perf_counter()
    n = 0
    checksum = 0

    first_minute: float | None = None  # growth after the first minute of video

    def sample() -> None:
        nonlocal high, first_minute
        high = max(high, proc.memory_info().rss)
        if first_minute is None and n * (8 if mode == "stride8" else 1) >= 60 * fps:
            first_minute = (high - base_now) / 2**20

    if mode == "full-res":
        for _, f in V.iter_frames(path):
            n += 1
            checksum += int(f[0, 0, 0])
            if n % 64 == 0:
                sample()
    elif mode == "224px":
        for _, f in V.iter_frames(path, size=224):
            n += 1
            checksum += int(f[0, 0, 0])
            if n % 64 == 0:
                sample()
    elif mode.startswith("batches"):
        workers = int(mode[-1])
        for ids, b in V.iter_frame_batches(path, size=224, batch_size=64, workers=workers):
            n += len(ids)
            checksum += int(b[:, 0, 0, 0].sum())
            sample()
    elif mode == "stride8":
        for _, f in V.iter_frames(path, stride=8, size=224):
            n += 1
            checksum += int(f[0, 0, 0])
            if n % 8 == 0:
                sample()
    elif mode == "count":
        n = V.count_frames(path)
    sample()
    seconds = time.perf_counter() - t0
    walked = n * 8 if mode == "stride8" else n  # every frame is grabbed, every 8th retrieved
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    print(json.dumps({"frames": n, "walked": walked, "seconds": seconds, "base_kib": base, "peak_kib": peak,
                      "rss_growth_mib": (high - base_now) / 2**20,
                      "rss_growth_first_minute_mib": first_minute,
                      "checksum": checksum}))


def measure(mode: str, path: Path) -> dict:
    out = subprocess.run([sys.executable, __file__, "--child", mode, str(path)], check=True,
                         capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def make_video(folder: Path, minutes: float, args: argparse.Namespace) -> tuple[Path, float]:
    """Generate (or, in a kept --workdir, reuse) a synthetic video of ``minutes``."""
    from gesturebench_jigsaws.synth import SynthParams, generate

    seconds = minutes * 60
    params = SynthParams(seed=0, users=1, tasks=("Suturing",), trials=1, min_seconds=seconds,
                         max_seconds=seconds, fps=args.fps, width=args.width, height=args.height)
    t0 = time.perf_counter()
    out = folder / f"{minutes:g}min-{args.width}x{args.height}-{args.fps:g}fps"
    if not out.exists():
        generate(out, params)
    return out / "Suturing" / "video" / "Suturing_B001_capture1.avi", time.perf_counter() - t0


def machine() -> str:
    import cv2
    import numpy as np

    cpu = cpu_model()
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return (f"{cpu}, {cores} usable cores, Linux {platform.release()}, Python "
            f"{platform.python_version()}, OpenCV {cv2.__version__}, numpy {np.__version__}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--child", nargs=2, metavar=("MODE", "PATH"), help=argparse.SUPPRESS)
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--short-minutes", type=float, default=1.0)
    parser.add_argument("--fps", type=float, default=30.0)
    parser.add_argument("--width", type=int, default=320)
    parser.add_argument("--height", type=int, default=240)
    parser.add_argument("--modes", default=",".join(MODES))
    parser.add_argument("--workdir", type=Path, default=None,
                        help="keep the generated videos here and reuse them on the next run")
    parser.add_argument("--out", type=Path,
                        default=Path(__file__).resolve().parent / "figures" / "video.md")
    args = parser.parse_args()
    if args.child:
        child(*args.child)
        return
    modes = [m for m in args.modes.split(",") if m]
    rows = []
    with tempfile.TemporaryDirectory(prefix="gb-bench-video-") as scratch:
        tmp = args.workdir or scratch
        videos = {}
        for minutes in (args.short_minutes, args.minutes):
            path, gen_s = make_video(Path(tmp), minutes, args)
            videos[minutes] = path
            print(f"generated {minutes:g} min video in {gen_s:.1f} s "
                  f"({path.stat().st_size / 2**20:.1f} MiB)", flush=True)
        for mode in modes:
            for minutes, path in videos.items():
                r = measure(mode, path)
                r.update(mode=mode, minutes=minutes)
                rows.append(r)
                print(f"{mode:11s} {minutes:5g} min: {r['frames']:6d} frames out, "
                      f"{r['walked'] / r['seconds']:6.0f} video frames/s, peak RSS "
                      f"{r['peak_kib'] / 1024:6.1f} MiB, RSS growth while decoding "
                      f"{r['rss_growth_mib']:.1f} MiB", flush=True)
    write_report(args, rows)


def _mib(value: float | None) -> str:
    return "-" if value is None else f"{value:.1f}"


def write_report(args: argparse.Namespace, rows: list[dict]) -> None:
    frame_mib = args.width * args.height * 3 / 2**20
    lines = [
        "# Streamed video decode: speed and memory against video length",
        "",
        f"Measured {datetime.date.today().isoformat()} with `bench/video_decode.py` on: "
        f"{machine()}.",
        "",
        f"Synthetic videos from `gesturebench data synth` (MJPG AVI, {args.width}x{args.height},"
        f" {args.fps:g} fps), {args.short_minutes:g} and {args.minutes:g} minutes. Each row is "
        "a fresh process; peak RSS is the process's maximum resident set (Python, numpy and "
        "OpenCV included); the growth columns are the highest resident set sampled while "
        "decoding (every 64 frames) minus the resident set just before, after the first minute "
        "of video and at the end: equal values mean memory stopped growing after a minute. \"video frames/s\" "
        "counts every frame walked (grabbed), so the stride row shows what skipping "
        "retrieve() saves. The batch readers hold up to `depth` (4) decoded batches ahead of "
        "the consumer by design (with 2 workers also the raw full-resolution frames of the "
        "batches in flight), so their peak is a fixed bound, not growth. The machine is shared with other jobs, so speeds are indicative; the "
        "memory columns are not affected.",
        "",
        "| reader | video | frames out | video frames/s | peak RSS (MiB) | RSS growth, first minute (MiB) | RSS growth, whole video (MiB) |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(f"| {MODES.get(r['mode'], r['mode'])} | {r['minutes']:g} min | "
                     f"{r['frames']} | {r['walked'] / r['seconds']:.0f} | "
                     f"{r['peak_kib'] / 1024:.1f} | {_mib(r['rss_growth_first_minute_mib'])} | "
                     f"{r['rss_growth_mib']:.1f} |")
    long = [r for r in rows if r["minutes"] == args.minutes]
    short = {r["mode"]: r for r in rows if r["minutes"] == args.short_minutes}
    if long and short:
        ratios = [r["peak_kib"] / short[r["mode"]]["peak_kib"] for r in long
                  if r["mode"] in short]
        n_long = max(r["frames"] for r in long)
        lines += [
            "",
            f"Peak RSS of the {args.minutes:g}-minute video over the {args.short_minutes:g}-minute"
            f" one, per reader: {', '.join(f'{x:.2f}x' for x in ratios)} (the video is "
            f"{args.minutes / args.short_minutes:g}x longer). Holding the {args.minutes:g}-minute"
            f" video's {n_long} decoded frames in memory would take "
            f"{n_long * frame_mib:.0f} MiB at full resolution.",
        ]
    raw, out = args.width * args.height * 3, 224 * 224 * 3
    bound = 7 * 64 * (raw + out) / 2**20  # (depth 4 + 3) batches of 64, raw + resized
    lines += [
        "",
        f"Bound for the batch readers: about (depth 4 + 3) batches x 64 frames x (raw {raw} B + "
        f"resized {out} B) = {bound:.0f} MiB with 2 workers, {7 * 64 * out / 2**20:.0f} MiB "
        "with 1 (the raw frames are not kept), plus allocator slack from the threads; the queue "
        "reaches it only when the consumer falls behind. Pass a smaller `depth` or "
        "`batch_size` to lower it.",
    ]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    text = "\n".join(lines) + "\n"
    tmp = args.out.with_suffix(".md.tmp")
    tmp.write_text(text)
    os.replace(tmp, args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
