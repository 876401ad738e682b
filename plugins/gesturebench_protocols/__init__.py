"""Built-in protocols: within-task, zero-shot and cross-task (paper Tables 1–5, 7)."""

from __future__ import annotations

from typing import Any

from gesturebench.hookspecs import hookimpl


@hookimpl
def gesturebench_register_protocols(register: Any) -> None:
    register("within-task", "gesturebench_protocols.protocols:WithinTask",
             options="gesturebench_protocols.options:WithinTaskOptions",
             summary="tune and evaluate on the same task, LOUO folds (or the fixed split)")
    register("zero-shot", "gesturebench_protocols.protocols:ZeroShot",
             options="gesturebench_protocols.options:ZeroShotOptions",
             summary="tune on a gesture subset; the head sees every gesture")
    register("cross-task", "gesturebench_protocols.protocols:CrossTask",
             options="gesturebench_protocols.options:CrossTaskOptions",
             summary="tune on task A, train and test the head on task B, same fold users")
