"""Run stages in this process, in dependency order; a failure skips only its dependents."""

from __future__ import annotations

import traceback
from collections.abc import Callable, Sequence
from typing import Any

from gesturebench.errors import GestureBenchError
from gesturebench.interfaces import Executor


class LocalExecutor(Executor):
    def __init__(self, **options: Any) -> None:
        if options:
            raise GestureBenchError(f"executor 'local' takes no options, got {sorted(options)}")

    def run(self, stages: Sequence[Any], work: Callable[[Any], None],
            on_done: Callable[[Any, str | None], None] | None = None) -> dict[str, str]:
        failed: dict[str, str] = {}
        for stage in stages:  # already in topological order
            bad = [d for d in stage.deps if d in failed]
            if bad:
                failed[stage.id] = f"skipped: upstream stage {bad[0][:12]} failed"
            else:
                try:
                    work(stage)
                except (KeyboardInterrupt, SystemExit):
                    raise
                except GestureBenchError as exc:
                    failed[stage.id] = str(exc)
                except Exception as exc:  # a failing cell must not stop the suite
                    last = traceback.format_exception_only(type(exc), exc)[-1].strip()
                    failed[stage.id] = f"{last} ({stage.label})"
            if on_done is not None:
                on_done(stage, failed.get(stage.id))
        return failed
