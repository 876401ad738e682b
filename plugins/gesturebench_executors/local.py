"""Run stages in this process, in dependency order; a failure skips only its dependents.

A failure keeps its story: the one-line error names the exception, the plugin and the line
that raised it, and the log that holds the full traceback (the runner writes
``RUN_DIR/logs/<stage-key>.log``; called without the runner, this executor keeps the traceback
in a log of its own).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from gesturebench import faults
from gesturebench.errors import GestureBenchError
from gesturebench.interfaces import Executor, StageRef, Work


class LocalExecutor(Executor):
    def __init__(self, **options: Any) -> None:
        if options:
            raise GestureBenchError(f"executor 'local' takes no options, got {sorted(options)}")

    def run(self, stages: Sequence[StageRef], work: Work,
            on_done: Callable[[StageRef, str | None], None] | None = None) -> dict[str, str]:
        failed: dict[str, str] = {}
        for stage in stages:  # already in topological order
            bad = [d for d in stage.deps if d in failed]
            if bad:
                failed[stage.id] = f"skipped: upstream stage {bad[0][:12]} failed"
            else:
                try:
                    work(stage)
                except KeyboardInterrupt:
                    raise
                except (Exception, SystemExit) as exc:  # a failing cell must not stop the suite
                    if faults.log_of(exc) is None and not isinstance(exc, GestureBenchError):
                        faults.log_exception(exc, header={"stage": stage.label})
                    failed[stage.id] = faults.one_line(exc)
            if on_done is not None:
                on_done(stage, failed.get(stage.id))
        return failed
