"""Suite → plan → stages (through an executor) → one result.json per cell, plus a manifest.

A rerun plans the same stage ids, finds them in the cache and recomputes nothing. A killed run
leaves only complete cache entries (they are atomic), so the rerun resumes where it stopped.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Literal

from rich.console import Console
from rich.markup import escape
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    SpinnerColumn,
    TextColumn,
    TimeElapsedColumn,
)
from rich.table import Table

from gesturebench import create_executor, faults, metrics
from gesturebench.cache import Cache, atomic_write_json, content_key
from gesturebench.capabilities import IN_PROCESS
from gesturebench.console import make_console
from gesturebench.device import numerics_record, resolve_device
from gesturebench.errors import GestureBenchError
from gesturebench.faults import check_tree_writable, check_writable
from gesturebench.plugins import host, registry
from gesturebench.results import (
    MANIFEST,
    SCHEMA_VERSION,
    CellDoc,
    GesturesDoc,
    ManifestCell,
    MetricsDoc,
    ResultDoc,
    RunManifest,
    environment_versions,
    result_path,
    slug,
    write_result,
)
from gesturebench.run.folder import RUN_LOCK, check_run_folder, run_folder_lock
from gesturebench.run.segmentations import write_segmentations
from gesturebench.stages.guard import (
    LOGS_DIR,
    StageGuard,
    check_plan,
    check_precisions,
    check_result_dirs,
    check_result_paths,
    dataset_warnings,
    is_generated,
    log_path,
)
from gesturebench.stages.plan import build_plan, describe, weights_files
from gesturebench.stages.specs import (
    CACHE_KIND,
    STAGE_KINDS,
    CombineSpec,
    ExtractSpec,
    Plan,
    PlanCell,
    ScoreSpec,
    Stage,
)
from gesturebench.stages.work import StageWorker, read_score, stage_seconds, tuned_meta
from gesturebench.suite.model import Suite, load_suite


def plan_suite(path: str | Path, *, dry_run: bool = False, only: str | None = None,
               device: str | None = None, out: Path | None = None,
               cache: Cache | None = None, executor: str | None = None,
               executor_options: dict[str, Any] | None = None) -> tuple[Suite, Plan]:
    """Load and plan a suite for the device its stages will run on (:func:`planned_device`):
    ``device`` (default: the suite's) decides the precision that ``precision: auto`` means,
    which is part of every feature key. For a real run, ``out`` and ``cache`` are checked for
    writability first (planning may already write to the cache), and a plan with nothing to
    run is refused (:func:`~gesturebench.stages.guard.check_plan`)."""
    suite = load_suite(path, strict_env=not dry_run)
    if not dry_run:
        if out is not None or cache is not None:  # nothing made before the plan stands
            check_writable(out or default_run_dir(suite), "out folder", create=False)
        if cache is not None:
            check_tree_writable(cache.root, "cache", create=False)
    # a typo in --executor (or its options) fails a dry run too, before anything is planned;
    # only building the executor may need a package that this host lacks
    check_executor_options(*executor_choice(suite, executor, executor_options))
    note = None
    try:
        target = planned_device(suite, device, executor, executor_options, dry_run=dry_run)
    except GestureBenchError as exc:  # a dry run without the executor's package: plan here
        if not dry_run:
            raise
        target, note = planned_device(suite, device, dry_run=True, here=True), (
            f"planned for {suite.config.device if device is None else device} on this host: "
            f"{exc}")
    check_precisions(suite, target)
    plan = build_plan(suite, allow_catalogue=dry_run, device=target)
    if note:
        plan.notes.append(note)
    check_plan(plan)
    return suite, plan.select(only)


def executor_choice(suite: Suite, executor: str | None,
                    executor_options: dict[str, Any] | None) -> tuple[str, dict[str, Any]]:
    """The executor's name and options: ``--executor`` (with only ``--executor-option``),
    else the suite's (its options, updated by ``--executor-option``)."""
    cfg = suite.config
    name = executor or cfg.executor.name
    options = dict(cfg.executor.options if executor is None else {})
    options.update(executor_options or {})
    return str(name), options


def planned_device(suite: Suite, device: str | None, executor: str | None = None,
                   executor_options: dict[str, Any] | None = None, *,
                   dry_run: bool = False, here: bool = False) -> str:
    """The device the GPU stages will run on, which the keys are planned for. An executor
    that runs them on other hosts (Slurm) says what ``auto`` finds there, and a ``cuda``
    asked for need not be visible here; so do dry runs. A local run (or ``here``: whatever
    the executor) resolves it here."""
    requested = (device or suite.config.device or "auto").strip().lower()
    name, options = executor_choice(suite, executor, executor_options)
    remote = not here and IN_PROCESS not in registry("executors").get(name).capabilities
    if remote and requested == "auto":
        check_executor_options(name, options)
        found = create_executor(name, **options).planned_device(requested)
        if found is not None:
            return found
    if (remote or dry_run) and requested.split(":", 1)[0] == "cuda":
        return requested  # the GPU is where the stages run, not here
    return resolve_device(requested)


def default_run_dir(suite: Suite) -> Path:
    """``runs/<suite name>`` (the name is a plain folder name: the suite schema says so)."""
    return Path("runs") / slug(suite.config.name)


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
    if info["shared_tune"]:
        console.print(f"shared tune stages (each run once for several conditions): "
                      f"{len(info['shared_tune'])}")
        groups: dict[tuple[str, ...], int] = {}
        for shared in info["shared_tune"]:
            key = tuple(shared["conditions"])
            groups[key] = groups.get(key, 0) + 1
        for conditions, n in groups.items():
            console.print(f"  {n} shared by {' and '.join(conditions)}", markup=False,
                          highlight=False)
    for warning in info["warnings"]:
        console.print(f"[yellow]warning: {escape(warning)}[/yellow]", highlight=False)
    files = weights_files(plan)
    if files:
        console.print(f"weights files a real run reads: {len(files)}")
        for path, note, present in files:
            state = "present" if present else "[yellow]missing[/yellow]"
            console.print(f"  {state} {escape(str(path))} ({escape(note)})", highlight=False)
    info["weights_files"] = [{"path": str(p), "note": n, "present": ok} for p, n, ok in files]
    return info


def _result_doc(plan: Plan, cell: PlanCell, cache: Cache, worker: StageWorker,
                error: str | None, run_dir: Path | None = None) -> ResultDoc:
    up = cell.upstream
    score = plan.stages[cell.score].spec
    extract = plan.stages[up.extract].spec
    assert isinstance(score, ScoreSpec) and isinstance(extract, (ExtractSpec, CombineSpec))
    dataset = worker.dataset(score.dataset)
    fp = cell.fold_plan
    vocab_ids = list(dataset.vocabulary(fp.task).ids)
    tuned = tuned_meta(cache, up.tune)
    seen = [g for g in vocab_ids if g not in fp.unseen]
    encoder = extract.encoder.entry()
    doc = ResultDoc(
        schema_version=SCHEMA_VERSION, suite=plan.suite.config.name, status="ok",
        cell=CellDoc.model_validate(cell.doc),
        cell_key=content_key({"cell": cell.doc, "score": cell.score}),
        config={"encoder": encoder, "head": score.head.entry(),
                "dataset": score.dataset.entry(), "extract": extract.extract.model_dump(),
                "tuning_mode": up.tuning_mode, "unlabeled": dataset.unlabeled},
        gestures=GesturesDoc(seen=seen, unseen=list(fp.unseen), all_seen=not fp.unseen),
        split_hash=fp.fold.split_hash,
        fold={"train": list(fp.fold.train), "test": list(fp.fold.test)},
        tuning_split_hash=fp.tuning.split_hash if fp.tuning else None,
        tuning=None if tuned is None else {k: tuned[k] for k in
                                           ("video_ids", "users", "held_out", "split_hash",
                                            "n_clips", "stats") if k in tuned},
        upstream={"tune": up.tune, "encoder": up.encoder, "extract": up.extract,
                  "fit": up.fit, "score": up.score},
        features=up.features,
        weights_sha256=up.encoder_identity.get("weights_sha256"),
        keyed_by_name=bool(up.encoder_identity.get("by_name")),
        weights=encoder.get("weights"),
        versions=environment_versions(host().versions()),
        timings={f"{kind}_s": stage_seconds(cache, kind, sid)
                 for kind, sid in up.ids().items()},
        synthetic=is_generated(dataset), n_test_videos=len(fp.fold.test),
        numerics={**numerics_record(plan.device), "extract": extract.extract.precision,
                  "tune": ((tuned or {}).get("stats") or {}).get("precision")})
    scores = None if error else read_score(cache, cell.score)
    if scores is None:
        return doc.model_copy(update={"status": "failed",
                                      "error": error or "score stage produced no result"})
    metrics_doc = {k: scores.get(k, {}) for k in ("pooled", "per_video", "per_gesture_f1@10",
                                                  "per_gesture_frame_f1",
                                                  "per_gesture_recall", "by_video")}
    if fp.unseen:  # generalised zero-shot's S, U and H, from the per-class recall
        metrics_doc["seen_unseen"] = metrics.seen_unseen_harmonic(
            scores.get("per_gesture_recall", {}), seen, fp.unseen)
    predictions = None
    if run_dir is not None:  # the report draws timelines from the run folder alone
        predictions = write_segmentations(run_dir, cache, dataset, score.task, score.stride,
                                          cell.score)
    return doc.model_copy(update={"metrics": MetricsDoc.model_validate(metrics_doc),
                                  "predictions": predictions})


def run_plan(plan: Plan, *, run_dir: Path, cache: Cache, device: str = "auto",
             executor: str | None = None, executor_options: dict[str, Any] | None = None,
             console: Console | None = None, progress: bool = True,
             debug: bool | None = None, keep_earlier: bool = False) -> int:
    """Execute the plan; write results and the manifest. 0 = all cells ok, 1 = some failed.

    The manifest lists the cells of this run, which are the ones ``report`` shows; with
    ``keep_earlier`` (a ``--only`` run) it also keeps the cells an earlier run into the same
    folder listed, outside this plan.

    The out folder and the cache are checked for writability first. A stage that fails
    leaves its traceback in ``run_dir/logs/<stage-key>.log`` (``debug``, default
    ``$GESTUREBENCH_DEBUG``: also printed); any other unexpected error leaves
    ``run_dir/logs/run.log``."""
    console = console or make_console()
    run_dir = Path(run_dir)
    if not plan.cells:
        raise GestureBenchError(f"{plan.suite.path}: the plan has no cells; nothing would run")
    new = _first_missing(run_dir)  # what a refused run must not leave behind
    check_run_folder(run_dir)
    check_writable(run_dir, "out folder")
    try:
        with run_folder_lock(run_dir):
            check_writable(run_dir / LOGS_DIR, "out folder")
            check_tree_writable(cache.root, "cache")
            return _run_plan(plan, run_dir=run_dir, cache=cache, device=device,
                             executor=executor, executor_options=executor_options,
                             console=console, progress=progress,
                             debug=faults.debug_enabled() if debug is None else debug,
                             keep_earlier=keep_earlier)
    except GestureBenchError:
        if new is not None:
            (run_dir / RUN_LOCK).unlink(missing_ok=True)
            _remove_empty(run_dir / LOGS_DIR, new)
        raise
    except (KeyboardInterrupt, SystemExit):
        raise
    except BaseException as exc:
        faults.write_log(run_dir / LOGS_DIR / "run.log", exc, {"run": str(run_dir)})
        raise


def _run_plan(plan: Plan, *, run_dir: Path, cache: Cache, device: str,
              executor: str | None, executor_options: dict[str, Any] | None,
              console: Console, progress: bool, debug: bool, keep_earlier: bool) -> int:
    cfg = plan.suite.config
    name, options = executor_choice(plan.suite, executor, executor_options)
    check_executor_options(name, options)
    ex = create_executor(name, **options)
    in_process = IN_PROCESS in registry("executors").get(name).capabilities
    requested = (device or "auto").strip().lower()
    target = None if in_process else ex.planned_device(requested)
    if target is None:
        target = requested if not in_process and requested.startswith("cuda") \
            else resolve_device(requested)
    if target != plan.device:
        raise ValueError(f"plan was made for {plan.device}, not {target}")
    # the worker resolves the device in each stage's own process (a job on a GPU node)
    worker = StageWorker(str(cache.root), requested if not in_process else target)
    device = target
    check_result_paths(plan, run_dir)
    check_result_dirs(plan, run_dir)
    log_dir = run_dir / LOGS_DIR
    guard = StageGuard(worker, str(cache.root), str(log_dir))
    notes = dataset_warnings({key: worker.dataset(ref) for key, ref in plan.datasets().items()})
    for line in notes:
        console.print(f"[yellow]warning:[/yellow] {escape(line)}", highlight=False,
                      soft_wrap=True)
    stages, failed_stages = plan.runnable()
    for error in dict.fromkeys(s.error for s in plan.stages.values() if s.error):
        console.print(f"[red]cannot run[/red] {escape(error)}", highlight=False)  # once each
    cells_of: dict[str, list[PlanCell]] = {}
    for cell in plan.cells:
        cells_of.setdefault(cell.score, []).append(cell)
    statuses: dict[str, str] = {}
    t0 = time.perf_counter()

    def cell_error(cell: PlanCell) -> str | None:
        for sid in cell.upstream.ids().values():
            if sid and sid in failed_stages:
                return failed_stages[sid]
        return None

    kept = earlier_cells(run_dir, plan) if keep_earlier else []

    counts = plan.counts()
    key_inputs = {s.id: {"kind": s.kind, "inputs": s.inputs} for s in plan.stages.values()}

    def write_manifest(state: Literal["running", "interrupted", "finished"]) -> RunManifest:
        """The run's record (:class:`~gesturebench.results.RunManifest`)."""
        manifest = RunManifest(
            suite=cfg.name, suite_file=str(plan.suite.path),
            suite_config=cfg.model_dump(mode="json"), device=device, executor=name,
            cache=str(cache.root), seconds=time.perf_counter() - t0,
            stages={k: counts.get(k, 0) for k in STAGE_KINDS}, state=state,
            cells=[ManifestCell.model_validate(c) for c in kept]
            + [ManifestCell(name=c.name, status=statuses.get(c.name, "not run"),
                            result=str(result_path(run_dir, c.doc).relative_to(run_dir)))
               for c in plan.cells],
            failed_stages=failed_stages,
            executed_stages=list(worker.executed) if in_process else None,
            key_inputs=key_inputs, warnings=notes + guard.warnings,
            logs={sid: str(log_path(log_dir, plan.stages[sid]).relative_to(run_dir))
                  for sid in failed_stages if sid in plan.stages
                  and log_path(log_dir, plan.stages[sid]).is_file()})
        atomic_write_json(run_dir / MANIFEST, manifest.to_json())
        return manifest

    write_manifest("running")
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
                log = log_path(log_dir, stage)
                if log.is_file() and "log: " not in error:  # an executor that lost the path
                    error = f"{error}; log: {log}"
                failed_stages[stage.id] = error
                console.print(f"[red]failed[/red] {escape(stage.label)}: {escape(error)}",
                              highlight=False, soft_wrap=True)
                if debug and log.is_file():
                    console.print(log.read_text(errors="replace"), markup=False,
                                  highlight=False)
            bar.advance(overall)
            for cell in cells_of.get(stage.id, []):
                doc = _result_doc(plan, cell, cache, worker, cell_error(cell), run_dir)
                write_result(run_dir, doc)
                statuses[cell.name] = doc.status

        def started(stage: Stage) -> None:  # in-process only: show which stage runs now
            bar.update(overall, description=f"[{stage.kind}] {stage.label}")

        guard.notify = lambda line: console.print(line, markup=False, highlight=False,
                                                  soft_wrap=True)
        guard.on_start = started if in_process else None
        try:
            failed = ex.run(stages, guard, on_done=on_done)
        except KeyboardInterrupt:  # Ctrl-C, or SIGTERM (Slurm's time limit): a rerun resumes
            write_manifest("interrupted")
            raise
    failed_stages.update(failed)
    for cell in plan.cells:  # cells whose score stage never ran (upstream failure)
        if cell.name not in statuses:
            doc = _result_doc(plan, cell, cache, worker, cell_error(cell) or "not run")
            write_result(run_dir, doc)
            statuses[cell.name] = doc.status
    manifest = write_manifest("finished")
    _print_summary(plan, cache, statuses, console)
    for line in notes + guard.warnings:
        console.print(f"[yellow]warning:[/yellow] {escape(line)}", highlight=False,
                      soft_wrap=True)
    for sid, log in manifest.logs.items():
        console.print(f"[red]failed[/red] {escape(plan.stages[sid].label)}: traceback in "
                      f"{escape(str(run_dir / log))}", highlight=False, soft_wrap=True)
    n_bad = sum(1 for s in statuses.values() if s != "ok")
    console.print(f"{len(statuses) - n_bad} of {len(statuses)} cells ok; results in {run_dir}"
                  f" ({time.perf_counter() - t0:.1f} s)", highlight=False)
    return 1 if n_bad else 0


def _first_missing(path: Path) -> Path | None:
    """The outermost folder of ``path`` that does not exist yet (``None``: it exists)."""
    path = Path(path).absolute()
    if path.exists():
        return None
    while not path.parent.exists():
        path = path.parent
    return path


def _remove_empty(folder: Path, top: Path) -> None:
    """Remove ``folder`` and its parents up to ``top`` while they are empty (a run refused
    before its first write leaves no folder behind)."""
    folder, top = Path(folder).absolute(), Path(top).absolute()
    while True:
        try:
            folder.rmdir()
        except OSError:
            return
        if folder == top or top not in folder.parents:
            return
        folder = folder.parent


def earlier_cells(run_dir: Path, plan: Plan) -> list[dict[str, Any]]:
    """The cells an earlier run's manifest in ``run_dir`` lists that ``plan`` does not (a
    ``--only`` run keeps them); none when there is no readable manifest."""
    import json

    try:
        doc = json.loads((run_dir / MANIFEST).read_bytes())
        cells = [c for c in doc["cells"] if isinstance(c, dict)
                 and isinstance(c.get("name"), str) and isinstance(c.get("result"), str)]
    except (OSError, ValueError, KeyError, TypeError):
        return []
    mine = {c.name for c in plan.cells}
    return [c for c in cells if c["name"] not in mine]


def check_executor_options(name: str, options: dict[str, Any]) -> None:
    """``--executor-option`` typos fail before any work, like the suite's own options."""
    from gesturebench.errors import GestureBenchError
    from gesturebench.options import option_problems

    entry = registry("executors").get(name)
    problems = option_problems(entry.options_model(), options, f"executor {name!r}",
                               entry.plugin)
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
