"""Suite → plan → stages (through an executor) → one result.json per cell, plus a manifest.

A rerun plans the same stage ids, finds them in the cache and recomputes nothing. A killed run
leaves only complete cache entries (they are atomic), so the rerun resumes where it stopped.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    SpinnerColumn,
    TextColumn,
    TimeElapsedColumn,
)
from rich.table import Table

from gesturebench import __version__, create_executor
from gesturebench.cache import Cache, atomic_write_json, content_key
from gesturebench.device import resolve_device
from gesturebench.plugins import host, registry
from gesturebench.results import MANIFEST, environment_versions, result_path, write_result
from gesturebench.stages.plan import CACHE_KIND, Cell, Plan, Stage, build_plan, describe
from gesturebench.stages.work import StageWorker, read_score, stage_seconds, tuned_meta
from gesturebench.suite import Suite, load_suite


def plan_suite(path: str | Path, *, dry_run: bool = False, only: str | None = None,
               device: str | None = None) -> tuple[Suite, Plan]:
    """Load and plan a suite; ``device`` (default: the suite's) decides the precision that
    ``precision: auto`` means, which is part of every feature key."""
    suite = load_suite(path, strict_env=not dry_run)
    resolved = "cpu" if dry_run and device is None else resolve_device(device or
                                                                        suite.config.device)
    return suite, build_plan(suite, allow_catalogue=dry_run, device=resolved).select(only)


def print_plan(plan: Plan, cache: Cache, device: str, console: Console) -> dict[str, Any]:
    info = describe(plan, cache, device)
    table = Table(title=f"plan of suite {plan.suite.config.name!r}")
    table.add_column("stage")
    table.add_column("count", justify="right")
    table.add_column("cached", justify="right")
    for kind, n in info["stages"].items():
        cached = "?" if info["cached"] is None else str(info["cached"][kind])
        table.add_row(kind, str(n), cached)
    table.add_row("total", str(sum(info["stages"].values())),
                  "?" if info["cached"] is None else str(sum(info["cached"].values())))
    console.print(table)
    console.print(f"GPU jobs: {info['gpu_jobs']} (tune, extract and fit stages)")
    console.print(f"cells: {len(info['cells'])}")
    for cell in info["cells"]:
        console.print(f"  {cell['cell']}", markup=False, highlight=False)
    if not info["data_available"]:
        console.print("[yellow]data not found: planned from the dataset catalogue; cached "
                      "counts are unknown and this plan cannot run as is[/yellow]")
    for var, line in plan.suite.unresolved_env:
        console.print(f"[yellow]note: ${{{var}}} is not set ({plan.suite.path}:{line})[/yellow]")
    for note in plan.notes:
        console.print(f"[yellow]note: {note}[/yellow]")
    return info


def _result_doc(plan: Plan, cell: Cell, cache: Cache, worker: StageWorker,
                error: str | None) -> dict[str, Any]:
    up = cell.upstream
    score_stage = plan.stages[cell.score]
    extract_stage = plan.stages[up["extract"]]
    dataset = worker.dataset(score_stage.payload["dataset"])
    fp = cell.fold_plan
    vocab_ids = list(dataset.vocabulary(fp.task).ids)
    tuned = tuned_meta(cache, up["tune"])
    doc: dict[str, Any] = {
        "schema_version": 1, "suite": plan.suite.config.name, "status": "ok",
        "cell": cell.doc, "cell_key": content_key({"cell": cell.doc, "score": cell.score}),
        "config": {"encoder": extract_stage.payload["encoder"],
                   "head": score_stage.payload["head"],
                   "dataset": score_stage.payload["dataset"],
                   "extract": extract_stage.payload["extract"],
                   "tuning_mode": up["tuning_mode"], "unlabeled": dataset.unlabeled},
        "gestures": {"seen": [g for g in vocab_ids if g not in fp.unseen],
                     "unseen": list(fp.unseen), "all_seen": not fp.unseen},
        "split_hash": fp.fold.split_hash,
        "fold": {"train": list(fp.fold.train), "test": list(fp.fold.test)},
        "tuning_split_hash": fp.tuning.split_hash if fp.tuning else None,
        "tuning": None if tuned is None else {k: tuned[k] for k in
                                              ("video_ids", "users", "held_out", "split_hash",
                                               "n_clips", "stats") if k in tuned},
        "upstream": {k: up[k] for k in ("tune", "encoder", "extract", "fit", "score")},
        "features": up["features"],
        "weights_sha256": up["encoder_identity"].get("weights_sha256"),
        "keyed_by_name": bool(up["encoder_identity"].get("by_name")),
        "weights": extract_stage.payload["encoder"].get("weights"),
        "versions": environment_versions(host().versions()),
        "timings": {"tune_s": stage_seconds(cache, "tune", up["tune"]),
                    "extract_s": stage_seconds(cache, "extract", up["extract"]),
                    "fit_s": stage_seconds(cache, "fit", up["fit"]),
                    "score_s": stage_seconds(cache, "score", up["score"])},
        "synthetic": bool(dataset.synthetic), "n_test_videos": len(fp.fold.test),
    }
    scores = None if error else read_score(cache, cell.score)
    if scores is None:
        doc["status"] = "failed"
        doc["error"] = error or "score stage produced no result"
        doc["metrics"] = None
    else:
        doc["metrics"] = {k: scores[k] for k in ("pooled", "per_video", "per_gesture_f1@10")}
    return doc


def run_plan(plan: Plan, *, run_dir: Path, cache: Cache, device: str = "auto",
             executor: str | None = None, executor_options: dict[str, Any] | None = None,
             console: Console | None = None, progress: bool = True) -> int:
    """Execute the plan; write results and the manifest. 0 = all cells ok, 1 = some failed."""
    console = console or Console()
    device = resolve_device(device)
    if device != plan.device:
        raise ValueError(f"plan was made for {plan.device}, not {device}")
    cfg = plan.suite.config
    name = executor or cfg.executor.name
    options = dict(cfg.executor.options if executor is None else {})
    options.update(executor_options or {})
    check_executor_options(name, options)
    ex = create_executor(name, **options)
    in_process = "in-process" in registry("executors").get(name).capabilities
    worker = StageWorker(str(cache.root), device)
    stages, failed_stages = runnable(list(plan.stages.values()))
    cells_of: dict[str, list[Cell]] = {}
    for cell in plan.cells:
        cells_of.setdefault(cell.score, []).append(cell)
    statuses: dict[str, str] = {}
    t0 = time.perf_counter()

    def cell_error(cell: Cell) -> str | None:
        for sid in (cell.upstream["tune"], cell.upstream["extract"], cell.upstream["fit"],
                    cell.score):
            if sid and sid in failed_stages:
                return failed_stages[sid]
        return None

    columns = (SpinnerColumn(), TextColumn("{task.description}"), BarColumn(),
               MofNCompleteColumn(), TimeElapsedColumn())
    with Progress(*columns, console=console, disable=not progress, transient=False) as bar:
        worker.progress = bar if in_process else None
        overall = bar.add_task(f"suite {cfg.name}", total=len(stages))
        done_before = sum(1 for s in stages if cache.exists(CACHE_KIND[s.kind], s.id))
        bar.update(overall, completed=0, description=f"suite {cfg.name} "
                   f"({done_before} of {len(stages)} stages cached)")

        def on_done(stage: Any, error: str | None) -> None:
            if error:
                failed_stages[stage.id] = error
                console.print(f"[red]failed[/red] {stage.label}: {error}", highlight=False)
            bar.advance(overall)
            for cell in cells_of.get(stage.id, []):
                doc = _result_doc(plan, cell, cache, worker, cell_error(cell))
                write_result(run_dir, doc)
                statuses[cell.name] = doc["status"]

        def labelled(stage: Any) -> bool:  # in-process only: show which stage runs now
            bar.update(overall, description=f"[{stage.kind}] {stage.label}")
            return worker(stage)

        failed = ex.run(stages, labelled if in_process else worker, on_done=on_done)
    failed_stages.update(failed)
    for cell in plan.cells:  # cells whose score stage never ran (upstream failure)
        if cell.name not in statuses:
            doc = _result_doc(plan, cell, cache, worker, cell_error(cell) or "not run")
            write_result(run_dir, doc)
            statuses[cell.name] = doc["status"]
    manifest = {"suite": cfg.name, "suite_file": str(plan.suite.path),
                "suite_config": cfg.model_dump(mode="json"), "gesturebench": __version__,
                "device": device, "executor": name, "cache": str(cache.root),
                "seconds": time.perf_counter() - t0,
                "stages": {k: v for k, v in describe(plan, cache, device)["stages"].items()},
                "cells": [{"name": c.name, "status": statuses[c.name],
                           "result": str(result_path(run_dir, c.doc).relative_to(run_dir))}
                          for c in plan.cells],
                "failed_stages": failed_stages,
                "executed_stages": list(worker.executed) if in_process else None,
                "key_inputs": {s.id: {"kind": s.kind, "inputs": s.inputs}
                               for s in plan.stages.values()}}
    atomic_write_json(run_dir / MANIFEST, manifest)
    _print_summary(plan, cache, statuses, console)
    n_bad = sum(1 for s in statuses.values() if s != "ok")
    console.print(f"{len(statuses) - n_bad} of {len(statuses)} cells ok; results in {run_dir}"
                  f" ({time.perf_counter() - t0:.1f} s)", highlight=False)
    return 1 if n_bad else 0


def runnable(stages: list[Stage]) -> tuple[list[Stage], dict[str, str]]:
    """The stages an executor gets, and the ones failed before any work (their plugin cannot
    be built) together with everything downstream of them."""
    failed: dict[str, str] = {}
    keep = []
    for stage in stages:  # topological order
        if stage.error:
            failed[stage.id] = stage.error
        elif any(d in failed for d in stage.deps):
            failed[stage.id] = next(failed[d] for d in stage.deps if d in failed)
        else:
            keep.append(stage)
    return keep, failed


def check_executor_options(name: str, options: dict[str, Any]) -> None:
    """``--executor-option`` typos fail before any work, like the suite's own options."""
    from gesturebench.errors import GestureBenchError
    from gesturebench.options import option_problems

    entry = registry("executors").get(name)
    problems = option_problems(entry.options_model(), options, f"executor {name!r}")
    if problems:
        raise GestureBenchError("\n".join(f"--executor-option {'.'.join(map(str, loc))}: {msg}"
                                          for loc, msg in problems))


def _print_summary(plan: Plan, cache: Cache, statuses: dict[str, str], console: Console) -> None:
    table = Table(title="results (pooled, %)")
    for col in ("cell", "acc", "edit", "F1@10", "F1@25", "F1@50"):
        table.add_column(col, justify="left" if col == "cell" else "right", overflow="fold")
    for cell in plan.cells:
        scores = read_score(cache, cell.score) if statuses.get(cell.name) == "ok" else None
        if scores is None:
            table.add_row(cell.name, *(["[red]failed[/red]"] + [""] * 4))
            continue
        m = scores["pooled"]
        table.add_row(cell.name, *(f"{m[k]:.1f}" for k in ("acc", "edit", "f1@10", "f1@25",
                                                           "f1@50")))
    console.print(table)
