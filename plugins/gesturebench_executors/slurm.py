"""Stages as Slurm jobs through submitit.

Stages of one dependency level form one job array. On a real cluster every level is submitted
at once, each job depending (``afterok``) on the jobs of its inputs; with submitit's ``local``
and ``debug`` clusters (used in tests) levels are run one after another instead, since those
clusters know no dependencies.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from gesturebench.errors import GestureBenchError
from gesturebench.interfaces import Executor


def _levels(stages: Sequence[Any]) -> list[list[Any]]:
    depth: dict[str, int] = {}
    for s in stages:  # topological order
        depth[s.id] = 1 + max((depth[d] for d in s.deps if d in depth), default=-1)
    out: list[list[Any]] = [[] for _ in range(max(depth.values(), default=-1) + 1)]
    for s in stages:
        out[depth[s.id]].append(s)
    return out


class SlurmExecutor(Executor):
    def __init__(self, folder: str = "slurm-logs", cluster: str | None = None,
                 partition: str | None = None, gpus: int = 1, cpus: int = 8,
                 time: int = 240, mem: int = 64, array_parallelism: int = 64,
                 additional: dict[str, Any] | None = None) -> None:
        try:
            import submitit
        except ImportError:
            raise GestureBenchError("the slurm executor needs submitit: "
                                    "pip install gesturebench[slurm]") from None
        self.submitit = submitit
        self.folder = Path(folder)
        self.cluster = cluster
        self.params = {"timeout_min": int(time), "mem_gb": int(mem), "cpus_per_task": int(cpus),
                       "slurm_array_parallelism": int(array_parallelism)}
        self.gpus = int(gpus)
        self.partition = partition
        self.additional = dict(additional or {})

    def _executor(self, gpu: bool, deps: list[str]) -> Any:
        ex = self.submitit.AutoExecutor(folder=self.folder, cluster=self.cluster)
        params: dict[str, Any] = dict(self.params, name="gesturebench")
        if ex.cluster == "slurm":
            params["gpus_per_node"] = self.gpus if gpu else 0
            if self.partition:
                params["slurm_partition"] = self.partition
            extra = dict(self.additional)
            if deps:
                extra["dependency"] = "afterok:" + ":".join(deps)
            if extra:
                params["slurm_additional_parameters"] = extra
        else:
            params = {"timeout_min": params["timeout_min"]}
        ex.update_parameters(**params)
        return ex

    def run(self, stages: Sequence[Any], work: Callable[[Any], None],
            on_done: Callable[[Any, str | None], None] | None = None) -> dict[str, str]:
        failed: dict[str, str] = {}
        job_of: dict[str, Any] = {}
        real = self.submitit.AutoExecutor(folder=self.folder, cluster=self.cluster).cluster \
            == "slurm"
        for level in _levels(stages):
            runnable = [s for s in level if not any(d in failed for d in s.deps)]
            for s in level:
                if s not in runnable:
                    failed[s.id] = "skipped: an upstream stage failed"
            for gpu in (True, False):
                group = [s for s in runnable if s.gpu == gpu]
                if not group:
                    continue
                deps = sorted({job_of[d].job_id for s in group for d in s.deps if d in job_of})
                ex = self._executor(gpu, deps if real else [])
                with ex.batch():
                    jobs = [ex.submit(work, s) for s in group]
                job_of.update({s.id: j for s, j in zip(group, jobs, strict=True)})
            if not real:
                self._wait(runnable, job_of, failed, on_done)
        if real:
            self._wait(list(stages), job_of, failed, on_done)
        return failed

    @staticmethod
    def _wait(stages: Sequence[Any], job_of: dict[str, Any], failed: dict[str, str],
              on_done: Callable[[Any, str | None], None] | None) -> None:
        for s in stages:
            job = job_of.get(s.id)
            if job is None:
                continue
            try:
                job.result()
            except Exception as exc:
                lines = [ln for ln in str(exc).strip().splitlines() if ln.strip()]
                failed[s.id] = f"job {job.job_id}: {lines[-1] if lines else exc}"
            if on_done is not None:
                on_done(s, failed.get(s.id))
