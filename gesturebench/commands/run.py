"""``gesturebench run SUITE``: plan, execute, write one result.json per cell."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import TextIO

from gesturebench.cache import Cache
from gesturebench.commands.pairs import add_pairs_option
from gesturebench.console import make_console
from gesturebench.errors import GestureBenchError
from gesturebench.run.runner import default_run_dir, plan_suite, print_plan, run_plan


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="run a suite (plan → tune → extract → fit → score)")
    p.add_argument("suite", help="suite YAML file, e.g. suites/demo.yaml")
    p.add_argument("--out", type=Path, help="run directory (default: runs/<suite name>)")
    p.add_argument("--dry-run", action="store_true", help="print the plan and exit")
    p.add_argument("--only", metavar="PATTERN",
                   help="run only cells matching this glob (cells: EXPERIMENT/ENCODER/.../"
                        "TASK/FOLD/seed=N; fold=B matches fold B)")
    p.add_argument("--executor", help="local or slurm (default: the suite's, else local)")
    add_pairs_option(p, "--executor-option",
                     help="executor option, e.g. partition=gpu, gpus=2, time=240, mem=64")
    p.add_argument("--device", choices=("auto", "cpu", "cuda"), default=None,
                   help="where models run (default: the suite's, else auto)")
    p.add_argument("--cache", type=Path, help="cache directory (default: $GESTUREBENCH_CACHE "
                   "or ~/.cache/gesturebench)")
    p.add_argument("--json", action="store_true", help="with --dry-run: print the plan as JSON")
    p.add_argument("--estimate", nargs="?", const="a40", default=None, metavar="GPU_CLASS",
                   help="with --dry-run: expected compute time per stage kind, on this "
                        "machine (gesturebench calibrate) and on GPU_CLASS (default a40)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.dry_run and args.json:  # whatever plugin code prints goes to stderr
        from gesturebench.plugins import plugin_stdout

        out = sys.stdout
        with plugin_stdout():
            return _run(args, out)
    return _run(args, sys.stdout)


def _run(args: argparse.Namespace, out: TextIO) -> int:
    from gesturebench.plugins import did_you_mean

    if args.only is not None and not args.only.strip():
        raise GestureBenchError("--only '' is an empty pattern: give a glob of cell names "
                                "(NAME* selects an experiment)")
    # what goes with --dry-run is refused before any planning (and any output)
    for flag, given in (("--json", args.json), ("--estimate", args.estimate is not None)):
        if given and not args.dry_run:
            raise GestureBenchError(f"{flag} goes with --dry-run")
    if args.estimate is not None:
        from gesturebench.stages.estimate import gpu_class

        gpu_class(args.estimate)  # a misspelt class fails here, not after the plan is printed
    cache = Cache(args.cache)
    options = args.executor_option
    suite, plan = plan_suite(args.suite, dry_run=args.dry_run, only=args.only,
                             device=args.device, out=args.out, cache=cache,
                             executor=args.executor, executor_options=options)
    if args.only and not plan.cells:
        names = [e.name for e in suite.config.experiments]
        raise GestureBenchError(
            f"--only {args.only!r} matches no cell"
            f"{did_you_mean(args.only, [f'{n}*' for n in names])}; a cell is "
            f"named EXPERIMENT/ENCODER/.../TASK/FOLD/seed=N, so 'NAME*' selects an experiment "
            f"(experiments: {', '.join(names)})")
    device = plan.device
    console = make_console()
    from gesturebench.stages.rekey import legacy_tunings, rekey_tunings

    if args.dry_run:
        rekeyable = legacy_tunings(plan, cache) if plan.data_available else []
        if args.json:
            from gesturebench.stages.plan import describe, weights_files

            doc = describe(plan, cache, device)
            doc["weights_files"] = [{"path": str(path), "note": note, "present": present}
                                    for path, note, present in weights_files(plan)]
            if args.estimate:
                from gesturebench.stages.estimate import estimates_for

                doc["estimate"] = [e.to_json() for e in estimates_for(plan, args.estimate)[0]]
            doc["rekey_tune"] = [{"tune": s.id, "from": old} for s, old in rekeyable]
            print(json.dumps(doc, indent=2), file=out, flush=True)
        else:
            print_plan(plan, cache, device, console)
            if rekeyable:
                console.print(f"note: {len(rekeyable)} tuned encoders are cached under the keys "
                              "of an earlier gesturebench (before tune stages were keyed by "
                              "their tuning set alone): a run re-keys them instead of tuning "
                              "again", highlight=False)
            if args.estimate:
                from gesturebench.stages.estimate import estimates_for, print_estimate

                estimates, notes = estimates_for(plan, args.estimate)
                print_estimate(plan, estimates, console, notes)
        return 0
    for line in rekey_tunings(plan, cache):
        console.print(f"note: {line}", markup=False, highlight=False)
    run_dir = args.out or default_run_dir(suite)
    progress = not args.no_progress and not os.environ.get("GESTUREBENCH_NO_PROGRESS")
    return run_plan(plan, run_dir=run_dir, cache=cache,
                    device=args.device or suite.config.device,
                    executor=args.executor, executor_options=options,
                    console=console, progress=progress, keep_earlier=bool(args.only))
