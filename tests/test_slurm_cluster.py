"""The slurm executor against a real Slurm cluster: sbatch, job arrays, afterok dependencies,
a failing job, scancel and resume. Marked ``slurm`` and left out of the default run; start a
one-node cluster with ``sudo tests/slurm/start-cluster.sh``, then ``pytest -m slurm``.

Against another cluster: ``GB_SLURM_PARTITION`` (default: the cluster's default partition),
``GB_SLURM_OPTIONS`` (JSON of more executor options, e.g. ``{"additional": {"account": "x"}}``)
and ``GB_SLURM_TMP`` (a folder every node can read and write; default: pytest's tmp folder,
enough for one node).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import yaml

from gesturebench.cache import Cache
from gesturebench.runner import plan_suite, run_plan
from gesturebench.testing import make_tiny_jigsaws
from gesturebench_executors.slurm import (
    JOBS_FILE,
    direct_deps,
    downstream,
    job_arrays,
    scontrol_record,
)

pytestmark = pytest.mark.slurm

ENCODER = {"name": "clip-vit-b16", "weights": "random", "preset": "tiny"}


def cluster_problem() -> str | None:
    """Why the tests cannot run here, in one line; None when a cluster takes jobs."""
    if shutil.which("sinfo") is None or shutil.which("sbatch") is None:
        return ("no Slurm client here (sinfo not found); sudo tests/slurm/start-cluster.sh "
                "starts a one-node cluster")
    out = subprocess.run(["sinfo", "-h", "-o", "%T"], capture_output=True, text=True)
    if out.returncode != 0:
        return f"Slurm does not answer: {(out.stderr.strip().splitlines() or ['?'])[0]}"
    states = out.stdout.split()
    if not any(s.rstrip("*~#").startswith(("idle", "mix", "alloc")) for s in states):
        return f"no Slurm node takes jobs (sinfo: {', '.join(states) or 'no nodes'})"
    return None


@pytest.fixture(scope="module")
def cluster() -> None:
    problem = cluster_problem()
    if problem:
        pytest.skip(problem)


@pytest.fixture(scope="module")
def root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    base = os.environ.get("GB_SLURM_TMP")
    if base:
        path = Path(base) / f"gesturebench-slurm-{os.getpid()}"
        path.mkdir(parents=True, exist_ok=True)
        return path
    return tmp_path_factory.mktemp("slurm")


@pytest.fixture
def env(root: Path, monkeypatch: pytest.MonkeyPatch, request: pytest.FixtureRequest) -> Path:
    """A folder for one test; the jobs inherit this environment (sbatch exports it)."""
    here = root / request.node.name
    here.mkdir()
    monkeypatch.setenv("GESTUREBENCH_CACHE", str(here / "default-cache"))
    monkeypatch.setenv("GESTUREBENCH_NO_PROGRESS", "1")
    return here


def write_suite(here: Path, data: Path, knot_tying_encoder: dict | None = None) -> Path:
    """Two experiments, one task each, with a dataset of its own: extract -> fit (folds B,
    C) -> score."""
    def experiment(task: str, encoder: dict) -> dict:
        return {"name": task.lower(), "protocol": "within-task", "encoders": [encoder],
                "dataset": {"name": "jigsaws", "root": str(data), "tasks": [task]}}

    suite = {"name": "slurm", "dataset": {"name": "jigsaws", "root": str(data),
                                          "tasks": ["Suturing"]},
             "folds": ["B", "C"], "seeds": [0], "device": "cpu",
             "head": {"name": "mstcn++", "epochs": 2, "num_f_maps": 8, "num_layers_pg": 3,
                      "num_layers_r": 3, "num_r": 1},
             "extract": {"stride": 1},
             "experiments": [experiment("Suturing", dict(ENCODER)),
                             experiment("Knot_Tying", knot_tying_encoder or dict(ENCODER))]}
    path = here / "suite.yaml"
    path.write_text(yaml.safe_dump(suite, sort_keys=False))
    return path


FAULT_PLUGIN = """
import os
from typing import Any

from gesturebench.errors import GestureBenchError
from gesturebench.hookspecs import hookimpl


def make(**options: Any) -> Any:
    from gesturebench import create_encoder

    if os.environ.get("SLURM_JOB_ID"):
        raise GestureBenchError("job-fault-encoder: built inside a Slurm job")
    return create_encoder("clip-vit-b16", weights="random", preset="tiny")


@hookimpl
def gesturebench_register_encoders(register: Any) -> None:
    register("job-fault-encoder", "gb_slurm_fault:make",
             summary="the tiny CLIP encoder, except in a Slurm job (test fixture)")
"""


@pytest.fixture
def fault_plugin(env: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    """An encoder that plans here but fails in every Slurm job: installed (a dist-info on
    the path) for this process and, through PYTHONPATH, for the jobs."""
    from gesturebench import plugins

    site = env / "site"
    info = site / "gb_slurm_fault-0.1.0.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: gb-slurm-fault\n"
                                   "Version: 0.1.0\n")
    (info / "entry_points.txt").write_text("[gesturebench]\nslurm_fault = gb_slurm_fault\n")
    (site / "gb_slurm_fault.py").write_text(FAULT_PLUGIN)
    monkeypatch.syspath_prepend(str(site))
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(
        p for p in (str(site), os.environ.get("PYTHONPATH")) if p))
    plugins.reset(None)
    try:
        yield
    finally:
        plugins.reset(None)


DEVICE_PLUGIN = """
from pathlib import Path
from typing import Any

import numpy as np

from gesturebench.hookspecs import hookimpl
from gesturebench.interfaces import Head


class DeviceHead(Head):
    \"\"\"Nearest class mean, on the CPU whatever device it is given; its fit's stats say
    which device that was (the device the job resolved).\"\"\"

    def __init__(self, in_dim: int, num_classes: int) -> None:
        self.in_dim, self.num_classes = in_dim, num_classes
        self.means = np.zeros((num_classes, in_dim), dtype=np.float32)

    def fit(self, features, labels, *, seed=0, device="cpu", progress=None):
        x, y = np.concatenate(features).astype(np.float32), np.concatenate(labels)
        for c in range(self.num_classes):
            if (y == c).any():
                self.means[c] = x[y == c].mean(0)
        return {"device": device}

    def predict(self, features, *, device="cpu"):
        return [((np.asarray(f, np.float32)[:, None] - self.means[None]) ** 2).sum(-1)
                .argmin(1).astype(np.int64) for f in features]

    def save(self, path: Path) -> None:
        with open(path, "wb") as f:  # np.save(path) would add ".npy"
            np.save(f, self.means)

    def load(self, path: Path) -> None:
        with open(path, "rb") as f:
            self.means = np.load(f)

    def config(self) -> dict[str, Any]:
        return {"in_dim": self.in_dim, "num_classes": self.num_classes}


@hookimpl
def gesturebench_register_heads(register: Any) -> None:
    register("device-head", "gb_slurm_device:DeviceHead",
             summary="nearest class mean that records its device (test fixture)")
"""

#: the GPU probe of a Slurm job, faked: a job given a GPU (the test cluster's GPU is
#: /dev/null) sees one with bf16; any other process sees none
FAKE_GPU_PROBE = """
import os

if os.environ.get("SLURM_JOB_ID"):
    import torch

    _gpu = int(os.environ.get("SLURM_GPUS_ON_NODE") or 0) > 0
    torch.cuda.is_available = lambda: _gpu
    torch.cuda.is_bf16_supported = lambda *a, **k: _gpu
"""


@pytest.fixture
def gpu_jobs(env: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    """The device-recording head, installed here and for the jobs, whose GPU probe is faked
    (``sitecustomize`` on the jobs' PYTHONPATH); this process sees no GPU and no bf16."""
    import torch

    from gesturebench import device, plugins

    site = env / "site"
    info = site / "gb_slurm_device-0.1.0.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: gb-slurm-device\n"
                                   "Version: 0.1.0\n")
    (info / "entry_points.txt").write_text("[gesturebench]\nslurm_device = gb_slurm_device\n")
    (site / "gb_slurm_device.py").write_text(DEVICE_PLUGIN)
    (site / "sitecustomize.py").write_text(FAKE_GPU_PROBE)
    monkeypatch.syspath_prepend(str(site))
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(
        p for p in (str(site), os.environ.get("PYTHONPATH")) if p))
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    monkeypatch.setattr(device, "cpu_has_bf16", lambda: False)  # this CPU's keys: fp32
    plugins.reset(None)
    try:
        yield
    finally:
        plugins.reset(None)


def executor_options(logs: Path) -> dict:
    options = {"cluster": "slurm", "folder": str(logs), "gpus": 0, "cpus": 1, "mem": 1,
               "time": 15, "poll": 0.5, "array_parallelism": 8}
    if os.environ.get("GB_SLURM_PARTITION"):
        options["partition"] = os.environ["GB_SLURM_PARTITION"]
    options.update(json.loads(os.environ.get("GB_SLURM_OPTIONS") or "{}"))
    return options


def records(logs: Path) -> list[dict]:
    path = logs / JOBS_FILE
    return [json.loads(line) for line in path.read_text().splitlines()] if path.exists() else []


def scontrol(job: str) -> list[dict[str, str]]:
    """``scontrol show job`` of a job (an array job gives one record per task)."""
    out = subprocess.run(["scontrol", "-o", "show", "job", job], capture_output=True,
                         text=True, check=True).stdout
    return [dict(part.split("=", 1) for part in line.split() if "=" in part)
            for line in out.splitlines() if line.strip()]


def job_info(job: str) -> dict[str, str]:
    """One job's (or array task's) record."""
    record = scontrol_record(job)
    assert record is not None, f"Slurm does not know job {job}"
    return record


def settle(logs: Path, timeout: float = 120.0) -> None:
    """Wait until Slurm has finished with the recorded jobs (a result can be written while
    its job is still COMPLETING)."""
    mine = {r["job"] for r in records(logs)} | {r["array"] for r in records(logs)}
    deadline = time.time() + timeout
    while time.time() < deadline:
        out = subprocess.run(["squeue", "-h", "-r", "-o", "%i %A"], capture_output=True,
                             text=True).stdout.split()
        if not mine & set(out):
            return
        time.sleep(0.5)
    raise AssertionError("recorded jobs still in the queue")


class DependencyWatch:
    """Polls ``squeue`` while a run submits, keeping every dependency Slurm held per job."""

    def __init__(self) -> None:
        self.seen: dict[str, set[str]] = {}
        self.reason: dict[str, set[str]] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self._stop.wait(0.1):
            out = subprocess.run(["squeue", "-h", "-r", "-o", "%i|%E|%r"], capture_output=True,
                                 text=True)
            for line in out.stdout.splitlines():
                job, dep, reason = (line.split("|") + ["", ""])[:3]
                ids = set(re.findall(r"afterok:([0-9_]+)", dep))
                self.seen.setdefault(job, set()).update(ids)
                self.reason.setdefault(job, set()).add(reason)

    def __enter__(self) -> DependencyWatch:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()


def arrays_of(plan_stages: list, logs: Path) -> dict[str, dict]:
    return {r["stage"]: r for r in records(logs) if r["stage"] in {s.id for s in plan_stages}}


def cache_entries(cache: Path) -> dict[str, int]:
    return {str(p.parent.relative_to(cache)): p.stat().st_mtime_ns
            for p in cache.glob("*/*/*/manifest.json")}


def same_arrays(a: Path, b: Path) -> Iterator[str]:
    """Names of the cached arrays (features) and predictions that differ between caches."""
    for kind, pattern in (("features", "array.npy"), ("scores", "predictions.npz")):
        left = {p.parent.name: p for p in (a / kind).glob(f"*/*/{pattern}")}
        right = {p.parent.name: p for p in (b / kind).glob(f"*/*/{pattern}")}
        assert left and set(left) == set(right), kind
        for key, path in left.items():
            x, y = np.load(path), np.load(right[key])
            if isinstance(x, np.lib.npyio.NpzFile):
                if sorted(x.files) != sorted(y.files) or any(
                        not np.array_equal(x[f], y[f]) for f in x.files):
                    yield f"{kind}/{key}"
            elif not np.array_equal(x, y) or x.dtype != y.dtype:
                yield f"{kind}/{key}"


@pytest.fixture(scope="module")
def data(root: Path) -> Path:
    return make_tiny_jigsaws(root / "JIGSAWS")


# ---- the tests ----------------------------------------------------------------------------


def test_jobs_arrays_and_dependencies_and_results_equal_local(cluster, env, data) -> None:
    _, plan = plan_suite(write_suite(env, data), device="cpu")
    stages = list(plan.stages.values())
    arrays = job_arrays(stages)
    assert any(len(a) > 1 for a in arrays), "the suite must make a job array"
    assert len({s.kind for s in stages}) == 3  # extract -> fit -> score: three levels
    local = Cache(env / "local")
    assert run_plan(plan, run_dir=env / "run-local", cache=local, device="cpu",
                    executor="local", progress=False) == 0

    logs, cache = env / "logs", Cache(env / "cache")
    with DependencyWatch() as watch:
        code = run_plan(plan, run_dir=env / "run-slurm", cache=cache, device="cpu",
                        executor="slurm", executor_options=executor_options(logs),
                        progress=False)
    assert code == 0
    settle(logs)
    by_stage = arrays_of(stages, logs)
    assert set(by_stage) == set(plan.stages)  # one sbatch job per stage

    # the job arrays are the plan's: one array per group, as many tasks as stages in it
    for group in arrays:
        array_ids = {by_stage[s.id]["array"] for s in group}
        assert len(array_ids) == 1
        (array_id,) = array_ids
        tasks = scontrol(array_id)
        assert all(t["JobState"] == "COMPLETED" for t in tasks), tasks
        assert all(t["JobName"] == "gesturebench" for t in tasks)
        if len(group) > 1:
            assert sorted(int(t["ArrayTaskId"]) for t in tasks) == list(range(len(group)))
            assert {t["ArrayJobId"] for t in tasks} == {array_id}
        else:
            assert "ArrayTaskId" not in tasks[0]

    # dependencies: afterok on the jobs of each stage's direct inputs, as sbatch was given
    # them (the submission script), as Slurm held them, and honoured (each job started only
    # after its inputs' jobs ended)
    deps = direct_deps(stages)
    for sid, rec in by_stage.items():
        want = {by_stage[d]["job"] for d in deps[sid]}
        info = job_info(rec["job"])
        script = Path(info["Command"]).read_text()
        line = re.search(r"^#SBATCH --dependency=(\S+)$", script, re.M)
        if want:
            assert line and set(line.group(1).removeprefix("afterok:").split(":")) == want
            held = watch.seen.get(rec["job"], set())
            assert held and held <= want, (rec["job"], held, want)
            for dep in want:
                assert info["StartTime"] >= job_info(dep)["EndTime"], (rec["job"], dep)
        else:
            assert line is None

    # results: bit for bit those of a local run
    assert not list(same_arrays(local.root, cache.root))
    for run in ("run-local", "run-slurm"):
        manifest = json.loads((env / run / "manifest.json").read_text())
        assert all(c["status"] == "ok" for c in manifest["cells"])
    local_docs = {p.relative_to(env / "run-local"): json.loads(p.read_text())["metrics"]
                  for p in (env / "run-local").rglob("result.json")}
    slurm_docs = {p.relative_to(env / "run-slurm"): json.loads(p.read_text())["metrics"]
                  for p in (env / "run-slurm").rglob("result.json")}
    assert local_docs and local_docs == slurm_docs


def test_a_failing_job_fails_its_cells_and_its_dependents_never_run(cluster, env, data,
                                                                    fault_plugin) -> None:
    _, plan = plan_suite(write_suite(env, data, {"name": "job-fault-encoder"}), device="cpu")
    logs, cache = env / "logs", Cache(env / "cache")
    code = run_plan(plan, run_dir=env / "run", cache=cache, device="cpu", executor="slurm",
                    executor_options=executor_options(logs), progress=False)
    assert code == 1
    settle(logs)
    manifest = json.loads((env / "run" / "manifest.json").read_text())
    status = {c["name"]: c["status"] for c in manifest["cells"]}
    assert {s for n, s in status.items() if "/Suturing/" in n} == {"ok"}
    assert {s for n, s in status.items() if "/Knot_Tying/" in n} == {"failed"}
    stages = list(plan.stages.values())
    by_stage = arrays_of(stages, logs)
    (bad,) = [s.id for s in stages if s.kind == "extract" and "Knot_Tying" in s.label]
    assert "built inside a Slurm job" in manifest["failed_stages"][bad]
    assert job_info(by_stage[bad]["job"])["JobState"] == "FAILED"
    below = downstream(stages, bad)
    assert {plan.stages[sid].kind for sid in below} == {"fit", "score"}
    for sid in below:  # cancelled while waiting on the failed job: never started
        info = job_info(by_stage[sid]["job"])
        assert info["JobState"] == "CANCELLED", info
        assert info.get("BatchHost", "(null)") == "(null)", info
        assert manifest["failed_stages"][sid].startswith("skipped")
    for doc in (env / "run").rglob("result.json"):
        result = json.loads(doc.read_text())
        if result["cell"]["task"] == "Knot_Tying":
            assert result["status"] == "failed" and "Slurm job" in result["error"]


def test_scancel_then_rerun_resumes_without_recomputing(cluster, env, data) -> None:
    _, plan = plan_suite(write_suite(env, data), device="cpu")
    stages = list(plan.stages.values())
    logs, cache = env / "logs", Cache(env / "cache")
    result: dict[str, int] = {}

    def first_run() -> None:
        result["code"] = run_plan(plan, run_dir=env / "run1", cache=cache, device="cpu",
                                  executor="slurm", executor_options=executor_options(logs),
                                  progress=False)

    thread = threading.Thread(target=first_run)
    thread.start()
    victim = None
    deadline = time.time() + 600
    while victim is None and thread.is_alive() and time.time() < deadline:
        fits = {r["job"]: r["stage"] for r in records(logs) if r["kind"] == "fit"}
        out = subprocess.run(["squeue", "-h", "-r", "-o", "%i|%T"], capture_output=True,
                             text=True).stdout
        running = [j for j, state in (ln.split("|") for ln in out.splitlines())
                   if state == "RUNNING" and j in fits]
        if running:
            victim = running[0]
            subprocess.run(["scancel", victim], check=True)
        time.sleep(0.1)
    thread.join()
    assert victim is not None, "no fit job was seen running"
    assert result["code"] == 1
    victim_stage = {r["job"]: r["stage"] for r in records(logs)}[victim]
    manifest = json.loads((env / "run1" / "manifest.json").read_text())
    assert "CANCELLED" in manifest["failed_stages"][victim_stage]
    before = cache_entries(cache.root)
    done_before = {sid for sid, s in plan.stages.items()
                   if any(k.endswith(sid) for k in before)}
    assert victim_stage not in done_before and done_before

    n_records = len(records(logs))
    assert run_plan(plan, run_dir=env / "run2", cache=cache, device="cpu", executor="slurm",
                    executor_options=executor_options(logs), progress=False) == 0
    resubmitted = {r["stage"] for r in records(logs)[n_records:]}
    assert resubmitted == set(plan.stages) - done_before  # finished stages got no job
    assert victim_stage in resubmitted
    after = cache_entries(cache.root)
    assert all(after[k] == mtime for k, mtime in before.items())  # nothing recomputed
    manifest = json.loads((env / "run2" / "manifest.json").read_text())
    assert all(c["status"] == "ok" for c in manifest["cells"])
    assert {s.id for s in stages} <= {sid for sid in plan.stages}


def test_a_gpu_less_submitter_plans_gpu_keys_and_each_job_resolves_its_device(
        cluster, env, data, gpu_jobs) -> None:
    suite = {"name": "gpu", "dataset": {"name": "jigsaws", "root": str(data),
                                        "tasks": ["Suturing"]},
             "folds": ["B"], "seeds": [0], "device": "auto", "head": {"name": "device-head"},
             "experiments": [{"name": "kin", "protocol": "within-task",
                              "encoders": [{"name": "jigsaws-kinematics"}]}]}
    path = env / "suite.yaml"
    path.write_text(yaml.safe_dump(suite, sort_keys=False))
    logs, cache = env / "logs", Cache(env / "cache")
    options = dict(executor_options(logs), gpus=1)

    _, local = plan_suite(path)  # this host, running locally: the CPU, fp32 keys
    assert local.device == "cpu"
    _, plan = plan_suite(path, executor="slurm", executor_options=options)
    assert plan.device == "cuda"  # where the GPU stages will run
    assert set(plan.stages) != set(local.stages)
    assert {s.spec.extract.precision for s in plan.stages.values()
            if s.kind == "extract"} == {"bf16"}

    code = run_plan(plan, run_dir=env / "run", cache=cache, device="auto", executor="slurm",
                    executor_options=options, progress=False)
    assert code == 0, json.loads((env / "run" / "manifest.json").read_text())["failed_stages"]
    settle(logs)
    by_stage = arrays_of(list(plan.stages.values()), logs)
    assert set(by_stage) == set(plan.stages)  # every stage ran as a job
    for sid, stage in plan.stages.items():
        info = job_info(by_stage[sid]["job"])
        asked = "gpu" in (info.get("TresPerNode", "") + info.get("TRES", ""))
        assert asked == bool(stage.gpu), (stage.kind, info)
        record = json.loads((cache.root / "explain" / sid[:2] / f"{sid}.json").read_text())
        assert record["device"] == ("cuda" if stage.gpu else "cpu"), (stage.kind, record)
    (fit,) = [sid for sid, s in plan.stages.items() if s.kind == "fit"]
    assert cache.meta("heads", fit)["stats"]["device"] == "cuda"  # what the head was given
    manifest = json.loads((env / "run" / "manifest.json").read_text())
    assert manifest["device"] == "cuda" and all(c["status"] == "ok" for c in manifest["cells"])
