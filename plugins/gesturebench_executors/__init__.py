"""Built-in executors: ``local`` (in this process) and ``slurm`` (submitit jobs)."""

from __future__ import annotations

from typing import Any

from gesturebench.hookspecs import hookimpl


@hookimpl
def gesturebench_register_executors(register: Any) -> None:
    register("local", "gesturebench_executors.local:LocalExecutor",
             options="gesturebench_executors.options:LocalOptions",
             capabilities=("in-process", "default"),
             summary="run every stage in this process, in dependency order")
    register("slurm", "gesturebench_executors.slurm:SlurmExecutor",
             options="gesturebench_executors.options:SlurmOptions",
             summary="submit stages as Slurm jobs through submitit (pip install gesturebench[slurm])")
