"""Faults around stages: what a run checks before any work, and how each stage is run.

A benchmark run takes days, so a fault must cost at most the stage it hit and say why. Before
any work: the plan must have cells, and every fold the suite names must still have test videos
(a video skipped for a missing transcription is a warning, listed in the run's summary and
manifest). Each stage runs under a lock of its key (two runs on one cache never compute it
twice; a killed holder releases it), its warnings are kept, and when it fails its full
traceback goes to ``RUN_DIR/logs/<stage-key>.log``, which the error line then names.
"""

from __future__ import annotations

import contextlib
import json
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gesturebench import faults
from gesturebench.cache import Cache
from gesturebench.errors import GestureBenchError, GestureBenchWarning
from gesturebench.stages.specs import CACHE_KIND, FitSpec, Plan, ScoreSpec, Stage
from gesturebench.suite import Suite, SuiteError, bf16_requests

LOGS_DIR = "logs"


def log_path(log_dir: Path | str, stage: Stage) -> Path:
    return Path(log_dir) / f"{stage.id}.log"


def stage_plugin(stage: Stage) -> str | None:
    """The plugin a stage runs: its encoder's for tune and extract, its head's otherwise."""
    from gesturebench.plugins import registry

    spec = stage.spec
    kind, name = (("heads", spec.head.name) if isinstance(spec, (FitSpec, ScoreSpec))
                  else ("encoders", spec.encoder.name))
    try:
        return registry(kind).get(name).plugin
    except Exception:  # noqa: BLE001 - naming the plugin must not raise
        return None


@dataclass
class StageGuard:
    """What an executor calls for each stage: ``work(stage)`` under the stage key's lock,
    with its warnings kept and, on failure, its traceback logged. Picklable (paths, flags and
    the picklable ``work``) for executors that run stages in other processes."""

    work: Callable[[Stage], Any]
    cache_root: str
    log_dir: str
    #: called with a line for the user (a warning, waiting for a lock); in-process only
    notify: Callable[[str], None] | None = field(default=None, repr=False)
    #: called with each stage as it starts (the progress bar shows it); in-process only
    on_start: Callable[[Stage], None] | None = field(default=None, repr=False)
    warnings: list[str] = field(default_factory=list, repr=False)

    def __getstate__(self) -> dict[str, Any]:
        return {"work": self.work, "cache_root": self.cache_root, "log_dir": self.log_dir,
                "notify": None, "on_start": None, "warnings": []}

    def _say(self, line: str) -> None:
        if self.notify is not None:
            self.notify(line)
        else:
            print(line, flush=True)  # a job's own output (Slurm): its log file

    def is_done(self, stage: Stage) -> bool:
        """Already computed: an out-of-process executor need not start a job for it."""
        return Cache(self.cache_root).exists(CACHE_KIND[stage.kind], stage.id)

    def __call__(self, stage: Stage) -> Any:
        if self.on_start is not None:
            self.on_start(stage)
        log = log_path(self.log_dir, stage)
        cache = Cache(self.cache_root)
        caught: list[warnings.WarningMessage] = []
        try:
            def waiting(path: Path) -> None:
                self._say(f"waiting: another process is computing {stage.label} ({path})")

            with cache.lock(CACHE_KIND[stage.kind], stage.id, on_wait=waiting), \
                    warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always", GestureBenchWarning)
                result = self.work(stage)
        except KeyboardInterrupt:
            raise
        except SystemExit as exc:  # stage code that calls sys.exit() must not end the run
            failure = RuntimeError(f"the stage's code called sys.exit({exc.code!r})")
            failure.__cause__ = exc
            self._fail(stage, failure, log, exc.__traceback__)
            raise failure from exc
        except BaseException as exc:
            self._fail(stage, exc, log)
            raise
        finally:
            self._replay(stage, caught)
        with contextlib.suppress(OSError):
            log.unlink(missing_ok=True)  # an old failure's log would be a false story now
        return result

    @staticmethod
    def _fail(stage: Stage, exc: BaseException, log: Path, tb: Any = None) -> None:
        if tb is not None and exc.__traceback__ is None:
            exc = exc.with_traceback(tb)
        faults.mark(exc, plugin=stage_plugin(stage))
        faults.write_log(log, exc, {"stage": stage.label, "kind": stage.kind, "key": stage.id})

    def _replay(self, stage: Stage, caught: list[warnings.WarningMessage]) -> None:
        for w in caught:
            if issubclass(w.category, GestureBenchWarning):
                line = f"{stage.label}: {w.message}"
                self.warnings.append(line)
                self._say(f"warning: {line}")
            else:  # someone else's warning: show it as Python would have
                warnings.showwarning(w.message, w.category, w.filename, w.lineno)


# ---- before any work -------------------------------------------------------------------------


def open_datasets(plan: Plan) -> dict[str, Any]:
    """Every dataset the plan's stages read, opened once (content key of the config → it)."""
    from gesturebench.stages.plan import open_dataset

    return {key: open_dataset(ref, allow_catalogue=not plan.data_available)[0]
            for key, ref in plan.datasets().items()}


def dataset_warnings(datasets: dict[str, Any]) -> list[str]:
    """The datasets' warnings (videos skipped for a missing transcription, ...), each once."""
    seen: dict[str, None] = {}
    for ds in datasets.values():
        with contextlib.suppress(Exception):
            for line in ds.warnings:
                seen.setdefault(str(line), None)
    return list(seen)


def check_precisions(suite: Suite, device: str) -> None:
    """Refuse every explicit ``bf16`` of the suite that ``device`` computes wrongly for its
    work (the self-test of :mod:`gesturebench.bf16check`), all at once, at their file:line:
    a benchmark must never train on corrupted memory, nor find out hours into a run."""
    from gesturebench.device import bf16_correct

    problems = []
    for path, work in bf16_requests(suite):
        verdict = bf16_correct(device, work)
        if not verdict.ok:
            problems.append(str(suite.error(path, f"bf16 refused for {work} on {device}: "
                                            f"{verdict.reason} on this machine; use fp32 or "
                                            "auto (gesturebench doctor shows the self-test)")))
    if problems:
        raise SuiteError("\n".join(problems))


def check_plan(plan: Plan, datasets: Callable[[], dict[str, Any]] | None = None) -> None:
    """Refuse, at the suite's line, a plan with nothing to run: no cells at all, an experiment
    with no cells, or a fold that the suite names with no test video left in one of its
    tasks. ``datasets`` opens the plan's datasets (needed only when folds are named)."""
    suite = plan.suite
    cfg = suite.config
    opened: dict[str, Any] | None = None
    for ei, exp in suite.experiments():
        cells = [c for c in plan.cells if c.doc.get("experiment") == exp.name]
        seeds = exp.seeds if exp.seeds is not None else cfg.seeds
        folds = exp.folds if exp.folds is not None else cfg.folds
        if not cells:
            if not seeds:
                why = "no seeds"
            elif not folds:
                why = "no folds"
            else:
                notes = [n for n in plan.notes if n.startswith(f"{exp.name}:")]
                why = notes[0].split(": ", 1)[1] if notes else \
                    f"protocol {exp.protocol!r} finds no fold to evaluate"
            at = ("experiments", ei, "seeds") if not seeds and exp.seeds is not None else \
                ("experiments", ei)
            raise suite.error(at, f"experiment {exp.name!r} plans no cells: {why}; "
                                  "nothing would run")
        if folds == "all" or not plan.data_available:
            continue
        if opened is None:
            opened = datasets() if datasets is not None else open_datasets(plan)
        tasks = list(exp.tasks or _tasks_of(opened, exp, cfg) or
                     sorted({c.doc["task"] for c in cells}))
        for task in tasks:
            have = {c.doc.get("fold") for c in cells if c.doc.get("task") == task}
            for j, name in enumerate(folds):
                if name in have:
                    continue
                at = ("experiments", ei, "folds", j) if exp.folds is not None else ("folds", j)
                hints = [w for w in dataset_warnings(opened) if task in w][:3]
                hint = f" ({'; '.join(hints)})" if hints else ""
                raise suite.error(at, f"fold {name!r} has no test video of {task} left in "
                                      f"experiment {exp.name!r}{hint}; nothing would score it")


    if not plan.cells:
        raise suite.error(("experiments",), "the suite plans no cells; nothing would run")


def _tasks_of(opened: dict[str, Any], exp: Any, cfg: Any) -> tuple[str, ...]:
    from gesturebench.cache import content_key

    dcfg = exp.dataset or cfg.dataset
    ds = opened.get(content_key(dcfg.model_dump()))
    return tuple(ds.tasks) if ds is not None else ()


#: the file a data generator leaves in the folders it writes (its root, each task folder)
GENERATED_MARKER = "synthetic.json"


def _marked(folder: Path) -> bool:
    try:
        doc = json.loads((folder / GENERATED_MARKER).read_text())
    except (OSError, ValueError):
        return False
    return isinstance(doc, dict) and "params" in doc


def is_generated(dataset: Any) -> bool:
    """Whether results on ``dataset`` must be marked synthetic: it says so, or a generator's
    marker lies in its root or beside its videos (up to three folders up), whichever loader
    read them."""
    if dataset.synthetic:
        return True
    folders: set[Path] = set()
    root = dataset.root
    if isinstance(root, (str, Path)):
        folders.add(Path(root))
    with contextlib.suppress(Exception):
        for video in dataset.videos():
            folders.update(Path(video.path).parents[:4])
    return any(_marked(f) for f in folders)


def check_result_paths(plan: Plan, run_dir: Path) -> None:
    """Two cells must never share a result file (one would silently overwrite the other)."""
    from gesturebench.results import result_path

    seen: dict[Path, str] = {}
    for cell in plan.cells:
        path = result_path(run_dir, cell.doc)
        if path in seen and seen[path] != cell.name:
            raise GestureBenchError(f"{plan.suite.path}: cells {seen[path]!r} and {cell.name!r} "
                                    f"would both write {path}; give their encoders distinct "
                                    "labels")
        seen[path] = cell.name


def check_result_dirs(plan: Plan, run_dir: Path) -> None:
    """Every cell's result folder is made and written to now, before any work: a read-only
    folder in a reused run folder must not surface only when the first result is written."""
    from gesturebench.faults import check_writable
    from gesturebench.results import MANIFEST, result_path

    files = [result_path(run_dir, c.doc) for c in plan.cells] + [Path(run_dir) / MANIFEST]
    for folder in dict.fromkeys(f.parent for f in files):
        check_writable(folder, "out folder")
    for file in files:  # a folder where a file goes would fail the write at the very end
        if file.is_dir():
            raise GestureBenchError(f"{file} is a folder; the run writes a file there")


__all__ = ["LOGS_DIR", "StageGuard", "check_plan", "check_result_dirs", "check_result_paths", "dataset_warnings",
           "log_path", "open_datasets", "stage_plugin"]
