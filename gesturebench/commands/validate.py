"""``gesturebench validate SUITE``: schema, every plugin name, tasks and folds, and each
condition as its protocol plans it on a catalogue; exit 0 or 2."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from gesturebench.console import make_console
from gesturebench.errors import GestureBenchError
from gesturebench.suite.model import DatasetConfig, Suite, load_suite


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("validate", help="check a suite file without running it")
    p.add_argument("suite", help="suite YAML file")
    p.set_defaults(func=run)


class _Datasets:
    """Each dataset of the suite opened once, without generating or reading data where it
    declares a catalogue; ``None`` where nothing can answer here (``run`` checks it)."""

    def __init__(self) -> None:
        self._opened: dict[str, tuple[Any, bool]] = {}  # dataset, whether data was read

    def open(self, dcfg: DatasetConfig) -> tuple[Any, bool]:
        from gesturebench.plugins import registry
        from gesturebench.stages.plan import open_dataset
        from gesturebench.stages.specs import DatasetRef
        from gesturebench.suite.model import open_catalogue

        key = dcfg.model_dump_json()
        if key not in self._opened:
            ref = DatasetRef.of(dcfg)
            try:
                if registry("datasets").get(dcfg.name).catalogue is not None:
                    self._opened[key] = (open_catalogue(dcfg.name, ref.plugin_options()), False)
                else:
                    self._opened[key] = (open_dataset(ref, allow_catalogue=False)[0], True)
            except GestureBenchError:
                self._opened[key] = (None, False)
        return self._opened[key]


def check_tasks(suite: Suite, datasets: _Datasets | None = None) -> None:
    """Every task and fold an experiment names is one of its dataset's (a typo fails here, at
    its line, with the closest name, not later in ``run``). The dataset's declared catalogue
    answers without reading the data (its folds were checked with the schema); without one,
    the data is opened where it is present."""
    from gesturebench.plugins import did_you_mean, registry

    datasets = datasets or _Datasets()
    for ei, exp in suite.experiments():
        folds = exp.folds if exp.folds is not None else suite.config.folds
        if not exp.tasks and folds == "all":
            continue
        dataset, read = datasets.open(exp.dataset or suite.config.dataset)
        if dataset is None:
            continue
        tasks = list(dataset.tasks)
        for j, task in enumerate(exp.tasks or ()):
            if task not in tasks:
                name = (exp.dataset or suite.config.dataset).name
                raise suite.error(("experiments", ei, "tasks", j),
                                  f"unknown task {task!r}{did_you_mean(task, tasks)}; the "
                                  f"dataset {name!r} has {', '.join(tasks)}")
        if read and folds != "all":
            protocol = registry("protocols").create(exp.protocol)
            known = sorted({name for t in exp.tasks or tasks
                            for name in protocol.fold_names(dataset, t)})
            at = ("experiments", ei, "folds") if exp.folds is not None else ("folds",)
            for j, name in enumerate(folds):
                if name not in known:
                    raise suite.error(at + (j,), f"unknown fold {name!r}"
                                      f"{did_you_mean(name, known)}; known: {', '.join(known)}")


def check_protocol_plans(suite: Suite, datasets: _Datasets) -> None:
    """Each condition of each experiment planned by its protocol, as ``run`` plans it, on a
    dataset that answers without its data (a catalogue): no encoder is built. A subset of
    gestures the dataset cannot have, or a tuning task it lacks, fails here at the
    experiment's line."""
    from gesturebench.plugins import registry
    from gesturebench.stages.plan import protocol_options
    from gesturebench.suite.model import (
        combine_parts,
        condition_options,
        encoder_entries,
        grid_points,
    )

    for ei, exp in suite.experiments():
        dcfg = exp.dataset or suite.config.dataset
        if registry("datasets").get(dcfg.name).catalogue is None:
            continue  # its data is read only where the suite names tasks or folds
        dataset, _ = datasets.open(dcfg)
        if dataset is None:
            continue
        folds_spec = exp.folds if exp.folds is not None else suite.config.folds
        folds = None if folds_spec == "all" else list(folds_spec)
        tasks = exp.tasks or list(dataset.tasks)
        protocol = registry("protocols").create(exp.protocol)
        model = registry("protocols").get(exp.protocol).options_model()
        encoders = registry("encoders")
        for point in grid_points(exp):
            for entry in encoder_entries(exp):
                parts = combine_parts(entry) if entry.combine is not None else [entry]
                tunes = any(encoders.get(p.name).tuning_mode(p.options) != "none"
                            for p in parts)
                try:
                    options = protocol_options(model, condition_options(point, entry))
                    protocol.plan(dataset, tasks=tasks, folds=folds, tunes=tunes,
                                  options=options)
                except GestureBenchError as exc:
                    raise suite.error(("experiments", ei), str(exc)) from None


def missing_weights(suite: Suite) -> list[tuple[str, str, str]]:
    """``(file, what, file:line)`` for each weights file that the suite's encoders declare
    and this machine lacks, each once: not an error (weights may be put in place before
    ``run``, or the suite run elsewhere), but worth saying before ``run`` stops on it."""
    from gesturebench.plugins import registry
    from gesturebench.suite.model import combine_parts, encoder_entries

    found: dict[str, tuple[str, str, str]] = {}
    for ei, exp in suite.experiments():
        for j, entry in enumerate(encoder_entries(exp)):
            at = ("experiments", ei, "encoders", j)
            parts = ([(at + ("combine", k), p) for k, p in enumerate(combine_parts(entry))]
                     if entry.combine is not None else [(at, entry)])
            for where, part in parts:
                try:
                    files = registry("encoders").get(part.name).needed_files(part.options)
                except GestureBenchError:
                    continue  # its plugin's own problem; the schema check has spoken
                for path, what in files:
                    if not Path(path).expanduser().is_file():
                        found.setdefault(path, (path, what, suite.where(where + ("weights",))))
    return list(found.values())


def run(args: argparse.Namespace) -> int:
    suite = load_suite(args.suite, strict_env=False)
    datasets = _Datasets()
    check_tasks(suite, datasets)
    check_protocol_plans(suite, datasets)
    console = make_console(highlight=False)
    n = len(suite.config.experiments)
    console.print(f"{args.suite}: ok ({n} experiment{'s' if n != 1 else ''})", markup=False)
    for var, line in suite.unresolved_env:
        console.print(f"note: ${{{var}}} is not set ({args.suite}:{line}); "
                      "`run` will need it", markup=False)
    for path, what, where in missing_weights(suite):
        console.print(f"note: {what}: {path} is not on this machine ({where}); `run` will "
                      "need it", markup=False)
    return 0
