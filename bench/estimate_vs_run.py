"""Estimate against run: does ``--estimate`` on this machine's calibration predict a real run?

On a small suite of synthetic data (one tuned Bridge-Prompt encoder, one untuned CLIP, an
MS-TCN++ head), in one go: ``gesturebench calibrate SUITE`` (the quick set), then
``run SUITE --dry-run --estimate --json`` on that calibration, then ``run SUITE`` on an empty
cache. Each stage records its own seconds in its cache entry; their sum per stage kind is set
against the estimate's hours of that kind. The model passes where every kind is within a
factor of 1.5.

    .venv/bin/python bench/estimate_vs_run.py [--out bench/figures/estimate_vs_run.md]

It takes a few minutes on 2 CPU cores; the figures are only as steady as the machine's load
(printed at the start, after calibrating and at the end): calibrating and running at
different loads is the main source of error on a shared machine. Both run on one torch
thread by default (``--threads``): on a shared machine, torch's default of a thread per core
makes a small model wait at every OpenMP barrier for a thread whose core another job took,
and the same MS-TCN++ fit took 2 s in one stage and 33 s in the next.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml
from _machine import cpu_model  # noqa: E402  (bench/ is on sys.path)

HERE = Path(__file__).resolve().parent
TOLERANCE = 1.5
KINDS = ("tune", "extract", "fit", "score")


def suite_doc(cache_root: str) -> dict:
    bp = {"name": "bridge-prompt-vit-b16", "weights": "random", "preset": "tiny",
          "epochs": 2, "batch_size": 4, "warmup_epochs": 0, "label": "BP-ViT"}
    return {
        "name": "estimate-vs-run",
        "dataset": {"name": "synthetic", "root": "auto", "seed": 0, "tasks": ["Suturing"],
                    "users": 3, "trials": 2, "min_seconds": 10, "max_seconds": 14,
                    # JIGSAWS's frame rate: at the synthetic default of 10 fps a 16-frame
                    # window at stride 16 spans 26 s of 1-2 s gestures, and Bridge-Prompt
                    # drops every window of more than max_act (6) of them, which the
                    # estimate, counting windows without reading labels, cannot know
                    "fps": 30,
                    "cache_root": cache_root},
        "folds": ["B", "C"], "seeds": [0],
        "head": {"name": "mstcn++", "epochs": 10, "num_f_maps": 16, "num_layers_pg": 6,
                 "num_layers_r": 6, "num_r": 2},
        "extract": {"stride": 2, "batch_size": 32},
        "device": "cpu",
        "experiments": [{"name": "encoders", "protocol": "within-task",
                         "encoders": [bp, {"name": "clip-vit-b16", "weights": "random",
                                           "preset": "tiny", "label": "CLIP-ViT"}]}],
    }


def gesturebench(*args: str, env: dict[str, str]) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "gesturebench", *args], env=env, check=True,
                          capture_output=True, text=True)


def measured_seconds(suite: Path, cache: Path, cal: Path, env: dict[str, str]
                     ) -> list[tuple[str, str, float, float]]:
    """``(kind, label, estimated s, measured s)`` of each planned stage: the estimate on
    ``cal``, the seconds its cache entry records."""
    code = (
        "import json, sys\n"
        "from gesturebench.cache import Cache\n"
        "from gesturebench.stages.estimate import load_calibration, stage_seconds, stage_work\n"
        "from gesturebench.run.runner import plan_suite\n"
        "from gesturebench.stages import work\n"
        "plan = plan_suite(sys.argv[1], device='cpu')[1]\n"
        "cache, cal = Cache(sys.argv[2]), load_calibration(sys.argv[3])\n"
        "counted = stage_work(plan)\n"
        "print(json.dumps([(s.kind, s.label, stage_seconds(counted[s.id], cal)[0] or 0.0,\n"
        "                   work.stage_seconds(cache, s.kind, s.id))\n"
        "                  for s in plan.stages.values()]))\n")
    done = subprocess.run([sys.executable, "-c", code, str(suite), str(cache), str(cal)],
                          env=env, check=True, capture_output=True, text=True)
    return [tuple(row) for row in json.loads(done.stdout.strip().splitlines()[-1])]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=HERE / "figures" / "estimate_vs_run.md")
    ap.add_argument("--threads", type=int, default=1,
                    help="torch (OpenMP) threads for calibrate and the run alike (default 1; "
                         "0: torch's default, one per core)")
    args = ap.parse_args()
    started, load0 = time.perf_counter(), os.getloadavg()[0]
    tmp = Path(tempfile.mkdtemp(prefix="gb-estimate-vs-run-"))
    suite = tmp / "suite.yaml"
    suite.write_text(yaml.safe_dump(suite_doc(str(tmp / "data")), sort_keys=False))
    cal, cache = tmp / "calibration.json", tmp / "cache"
    env = {**os.environ, "GESTUREBENCH_CALIBRATION": str(cal),
           "GESTUREBENCH_CACHE": str(cache), "GESTUREBENCH_NO_PROGRESS": "1"}
    if args.threads > 0:
        env["OMP_NUM_THREADS"] = env["MKL_NUM_THREADS"] = str(args.threads)
    threads = f"{args.threads} torch threads" if args.threads > 0 else \
        "torch's default threads"
    t0 = time.perf_counter()
    gesturebench("calibrate", str(suite), "--device", "cpu", "--out", str(cal), env=env)
    calibrate_s = time.perf_counter() - t0
    load_cal = os.getloadavg()[0]
    print(f"calibrated in {calibrate_s:.0f} s", flush=True)
    # the dataset is generated on first use: a dry run generates it, so the run times no
    # generation and the estimate counts the real frames
    doc = json.loads(gesturebench("run", str(suite), "--dry-run", "--estimate", "--json",
                                  env=env).stdout)
    mine = next(e for e in doc["estimate"] if e["calibration"] == "this machine")
    estimated = {k: mine["kinds"].get(k, {}).get("hours", 0.0) * 3600 for k in KINDS}
    t0 = time.perf_counter()
    gesturebench("run", str(suite), "--out", str(tmp / "run"), "--no-progress", env=env)
    run_s = time.perf_counter() - t0
    stages = measured_seconds(suite, cache, cal, env)
    measured: dict[str, float] = {}
    for kind, _, _, got in stages:
        measured[kind] = measured.get(kind, 0.0) + got
    load1 = os.getloadavg()[0]
    rows, ok = [], True
    for kind in KINDS:
        est, got = estimated.get(kind, 0.0), measured.get(kind, 0.0)
        ratio = est / got if got > 0 else float("nan")
        within = got > 0 and 1 / TOLERANCE <= ratio <= TOLERANCE
        ok &= within or (est < 1 and got < 1)  # sub-second kinds: noise either way
        rows.append((kind, doc["stages"][kind], est, got, ratio, within))
        print(f"{kind}: estimated {est:.1f} s, measured {got:.1f} s (x{ratio:.2f})", flush=True)
    lines = [
        "# Estimate against run (bench/estimate_vs_run.py)",
        "",
        f"- Date: {datetime.date.today().isoformat()}; {cpu_model()}, {os.cpu_count()} vCPUs; "
        f"{threads}; load average {load0:.1f} at the start, {load_cal:.1f} after "
        f"calibrating, {load1:.1f} at the end.",
        f"- Suite: synthetic JIGSAWS-like data (Suturing, 3 users x 2 trials, 10-14 s), folds "
        "B and C, BP-ViT tiny (2 epochs, batch 4) and CLIP-ViT tiny, MS-TCN++ (10 epochs); "
        f"CPU. `gesturebench calibrate SUITE` (quick set) took {calibrate_s:.0f} s, the run "
        f"{run_s:.0f} s wall.",
        "- Measured: the seconds each stage records in its cache entry, summed per kind. "
        f"Passes where the estimate is within x{TOLERANCE} of the run.",
        "",
        "| stage kind | stages | estimated s | measured s | estimate / run | within 1.5x |",
        "|---|---:|---:|---:|---:|---|",
    ]
    lines += [f"| {k} | {n} | {e:.1f} | {g:.1f} | {r:.2f} | {'yes' if w else 'no'} |"
              for k, n, e, g, r, w in rows]
    lines += ["", "Per stage (plan order):", "",
              "| stage | estimated s | measured s |", "|---|---:|---:|"]
    lines += [f"| {label} | {est:.2f} | {got:.2f} |" for _, label, est, got in stages]
    lines += ["", f"Total {time.perf_counter() - started:.0f} s.", ""]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines))
    print(f"wrote {args.out}")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
