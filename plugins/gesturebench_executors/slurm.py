"""Stages as Slurm jobs through submitit.

On a real cluster every stage is submitted at once. Stages of one dependency level that need
the same inputs (and the same kind of node) form one job array, and each job depends
(``afterok``) on the jobs of its direct inputs only (an input of an input is implied). A stage
whose output is already cached gets no job. Jobs are watched with ``squeue`` (no accounting
database needed); one that fails, or that ends without a result (``scancel``, time limit,
node failure), fails its stage, and the jobs of the stages downstream of it are cancelled, so
nothing waits forever on a dependency that can never be met. Every submission is recorded, one
JSON line per stage, in ``<folder>/gesturebench-jobs.jsonl``. With submitit's ``local`` and
``debug`` clusters (tests) the levels run one after another instead: those know no
dependencies.
"""

from __future__ import annotations

import getpass
import json
import subprocess
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from gesturebench.errors import GestureBenchError
from gesturebench.interfaces import Executor, StageRef, Work

JOBS_FILE = "gesturebench-jobs.jsonl"
#: seconds a job may be gone from the queue before its missing result counts as a failure
#: (a shared filesystem can show the result file late)
RESULT_GRACE_S = 20.0
#: seconds ``squeue`` may fail in a row before the jobs still out are given up (failed)
SILENCE_S = 600.0


def _levels(stages: Sequence[Any]) -> list[list[Any]]:
    depth: dict[str, int] = {}
    for s in stages:  # topological order
        depth[s.id] = 1 + max((depth[d] for d in s.deps if d in depth), default=-1)
    out: list[list[Any]] = [[] for _ in range(max(depth.values(), default=-1) + 1)]
    for s in stages:
        out[depth[s.id]].append(s)
    return out


def direct_deps(stages: Sequence[Any]) -> dict[str, tuple[str, ...]]:
    """Each stage's inputs minus those already upstream of another of its inputs: the jobs it
    must wait for (``afterok`` on a job implies everything that job waited for)."""
    known = {s.id for s in stages}
    above: dict[str, set[str]] = {}
    out: dict[str, tuple[str, ...]] = {}
    for s in stages:  # topological order
        deps = [d for d in dict.fromkeys(s.deps) if d in known]
        implied = set().union(*(above[d] for d in deps)) if deps else set()
        out[s.id] = tuple(d for d in deps if d not in implied)
        above[s.id] = implied | set(deps)
    return out


def job_arrays(stages: Sequence[Any]) -> list[list[Any]]:
    """The job arrays a real cluster gets, in submission order: the stages of one level with
    the same direct inputs and the same kind of node (GPU or not)."""
    deps = direct_deps(stages)
    arrays: list[list[Any]] = []
    for level in _levels(stages):
        groups: dict[tuple[bool, tuple[str, ...]], list[Any]] = {}
        for s in level:
            groups.setdefault((bool(s.gpu), tuple(sorted(deps[s.id]))), []).append(s)
        arrays += list(groups.values())
    return arrays


def downstream(stages: Sequence[Any], root: str) -> list[str]:
    """Every stage that needs ``root``'s output, directly or not (topological order)."""
    hit = {root}
    out = []
    for s in stages:
        if any(d in hit for d in s.deps):
            hit.add(s.id)
            out.append(s.id)
    return out


def _task_in(spec: str, task: str) -> bool:
    """Whether array task ``task`` is in an ``ArrayTaskId`` field (``3``, ``0-4``, ``1,3-5%2``)."""
    for part in spec.split("%")[0].split(","):
        lo, _, hi = part.partition("-")
        if lo.isdigit() and (int(lo) <= int(task) <= int(hi or lo)):
            return True
    return False


def scontrol_record(job_id: str) -> dict[str, str] | None:
    """``scontrol show job`` of one job or array task as a dict (None if Slurm no longer
    knows it). Tasks of an array that never started share one record with a range."""
    main, _, task = job_id.partition("_")
    for ask in ([job_id, main] if task else [job_id]):
        try:
            out = subprocess.run(["scontrol", "-o", "show", "job", ask], capture_output=True,
                                 text=True, timeout=60)
        except (OSError, subprocess.SubprocessError):
            return None
        if out.returncode != 0:
            continue
        records = [dict(part.split("=", 1) for part in line.split() if "=" in part)
                   for line in out.stdout.splitlines() if line.strip()]
        for record in records:
            if not task or ask == job_id or _task_in(record.get("ArrayTaskId", ""), task):
                return record
        if len(records) == 1 and records[0].get("ArrayJobId") == main:
            return records[0]  # an array cancelled before it started: one record for all
    return None


def _one_line(exc: BaseException) -> str:
    """The line that says what went wrong: for a job that raised, the last line of its
    traceback, which submitit's message wraps between dashed lines (log paths follow)."""
    text = str(exc).strip()
    parts = [p for p in text.split("-" * 22) if p.strip()]
    if len(parts) >= 2 and "trace" in parts[0]:
        text = parts[1]
    lines = [ln.strip() for ln in text.splitlines() if ln.strip() and set(ln.strip()) != {"-"}]
    return lines[-1] if lines else type(exc).__name__


class SlurmExecutor(Executor):
    def __init__(self, folder: str = "slurm-logs", cluster: str | None = None,
                 partition: str | None = None, gpus: int = 1, cpus: int = 8,
                 time: int = 240, mem: int = 64, array_parallelism: int = 64,
                 additional: dict[str, Any] | None = None, poll: float = 5.0) -> None:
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
        self.poll = float(poll)

    def config(self) -> dict[str, Any]:
        return {"cluster": self.cluster, "partition": self.partition, "gpus": self.gpus,
                **self.params}

    def planned_device(self, requested: str) -> str | None:
        """On a cluster the GPU stages run on nodes given ``gpus`` GPUs each: ``auto`` is
        ``cuda`` there when ``gpus`` > 0, else ``cpu``, whatever the submitting host has.
        submitit's ``local`` and ``debug`` clusters run here (``None``: resolved here)."""
        real = self.cluster == "slurm" if self.cluster is not None else \
            self.submitit.AutoExecutor(folder=self.folder).cluster == "slurm"
        if not real:
            return None
        if requested == "auto":
            return "cuda" if self.gpus else "cpu"
        return requested

    def _executor(self, gpu: bool, deps: list[str]) -> Any:
        ex = self.submitit.AutoExecutor(folder=self.folder, cluster=self.cluster)
        params: dict[str, Any] = dict(self.params, name="gesturebench")
        if ex.cluster == "slurm":
            if gpu and self.gpus:
                params["gpus_per_node"] = self.gpus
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

    def run(self, stages: Sequence[StageRef], work: Work,
            on_done: Callable[[StageRef, str | None], None] | None = None) -> dict[str, str]:
        stages = list(stages)
        real = self.submitit.AutoExecutor(folder=self.folder, cluster=self.cluster).cluster \
            == "slurm"
        if not real:
            return self._run_in_levels(stages, work, on_done)
        return self._run_on_cluster(stages, work, on_done)

    # ---- a real cluster ------------------------------------------------------------------

    def _run_on_cluster(self, stages: list[Any], work: Work,
                        on_done: Callable[[Any, str | None], None] | None) -> dict[str, str]:
        failed: dict[str, str] = {}
        by_id = {s.id: s for s in stages}
        cached = [s for s in stages if work.is_done(s)]  # a stage already computed needs no job
        for s in cached:
            if on_done is not None:
                on_done(s, None)
        todo = [s for s in stages if s not in cached]
        deps = direct_deps(todo)
        job_of: dict[str, Any] = {}
        self.folder.mkdir(parents=True, exist_ok=True)
        with open(self.folder / JOBS_FILE, "a", encoding="utf-8") as record:
            for group in job_arrays(todo):
                after = sorted({job_of[d].job_id for s in group for d in deps[s.id]})
                ex = self._executor(bool(group[0].gpu), after)
                with ex.batch():
                    jobs = [ex.submit(work, s) for s in group]
                array = jobs[0].job_id.split("_")[0]
                for s, job in zip(group, jobs, strict=True):
                    job_of[s.id] = job
                    record.write(json.dumps({
                        "stage": s.id, "kind": s.kind, "label": s.label, "job": job.job_id,
                        "array": array, "array_size": len(group),
                        "dependency": ("afterok:" + ":".join(after)) if after else None,
                        "inputs": list(deps[s.id]), "submitted": time.time()}) + "\n")
                record.flush()
        self._watch(todo, job_of, failed, by_id, on_done)
        return failed

    def _queued(self) -> set[str] | str:
        """Job ids (array tasks one by one) that Slurm still has pending or running, or why
        ``squeue`` did not say."""
        try:
            out = subprocess.run(["squeue", "-h", "-r", "-u", getpass.getuser(), "-o", "%i"],
                                 capture_output=True, text=True, timeout=60)
        except (OSError, subprocess.SubprocessError) as exc:
            return f"squeue: {exc}"
        if out.returncode != 0:  # the controller may be busy: ask again later
            lines = [ln for ln in out.stderr.splitlines() if ln.strip()]
            return lines[-1].strip() if lines else f"squeue exited with {out.returncode}"
        return {line.strip() for line in out.stdout.splitlines() if line.strip()}

    @staticmethod
    def _final_state(job_id: str) -> str:
        """How a job that left the queue ended, from ``scontrol`` (or ``sacct``)."""
        record = scontrol_record(job_id)
        if record and "JobState" in record:
            return record["JobState"]
        try:
            out = subprocess.run(["sacct", "-n", "-X", "-P", "-o", "State", "-j", job_id],
                                 capture_output=True, text=True, timeout=60)
            if out.returncode == 0 and out.stdout.split():
                return out.stdout.split()[0]
        except (OSError, subprocess.SubprocessError):
            pass
        return "UNKNOWN"

    def _cancel(self, job_ids: list[str]) -> None:
        if job_ids:
            subprocess.run(["scancel", *job_ids], capture_output=True, timeout=60, check=False)

    def _watch(self, stages: list[Any], job_of: dict[str, Any], failed: dict[str, str],
               by_id: dict[str, Any], on_done: Callable[[Any, str | None], None] | None) -> None:
        waiting = {s.id: job_of[s.id] for s in stages if s.id in job_of}
        gone_since: dict[str, float] = {}
        silent_since: float | None = None
        while waiting:
            queued = self._queued()
            if isinstance(queued, str):
                silent_since = silent_since or time.monotonic()
                if time.monotonic() - silent_since > SILENCE_S:
                    self._give_up(waiting, failed, by_id, on_done, queued)
                    return
                queued = None
            else:
                silent_since = None
            for sid, job in list(waiting.items()):
                if sid not in waiting:
                    continue  # cancelled below, with an upstream failure
                error: str | None
                if job.paths.result_pickle.exists():
                    try:
                        job.result()
                        error = None
                    except Exception as exc:  # the stage raised: the job's traceback
                        error = f"job {job.job_id}: {_one_line(exc)}"
                elif queued is None or job.job_id in queued:
                    continue
                else:
                    first = gone_since.setdefault(sid, time.monotonic())
                    if time.monotonic() - first < RESULT_GRACE_S:
                        continue
                    error = (f"job {job.job_id} ended {self._final_state(job.job_id)} without a "
                             f"result (log: {job.paths.stderr})")
                del waiting[sid]
                if error:
                    failed[sid] = error
                if on_done is not None:
                    on_done(by_id[sid], error)
                if error:
                    self._skip_downstream(stages, sid, waiting, failed, by_id, on_done)
            if waiting:
                time.sleep(self.poll)

    def _give_up(self, waiting: dict[str, Any], failed: dict[str, str], by_id: dict[str, Any],
                 on_done: Callable[[Any, str | None], None] | None, why: str) -> None:
        """Slurm has not answered for :data:`SILENCE_S`: the stages still out fail (a rerun
        resumes; jobs that do finish meanwhile leave their results in the cache)."""
        for sid, job in list(waiting.items()):
            del waiting[sid]
            failed[sid] = (f"job {job.job_id}: Slurm did not answer for {SILENCE_S:.0f} s "
                           f"({why})")
            if on_done is not None:
                on_done(by_id[sid], failed[sid])

    def _skip_downstream(self, stages: list[Any], sid: str, waiting: dict[str, Any],
                         failed: dict[str, str], by_id: dict[str, Any],
                         on_done: Callable[[Any, str | None], None] | None) -> None:
        """Cancel the jobs of everything downstream of a failed stage (their ``afterok`` can
        never be met) and report them skipped."""
        below = [d for d in downstream(stages, sid) if d in waiting]
        self._cancel([waiting[d].job_id for d in below])
        for d in below:
            del waiting[d]
            failed[d] = f"skipped: upstream stage {sid[:12]} failed"
            if on_done is not None:
                on_done(by_id[d], failed[d])

    # ---- submitit's local and debug clusters ---------------------------------------------

    def _run_in_levels(self, stages: list[Any], work: Work,
                       on_done: Callable[[Any, str | None], None] | None) -> dict[str, str]:
        failed: dict[str, str] = {}
        job_of: dict[str, Any] = {}
        for level in _levels(stages):
            runnable = [s for s in level if not any(d in failed for d in s.deps)]
            for s in level:
                if s not in runnable:
                    failed[s.id] = "skipped: an upstream stage failed"
                    if on_done is not None:
                        on_done(s, failed[s.id])
            for gpu in (True, False):
                group = [s for s in runnable if s.gpu == gpu]
                if not group:
                    continue
                ex = self._executor(gpu, [])
                with ex.batch():
                    jobs = [ex.submit(work, s) for s in group]
                job_of.update({s.id: j for s, j in zip(group, jobs, strict=True)})
            for s in runnable:
                try:
                    job_of[s.id].result()
                except Exception as exc:
                    failed[s.id] = f"job {job_of[s.id].job_id}: {_one_line(exc)}"
                if on_done is not None:
                    on_done(s, failed.get(s.id))
        return failed
