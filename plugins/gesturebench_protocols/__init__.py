"""Built-in protocols (within-task, zero-shot, cross-task) and the paper's table layouts.

The layouts (``paper``: Tables 1–5 and 7, with the published numbers beside a run's through
``report --reference paper``) live here because they report these protocols' experiments.
"""

from __future__ import annotations

from typing import Any

from gesturebench.hookspecs import hookimpl


@hookimpl
def gesturebench_register_protocols(register: Any) -> None:
    register("within-task", "gesturebench_protocols.protocols:WithinTask",
             options="gesturebench_protocols.options:WithinTaskOptions",
             capabilities=("default",),  # the kit's tiny suites use it
             summary="tune and evaluate on the same task, LOUO folds (or the fixed split)")
    register("zero-shot", "gesturebench_protocols.protocols:ZeroShot",
             options="gesturebench_protocols.options:ZeroShotOptions",
             summary="tune on a gesture subset; the head sees every gesture")
    register("cross-task", "gesturebench_protocols.protocols:CrossTask",
             options="gesturebench_protocols.options:CrossTaskOptions",
             summary="tune on task A, train and test the head on task B, same fold users")


@hookimpl
def gesturebench_register_tables(register: Any) -> None:
    register("paper", "gesturebench_protocols.tables:PaperTables",
             summary="Rao et al.: Tables 1-5 and 7 (table: 1..7), and their published numbers")
