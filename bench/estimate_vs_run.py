"""Estimate against run: does ``--estimate`` on this machine's calibration predict a real run?

On a small suite of synthetic data (one tuned Bridge-Prompt encoder, one untuned CLIP, an
MS-TCN++ head), a trial is: ``gesturebench calibrate SUITE`` (the quick set), then
``run SUITE --dry-run --estimate --json`` on that calibration, then ``run SUITE`` on an empty
cache. Each stage records its own seconds in its cache entry; their sum per stage kind is set
against the estimate's hours of that kind. The model passes where each kind's median ratio
over the trials (``--repeats``, default 3) is within a factor of 1.5.

    .venv/bin/python bench/estimate_vs_run.py [--repeats 3] [--out bench/figures/estimate_vs_run.md]

A trial takes two to three minutes on 2 CPU cores. Why the median of several: on a shared
virtual machine the same fixed product runs at rates 2.4x apart from one second to the next
(in CPU seconds, with under 2 % of the time stolen), so one trial's calibrate and run can
meet different machines. Both run on one torch thread by default (``--threads``): on a
shared machine, torch's default of a thread per core makes a small model wait at every
OpenMP barrier for a thread whose core another job took, and the same MS-TCN++ fit took 2 s
in one stage and 33 s in the next.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import yaml
from _machine import cpu_model, cpu_times, stolen_share  # noqa: E402  (bench/ is on sys.path)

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


@dataclass
class Trial:
    """One calibrate-then-run: estimated and measured seconds per kind, and the machine."""

    estimated: dict[str, float]
    measured: dict[str, float]
    stages: list[tuple[str, str, float, float]]
    planned: dict[str, int]
    calibrate_s: float
    run_s: float
    loads: tuple[float, float, float]
    stolen: tuple[str, str]

    def ratio(self, kind: str) -> float:
        got = self.measured.get(kind, 0.0)
        return self.estimated.get(kind, 0.0) / got if got > 0 else float("nan")


def trial(threads: int) -> Trial:
    """Calibrate, estimate and run the suite once, on an empty cache of its own."""
    load0 = os.getloadavg()[0]
    tmp = Path(tempfile.mkdtemp(prefix="gb-estimate-vs-run-"))
    suite = tmp / "suite.yaml"
    suite.write_text(yaml.safe_dump(suite_doc(str(tmp / "data")), sort_keys=False))
    cal, cache = tmp / "calibration.json", tmp / "cache"
    env = {**os.environ, "GESTUREBENCH_CALIBRATION": str(cal),
           "GESTUREBENCH_CACHE": str(cache), "GESTUREBENCH_NO_PROGRESS": "1"}
    if threads > 0:
        env["OMP_NUM_THREADS"] = env["MKL_NUM_THREADS"] = str(threads)
    t0, c0 = time.perf_counter(), cpu_times()
    gesturebench("calibrate", str(suite), "--device", "cpu", "--out", str(cal), env=env)
    calibrate_s, c1 = time.perf_counter() - t0, cpu_times()
    load_cal = os.getloadavg()[0]
    # the dataset is generated on first use: a dry run generates it, so the run times no
    # generation and the estimate counts the real frames
    doc = json.loads(gesturebench("run", str(suite), "--dry-run", "--estimate", "--json",
                                  env=env).stdout)
    mine = next(e for e in doc["estimate"] if e["calibration"] == "this machine")
    estimated = {k: mine["kinds"].get(k, {}).get("hours", 0.0) * 3600 for k in KINDS}
    t0, c2 = time.perf_counter(), cpu_times()
    gesturebench("run", str(suite), "--out", str(tmp / "run"), "--no-progress", env=env)
    run_s, c3 = time.perf_counter() - t0, cpu_times()
    stolen = tuple("n/a" if x is None else f"{100 * x:.1f} %"
                   for x in (stolen_share(c0, c1), stolen_share(c2, c3)))
    stages = measured_seconds(suite, cache, cal, env)
    measured: dict[str, float] = {}
    for kind, _, _, got in stages:
        measured[kind] = measured.get(kind, 0.0) + got
    shutil.rmtree(tmp, ignore_errors=True)
    return Trial(estimated, measured, stages, dict(doc["stages"]), calibrate_s, run_s,
                 (load0, load_cal, os.getloadavg()[0]), stolen)  # type: ignore[arg-type]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=HERE / "figures" / "estimate_vs_run.md")
    ap.add_argument("--threads", type=int, default=1,
                    help="torch (OpenMP) threads for calibrate and the run alike (default 1; "
                         "0: torch's default, one per core)")
    ap.add_argument("--repeats", type=int, default=3,
                    help="calibrate-then-run trials, each on an empty cache (default 3); the "
                         "verdict is on each kind's median ratio")
    args = ap.parse_args()
    started = time.perf_counter()
    threads = f"{args.threads} torch threads" if args.threads > 0 else \
        "torch's default threads"
    trials: list[Trial] = []
    for n in range(args.repeats):
        t = trial(args.threads)
        trials.append(t)
        print(f"trial {n + 1}: calibrated in {t.calibrate_s:.0f} s, ran in {t.run_s:.0f} s; "
              + "; ".join(f"{k} x{t.ratio(k):.2f}" for k in KINDS), flush=True)
    ok, rows = True, []
    for kind in KINDS:
        median = statistics.median(t.ratio(kind) for t in trials)
        sub_second = all(t.estimated.get(kind, 0) < 1 and t.measured.get(kind, 0) < 1
                         for t in trials)
        within = 1 / TOLERANCE <= median <= TOLERANCE
        ok &= within or sub_second  # sub-second kinds: noise either way
        rows.append((kind, median, within, sub_second))
        print(f"{kind}: median estimate / run x{median:.2f}", flush=True)
    names = [chr(ord("A") + i) for i in range(len(trials))]
    lines = [
        "# Estimate against run (bench/estimate_vs_run.py)",
        "",
        f"- Date: {datetime.date.today().isoformat()}; {cpu_model()}, {os.cpu_count()} vCPUs; "
        f"{threads}; {len(trials)} trials, each `gesturebench calibrate SUITE` (quick set), "
        "`run SUITE --dry-run --estimate --json`, then `run SUITE` on an empty cache.",
        "- Suite: synthetic JIGSAWS-like data (Suturing, 3 users x 2 trials, 10-14 s at 30 "
        "fps, 160x120), folds B and C, BP-ViT tiny (2 epochs, batch 4) and CLIP-ViT tiny, "
        "MS-TCN++ (10 epochs); CPU.",
        "- Measured: the seconds each stage records in its cache entry, summed per kind. "
        f"Passes where each kind's median ratio is within x{TOLERANCE} (a kind under 1 s "
        "both ways in every trial counts as noise).",
        "- Trials (load average at the start, after calibrating, at the end; CPU time that "
        "the hypervisor stole, /proc/stat `steal`, calibrating / running): "
        + "; ".join(f"{name}: calibrate {t.calibrate_s:.0f} s, run {t.run_s:.0f} s, load "
                    + " -> ".join(f"{x:.1f}" for x in t.loads)
                    + f", stolen {t.stolen[0]} / {t.stolen[1]}"
                    for name, t in zip(names, trials, strict=True)) + ".",
        "",
        "| stage kind | stages | " + " | ".join(f"{n}: est. / measured s (ratio)"
                                              for n in names)
        + " | median ratio | within 1.5x |",
        "|---|---:|" + "---:|" * len(trials) + "---:|---|",
    ]
    for kind, median, within, sub_second in rows:
        cells = [f"{t.estimated.get(kind, 0):.1f} / {t.measured.get(kind, 0):.1f} "
                 f"({t.ratio(kind):.2f})" for t in trials]
        verdict = "sub-second" if sub_second else ("yes" if within else "no")
        lines.append(f"| {kind} | {trials[0].planned.get(kind, 0)} | " + " | ".join(cells)
                     + f" | {median:.2f} | {verdict} |")
    last = trials[-1]
    lines += ["", f"Trial {names[-1]} per stage (plan order):", "",
              "| stage | estimated s | measured s |", "|---|---:|---:|"]
    lines += [f"| {label} | {est:.2f} | {got:.2f} |" for _, label, est, got in last.stages]
    lines += ["", f"Total {time.perf_counter() - started:.0f} s.", ""]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines))
    print(f"wrote {args.out}")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
