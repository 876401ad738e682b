"""The options of the built-in executors, declared for validation (no submitit here)."""

from __future__ import annotations

from typing import Any

from pydantic import Field

from gesturebench.options import PluginOptions


class LocalOptions(PluginOptions):
    """The local executor takes no options."""


class SlurmOptions(PluginOptions):
    folder: str = Field("slurm-logs", description="where submitit keeps job files and logs")
    cluster: str | None = Field(None, description="submitit cluster: None (auto), local, debug")
    partition: str | None = Field(None, description="Slurm partition")
    gpus: int = Field(1, ge=0, description="GPUs per GPU stage")
    cpus: int = Field(8, ge=1, description="CPUs per task")
    time: int = Field(240, ge=1, description="minutes per job")
    mem: int = Field(64, ge=1, description="GB of memory per job")
    array_parallelism: int = Field(64, ge=1, description="jobs of one array running at once")
    additional: dict[str, Any] | None = Field(None, description="extra sbatch parameters")
    poll: float = Field(5.0, gt=0, description="seconds between looks at the queue (squeue)")
