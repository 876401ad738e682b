"""``gesturebench validate SUITE``: schema and every plugin name, exit 0 or 2."""

from __future__ import annotations

import argparse

from gesturebench.console import make_console
from gesturebench.errors import GestureBenchError
from gesturebench.suite import Suite, load_suite


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("validate", help="check a suite file without running it")
    p.add_argument("suite", help="suite YAML file")
    p.set_defaults(func=run)


def check_tasks(suite: Suite) -> None:
    """Every task an experiment names is one of its dataset's (a typo fails here, at its
    line, with the closest name, not later in ``run``). The dataset's declared catalogue
    answers without reading the data; without one, the data is opened where it is present."""
    from gesturebench.plugins import did_you_mean, registry
    from gesturebench.stages.plan import open_dataset
    from gesturebench.stages.specs import DatasetRef
    from gesturebench.suite import open_catalogue

    known: dict[str, list[str] | None] = {}
    for ei, exp in suite.experiments():
        if not exp.tasks:
            continue
        dcfg = exp.dataset or suite.config.dataset
        key = dcfg.model_dump_json()
        if key not in known:
            ref = DatasetRef.of(dcfg)
            options = ref.plugin_options()
            try:
                if registry("datasets").get(dcfg.name).catalogue is not None:
                    tasks = list(open_catalogue(dcfg.name, options).tasks)
                else:
                    tasks = list(open_dataset(ref, allow_catalogue=False)[0].tasks)
            except GestureBenchError:
                tasks = None  # no data here to ask: `run` checks the tasks
            known[key] = tasks
        tasks = known[key]
        for j, task in enumerate(exp.tasks):
            if tasks is not None and task not in tasks:
                raise suite.error(("experiments", ei, "tasks", j),
                                  f"unknown task {task!r}{did_you_mean(task, tasks)}; the "
                                  f"dataset {dcfg.name!r} has {', '.join(tasks)}")


def run(args: argparse.Namespace) -> int:
    suite = load_suite(args.suite, strict_env=False)
    check_tasks(suite)
    console = make_console(highlight=False)
    n = len(suite.config.experiments)
    console.print(f"{args.suite}: ok ({n} experiment{'s' if n != 1 else ''})", markup=False)
    for var, line in suite.unresolved_env:
        console.print(f"note: ${{{var}}} is not set ({args.suite}:{line}); "
                      "`run` will need it", markup=False)
    return 0
