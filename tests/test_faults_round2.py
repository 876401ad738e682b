"""Faults, round two: a login node without a GPU, caches on other disks, rows of other runs,
plugins that print, errors that name their file and their culprit, SIGTERM. Each test fails on
the code before it (issue 29) and passes now."""

from __future__ import annotations

import json
import pickle
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import pytest
import torch
from test_faults import cli, data_root, env, lines, manifest, write_suite  # noqa: F401

from gesturebench import plugins
from gesturebench.hookspecs import hookimpl
from gesturebench.interfaces import Executor
from gesturebench.run.runner import plan_suite, run_plan

# ---- the device is resolved where the stage runs ----------------------------------------------


def fake_gpu(monkeypatch: pytest.MonkeyPatch, visible: bool) -> None:
    """What the device probe sees: a GPU (with bf16) or none."""
    monkeypatch.setattr(torch.cuda, "is_available", lambda: visible)
    monkeypatch.setattr(torch.cuda, "is_bf16_supported", lambda *a, **k: visible)


class GpuNodesExecutor(Executor):
    """A cluster in miniature: each stage's work is pickled and run as a job would be, on a
    node whose GPU probe says ``gpu_kinds`` stages have a GPU (the others none)."""

    jobs: list[tuple[str, str]] = []  #: (stage kind, device the job's worker resolved)
    monkeypatch: pytest.MonkeyPatch | None = None

    def __init__(self, gpu_kinds: Sequence[str] = ("fit", "score")) -> None:
        self.gpu_kinds = tuple(gpu_kinds)

    def planned_device(self, requested: str) -> str | None:
        return "cuda" if requested == "auto" else requested

    def run(self, stages: Sequence[Any], work: Callable[[Any], None],
            on_done: Any = None) -> dict[str, str]:
        assert self.monkeypatch is not None
        failed: dict[str, str] = {}
        for stage in stages:
            job = pickle.loads(pickle.dumps(work))  # what a job unpickles on its node
            with self.monkeypatch.context() as node:
                fake_gpu(node, stage.kind in self.gpu_kinds)
                GpuNodesExecutor.jobs.append((stage.kind, job.work.device_for(stage)))
                try:
                    job(stage)
                except Exception as exc:
                    failed[stage.id] = str(exc)
            if on_done is not None:
                on_done(stage, failed.get(stage.id))
        return failed


class _GpuNodesPlugin:
    @hookimpl
    def gesturebench_register_executors(self, register: Any) -> None:
        register("gpu-nodes", f"{__name__}:GpuNodesExecutor",
                 summary="stages pickled and run on nodes with a faked GPU probe (test)")


@pytest.fixture
def gpu_nodes(env, monkeypatch):  # noqa: F811 - the fixture imported above
    plugins.host().register(_GpuNodesPlugin(), "gpu-nodes")
    GpuNodesExecutor.jobs = []
    GpuNodesExecutor.monkeypatch = monkeypatch
    return env


def feature_precisions(plan: Any) -> set[str]:
    return {s.spec.extract.precision for s in plan.stages.values()
            if s.kind == "extract"}


def test_a_gpu_less_submitter_plans_the_gpu_run_and_each_job_resolves_its_device(
        gpu_nodes, data_root, monkeypatch, capsys):  # noqa: F811
    suite = write_suite(gpu_nodes / "s.yaml", data_root, folds="[B]")  # precision: auto
    fake_gpu(monkeypatch, True)  # a GPU host, running locally: the keys of the GPU run
    _, on_gpu_host = plan_suite(suite, device="auto")
    assert on_gpu_host.device == "cuda" and feature_precisions(on_gpu_host) == {"bf16"}

    fake_gpu(monkeypatch, False)  # a login node without a GPU, submitting to GPU nodes
    _, plan = plan_suite(suite, device="auto", executor="gpu-nodes")
    assert plan.device == "cuda"
    assert list(plan.stages) == list(on_gpu_host.stages)  # the same keys, precision and all
    _, local = plan_suite(suite, device="auto")  # the same host, running locally: the CPU's
    assert local.device == "cpu"

    code = run_plan(plan, run_dir=gpu_nodes / "run", cache=plugins_cache(gpu_nodes),
                    device="auto", executor="gpu-nodes", progress=False)
    assert code == 0, capsys.readouterr().out
    ran_on = dict(GpuNodesExecutor.jobs)
    assert ran_on == {"extract": "cpu", "fit": "cuda", "score": "cuda"}  # each node's own
    assert manifest(gpu_nodes / "run")["device"] == "cuda"
    records = [json.loads(p.read_text())
               for p in (gpu_nodes / "cache" / "explain").rglob("*.json")]
    assert {(r["kind"], r["device"]) for r in records} == {
        ("extract", "cpu"), ("fit", "cuda"), ("score", "cuda")}


def plugins_cache(root: Path) -> Any:
    from gesturebench.cache import Cache

    return Cache(root / "cache")


def test_a_job_asked_for_cuda_on_a_node_without_one_fails_but_its_cpu_stages_run(
        gpu_nodes, data_root, monkeypatch):  # noqa: F811
    suite = write_suite(gpu_nodes / "s.yaml", data_root, folds="[B]")
    fake_gpu(monkeypatch, False)
    _, plan = plan_suite(suite, device="cuda", executor="gpu-nodes")
    from gesturebench.errors import GestureBenchError
    from gesturebench.stages.work import StageWorker

    worker = StageWorker(str(gpu_nodes / "cache"), "cuda")
    by_kind = {s.kind: s for s in plan.stages.values()}
    assert worker.device_for(by_kind["score"]) == "cpu"  # needs no GPU
    with pytest.raises(GestureBenchError, match="no CUDA GPU is visible"):
        worker.device_for(by_kind["extract"])
    fake_gpu(monkeypatch, True)
    assert {worker.device_for(s) for s in by_kind.values()} == {"cuda"}


@pytest.mark.parametrize("args", [("--device", "cuda"),
                                  ("--device", "cuda", "--executor", "slurm"),
                                  ("--executor", "slurm", "--device", "cuda", "--json")])
def test_a_dry_run_for_cuda_works_without_a_gpu(env, data_root, capsys, monkeypatch,  # noqa: F811
                                                 args):
    fake_gpu(monkeypatch, False)
    suite = write_suite(env / "s.yaml", data_root, folds="[B]")
    code, out, err = cli(capsys, "run", str(suite), "--dry-run", *args)
    assert code == 0, err
    if "--json" in args:
        doc = json.loads(out)
        assert doc["device"] == "cuda"


def test_a_suite_asking_for_cuda_dry_runs_with_the_gpu_runs_keys(env, data_root, capsys,  # noqa: F811
                                                                  monkeypatch):
    fake_gpu(monkeypatch, True)
    suite = write_suite(env / "s.yaml", data_root, folds="[B]")
    _, gpu = plan_suite(suite, device="cuda")
    fake_gpu(monkeypatch, False)
    cuda_suite = write_suite(env / "c.yaml", data_root, folds="[B]", extra="device: cuda\n")
    code, out, _ = cli(capsys, "run", str(cuda_suite), "--dry-run", "--json")
    assert code == 0
    doc = json.loads(out)
    assert doc["device"] == "cuda" and list(doc["key_inputs"]) == list(gpu.stages)
    code, _, err = cli(capsys, "run", str(cuda_suite), "--out", "run")  # a local run cannot
    assert code == 2 and "no CUDA GPU is visible" in err
    assert not (env / "run").exists()


def test_slurm_plans_auto_as_the_nodes_device(env, data_root, monkeypatch):  # noqa: F811
    pytest.importorskip("submitit")
    fake_gpu(monkeypatch, False)
    suite = write_suite(env / "s.yaml", data_root, folds="[B]")
    for gpus, want in ((1, "cuda"), (0, "cpu")):
        _, plan = plan_suite(suite, device="auto", executor="slurm", dry_run=True,
                             executor_options={"cluster": "slurm", "gpus": gpus,
                                               "folder": str(env / "logs")})
        assert plan.device == want
    _, plan = plan_suite(suite, device="auto", executor="slurm", dry_run=True,
                         executor_options={"cluster": "local", "folder": str(env / "logs")})
    assert plan.device == "cpu"  # submitit's local cluster runs here


if __name__ == "__main__":  # pragma: no cover
    sys.exit(pytest.main([__file__, "-q"]))


# ---- caches on other disks --------------------------------------------------------------------


def entry_dirs(cache: Path) -> set[str]:
    return {str(p.relative_to(cache)) for p in cache.glob("*/*/*/manifest.json")}


def test_a_symlinked_kind_folder_is_verified_and_nothing_is_removed(env, data_root,  # noqa: F811
                                                                     capsys):
    suite = write_suite(env / "s.yaml", data_root, folds="[B]")
    assert cli(capsys, "run", str(suite), "--out", "run")[0] == 0
    cache, disk = env / "cache", env / "other-disk"
    disk.mkdir()
    (cache / "features").rename(disk / "features")
    (cache / "features").symlink_to(disk / "features")
    before = entry_dirs(cache)
    assert any(e.startswith("features/") for e in before)
    code, out, _ = cli(capsys, "cache", "verify")
    assert code == 0 and "removed" not in out.replace("0 damaged entries removed", ""), out
    assert entry_dirs(cache) == before
    code, out, _ = cli(capsys, "cache", "ls")
    assert code == 0 and "features" in out
    assert cli(capsys, "run", str(suite), "--out", "run")[0] == 0
    assert manifest(env / "run")["executed_stages"] == []  # nothing recomputed

    (disk / "features").rename(disk / "moved")  # the other disk is not mounted
    code, out, _ = cli(capsys, "cache", "verify")
    assert code == 0 and "dangling symbolic link" in out and str(cache / "features") in out
    assert entry_dirs(cache) == {e for e in before if not e.startswith("features/")}
    code, out, _ = cli(capsys, "cache", "ls")
    assert code == 0 and "dangling symbolic link" in out and "heads" in out
    code, out, err = cli(capsys, "run", str(suite), "--out", "run2")
    assert code == 2 and "dangling symbolic link" in err and "features" in err
    assert not (env / "run2").exists()


def test_a_cache_root_that_is_a_symlink_works_for_every_command(env, data_root, capsys,  # noqa: F811
                                                                 monkeypatch):
    real = env / "disk" / "cache"
    real.mkdir(parents=True)
    (env / "link").symlink_to(real)
    monkeypatch.setenv("GESTUREBENCH_CACHE", str(env / "link"))
    suite = write_suite(env / "s.yaml", data_root, folds="[B]")
    assert cli(capsys, "run", str(suite), "--out", "run")[0] == 0
    assert cli(capsys, "run", str(suite), "--out", "run")[0] == 0
    assert manifest(env / "run")["executed_stages"] == []
    for args in (("cache", "ls"), ("cache", "verify"), ("cache", "gc"),
                 ("run", str(suite), "--dry-run", "--json")):
        code, out, err = cli(capsys, *args)
        assert code == 0, (args, out, err)
    key = next(iter(json.loads(cli(capsys, "run", str(suite), "--dry-run", "--json")[1])
                    ["key_inputs"]))
    code, out, _ = cli(capsys, "cache", "explain", key)
    assert code == 0 and "(cached)" in out


def test_a_dangling_symlink_as_the_cache_is_named_as_one(env, data_root, capsys,  # noqa: F811
                                                         monkeypatch):
    (env / "link").symlink_to(env / "unmounted" / "cache")
    monkeypatch.setenv("GESTUREBENCH_CACHE", str(env / "link"))
    suite = write_suite(env / "s.yaml", data_root, folds="[B]")
    for args in (("run", str(suite), "--out", "run"), ("cache", "verify"), ("cache", "ls")):
        code, _, err = cli(capsys, *args)
        assert code == 2, args
        (line,) = lines(err)
        assert "dangling symbolic link" in line and str(env / "link") in line, line
    assert not (env / "run").exists()


def test_a_damaged_explain_record_is_reported_as_damaged_and_verify_finds_it(
        env, data_root, capsys):  # noqa: F811
    suite = write_suite(env / "s.yaml", data_root, folds="[B]")
    assert cli(capsys, "run", str(suite), "--out", "run")[0] == 0
    record = sorted((env / "cache" / "explain").rglob("*.json"))[0]
    key = record.stem
    record.write_bytes(record.read_bytes()[:40])  # cut short
    code, _, err = cli(capsys, "cache", "explain", key)
    assert code == 2
    (line,) = lines(err)
    assert "damaged" in line and str(record) in line and "is cached" in line, line
    code, out, _ = cli(capsys, "cache", "explain", key, "--suite", str(suite))
    assert code == 0 and "(cached)" in out  # the plan still explains it
    code, out, _ = cli(capsys, "cache", "verify")
    assert code == 1 and f"damaged explain record {key[:16]}" in out
    assert not record.exists()
    assert cli(capsys, "cache", "verify")[0] == 0


def test_verify_that_removed_damage_exits_non_zero(env, data_root, capsys):  # noqa: F811
    suite = write_suite(env / "s.yaml", data_root, folds="[B]")
    assert cli(capsys, "run", str(suite), "--out", "run")[0] == 0
    (victim,) = [p for p in (env / "cache" / "heads").glob("*/*") if p.is_dir()]
    (victim / "head.pt").write_bytes(b"damaged")
    code, out, _ = cli(capsys, "cache", "verify")
    assert code == 1 and "damaged heads" in out
    assert cli(capsys, "cache", "verify")[0] == 0  # nothing left to remove


# ---- machine output stays clean ---------------------------------------------------------------

NOISY_PLUGIN = '''
print("noisy: imported")
from gesturebench.hookspecs import hookimpl


@hookimpl
def gesturebench_register_encoders(register):
    print("noisy: encoders hook")
    register("noisy-encoder", "gb_noisy_objects:make", summary="prints everywhere (test)")


@hookimpl
def gesturebench_register_datasets(register):
    print("noisy: datasets hook")
    register("noisy-jigsaws", "gb_noisy_objects:open_dataset", summary="prints (test)")
'''

NOISY_OBJECTS = '''
print("noisy objects: imported")


def make(**options):
    from gesturebench.testing import make_tiny_jigsaws  # noqa: F401 - a heavy-ish import
    from gbfix_faults_objects import PoolEncoder

    print("noisy: building the encoder")
    return PoolEncoder(**options)


def open_dataset(**options):
    from gesturebench import create_dataset

    print("noisy: opening the dataset")
    return create_dataset("jigsaws", **options)
'''


@pytest.fixture
def noisy(env, monkeypatch):  # noqa: F811
    """A plugin that prints at import, in its hooks and when it builds: installed (entry
    point) beside the fault plugin."""
    import gbfix_faults

    site = env / "site"
    info = site / "gb_noisy-0.1.0.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: gb-noisy\nVersion: 0.1.0\n")
    (info / "entry_points.txt").write_text("[gesturebench]\nnoisy = gb_noisy\n")
    (site / "gb_noisy.py").write_text(NOISY_PLUGIN)
    (site / "gb_noisy_objects.py").write_text(NOISY_OBJECTS)
    monkeypatch.syspath_prepend(str(site))
    host = plugins.PluginHost()
    host.register(gbfix_faults, "faultfix")
    plugins.reset(host)
    yield env
    for name in ("gb_noisy", "gb_noisy_objects"):
        sys.modules.pop(name, None)


def fresh_host() -> None:
    """A new process's plugin host: the hooks run again (and print again)."""
    import gbfix_faults

    host = plugins.PluginHost()
    host.register(gbfix_faults, "faultfix")
    plugins.reset(host)


def test_machine_output_parses_whatever_a_plugin_prints(noisy, data_root, capsys):  # noqa: F811
    suite = write_suite(noisy / "s.yaml", data_root, folds="[B]", encoders="[noisy-encoder]")
    code, out, err = cli(capsys, "plugins", "--json")
    assert code == 0 and "noisy-encoder" in {e["name"] for e in json.loads(out)["encoders"]}
    assert "noisy: encoders hook" in err and "noisy objects: imported" in err  # not lost
    fresh_host()
    code, out, err = cli(capsys, "run", str(suite), "--dry-run", "--json")
    assert code == 0, err
    assert json.loads(out)["cells"] and "building the encoder" in err
    fresh_host()
    code, out, err = cli(capsys, "data", "inspect", "--dataset", "noisy-jigsaws", "--root",
                         str(data_root), "--json")
    assert code == 0 and json.loads(out)["videos"] and "opening the dataset" in err
    assert cli(capsys, "run", str(suite), "--out", "run")[0] == 0
    fresh_host()
    code, out, err = cli(capsys, "report", "run", "--format", "csv")
    assert code == 0 and "noisy:" not in out
    import csv
    import io

    rows = list(csv.reader(io.StringIO(out)))
    assert len(rows) > 1 and len({len(r) for r in rows}) == 1, out


# ---- reports of this run only ------------------------------------------------------------------


def report_rows(out: str) -> list[dict[str, str]]:
    import csv
    import io

    return list(csv.DictReader(io.StringIO(out)))


def test_report_shows_the_cells_of_this_run_and_names_the_others(env, data_root,  # noqa: F811
                                                                 capsys):
    suite = write_suite(env / "s.yaml", data_root, folds="[B, C]")
    assert cli(capsys, "run", str(suite), "--out", "run")[0] == 0
    write_suite(env / "s.yaml", data_root, folds="[B]")  # fold C dropped from the suite
    assert cli(capsys, "run", str(suite), "--out", "run")[0] == 0
    code, out, err = cli(capsys, "report", "run", "--format", "csv")
    assert code == 0
    assert {r["fold"] for r in report_rows(out)} == {"B"}
    (line,) = [ln for ln in lines(err) if "left out" in ln]
    assert "1 result file(s)" in line and "fold=C" in line.replace("/C/", "fold=C"), line


def test_an_only_run_keeps_the_earlier_cells_of_its_folder(env, data_root, capsys):  # noqa: F811
    suite = write_suite(env / "s.yaml", data_root, folds="[B, C]")
    assert cli(capsys, "run", str(suite), "--out", "run")[0] == 0
    assert cli(capsys, "run", str(suite), "--out", "run", "--only", "/B/")[0] == 0
    assert len(manifest(env / "run")["cells"]) == 2
    code, out, err = cli(capsys, "report", "run", "--format", "csv")
    assert code == 0 and {r["fold"] for r in report_rows(out)} == {"B", "C"}
    assert "left out" not in err


def test_a_non_utf8_result_file_is_named(env, data_root, capsys):  # noqa: F811
    suite = write_suite(env / "s.yaml", data_root, folds="[B]")
    assert cli(capsys, "run", str(suite), "--out", "run")[0] == 0
    (doc,) = (env / "run" / "results").rglob("result.json")
    doc.write_bytes(doc.read_bytes().replace(b'"ok"', b'"\xff\xfe"', 1))
    code, _, err = cli(capsys, "report", "run")
    assert code == 2
    (line,) = lines(err)
    assert str(doc.relative_to(env)) in line and "not UTF-8" in line, line


# ---- SIGTERM, unfinished runs, refused runs ---------------------------------------------------


def test_sigterm_is_handled_like_ctrl_c_and_a_rerun_resumes(env, data_root, capsys,  # noqa: F811
                                                            monkeypatch):
    import os
    import signal

    import gbfix_faults_objects

    suite = write_suite(env / "s.yaml", data_root, folds="[B, C]")
    real_fit = gbfix_faults_objects.FaultHead.fit
    calls = []

    def fit_then_sigterm(self, *args, **kwargs):  # Slurm's time limit, mid-run
        calls.append(1)
        if len(calls) == 2:
            os.kill(os.getpid(), signal.SIGTERM)
        return real_fit(self, *args, **kwargs)

    monkeypatch.setattr(gbfix_faults_objects.FaultHead, "fit", fit_then_sigterm)
    code, _, err = cli(capsys, "run", str(suite), "--out", "run")
    assert code == 143 and "interrupted" in err
    first = manifest(env / "run")
    assert first["state"] == "interrupted"
    assert signal.getsignal(signal.SIGTERM) is not None  # restored (not ours any more)
    code, _, err = cli(capsys, "report", "run")
    assert "the run is unfinished" in err and "'interrupted'" in err

    monkeypatch.setattr(gbfix_faults_objects.FaultHead, "fit", real_fit)
    assert cli(capsys, "run", str(suite), "--out", "run")[0] == 0
    second = manifest(env / "run")
    assert second["state"] == "finished"
    kinds = {s["kind"] for sid, s in second["key_inputs"].items()
             if sid in second["executed_stages"]}
    assert "extract" not in kinds  # the features of the first run were kept
    code, _, err = cli(capsys, "report", "run")
    assert code == 0 and "unfinished" not in err


def test_report_on_a_killed_run_says_it_is_unfinished(env, data_root, capsys):  # noqa: F811
    suite = write_suite(env / "s.yaml", data_root, folds="[B]")
    assert cli(capsys, "run", str(suite), "--out", "run")[0] == 0
    doc = manifest(env / "run")
    doc["state"] = "running"  # what a `kill -9` leaves
    (env / "run" / "manifest.json").write_text(json.dumps(doc))
    code, _, err = cli(capsys, "report", "run")
    assert code == 0 and "the run is unfinished" in err and "'running'" in err


@pytest.mark.parametrize("bad", ["folds: [Z]", "tasks: [Suturin]", "encoders: [nope]"])
def test_a_run_refused_for_bad_input_leaves_no_folder(env, data_root, capsys, bad):  # noqa: F811
    suite = write_suite(env / "s.yaml", data_root)
    text = suite.read_text()
    if bad.startswith("folds"):
        text = text.replace("folds: [B, C]", bad)
    elif bad.startswith("tasks"):
        text = text.replace("protocol: within-task", f"protocol: within-task\n    {bad}")
    else:
        text = text.replace("encoders: [fault-encoder]", bad)
    suite.write_text(text)
    code, _, err = cli(capsys, "run", str(suite), "--out", "deep/run")
    assert code == 2, err
    assert not (env / "deep").exists() and not (env / "cache").exists()


# ---- every error names its file, and the right culprit ----------------------------------------


def test_a_dead_decoder_worker_is_blamed_on_the_core_not_the_encoder(env, data_root,  # noqa: F811
                                                                     capsys, monkeypatch):
    from gesturebench.data import decoder_pool

    real_run = decoder_pool.ProcessPool.run

    def killed_first(self, tasks):  # the OOM killer takes the decoders
        for proc in self.procs:
            proc.kill()
            proc.wait()
        return real_run(self, tasks)

    monkeypatch.setattr(decoder_pool.ProcessPool, "run", killed_first)
    suite = write_suite(env / "s.yaml", data_root, folds="[B]").read_text()
    (env / "s.yaml").write_text(suite.replace("extract: {workers: 1}", "extract: {workers: 2}"))
    code, out, _ = cli(capsys, "run", str(env / "s.yaml"), "--out", "run")
    assert code == 1
    failed = [ln for ln in out.splitlines() if ln.startswith("failed extract")]
    assert failed, out
    assert "decode worker" in failed[0] or "gesturebench itself" in failed[0], failed[0]
    assert "plugin faultfix" not in failed[0]


FSIZE_RUN = """
import resource, sys
resource.setrlimit(resource.RLIMIT_FSIZE, (@LIMIT@, @LIMIT@))
from gesturebench.cli import main
sys.exit(main(sys.argv[1:]))
"""


def test_writes_under_a_file_size_limit_name_the_file_and_blame_no_plugin(env, data_root):  # noqa: F811
    import os
    import subprocess

    from test_faults import FIXTURES

    site = env / "site"  # the fault plugin, installed for the child process
    info = site / "gbfix_faults-0.1.0.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: gbfix-faults\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[gesturebench]\nfaultfix = gbfix_faults\n")
    suite = write_suite(env / "s.yaml", data_root, folds="[B]")
    script = env / "limited.py"
    script.write_text(FSIZE_RUN.replace("@LIMIT@", str(2000)))
    child_env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(site), str(FIXTURES), *sys.path]), PYTHONDONTWRITEBYTECODE="1")
    done = subprocess.run([sys.executable, str(script), "run", str(suite), "--out", "run"],
                          cwd=env, env=child_env, capture_output=True, text=True, timeout=240)
    text = done.stdout + done.stderr
    assert done.returncode in (1, 2), text
    bad = [ln for ln in text.splitlines() if "file too large" in ln.lower()]
    assert bad, text
    assert all("plugin faultfix" not in ln for ln in bad), bad
    assert any("ulimit -f" in ln and ("run/" in ln or str(env) in ln) for ln in bad), bad


def test_a_hook_that_registers_then_raises_has_its_registrations_withdrawn(env, data_root,  # noqa: F811
                                                                          capsys):
    class HalfHook:
        @hookimpl
        def gesturebench_register_encoders(self, register: Any) -> None:
            register("half-encoder", "gbfix_faults_objects:PoolEncoder", summary="half")
            raise RuntimeError("the hook fell over after registering")

    plugins.host().register(HalfHook(), "halfhook")
    code, out, _ = cli(capsys, "plugins", "--json")
    doc = json.loads(out)
    assert "half-encoder" not in {e["name"] for e in doc["encoders"]}
    (info,) = [p for p in doc["plugins"] if p["name"] == "halfhook"]
    assert "the hook fell over" in info["error"]
    assert "fault-encoder" in {e["name"] for e in doc["encoders"]}  # other plugins unharmed
    suite = write_suite(env / "s.yaml", data_root, encoders="[half-encoder]")
    code, _, err = cli(capsys, "validate", str(suite))
    assert code == 2 and "half-encoder" in err and str(suite) in err


def test_a_task_typo_is_caught_by_validate_with_did_you_mean(env, data_root, capsys):  # noqa: F811
    suite = write_suite(env / "s.yaml", data_root)
    suite.write_text(suite.read_text().replace("protocol: within-task",
                                               "protocol: within-task\n    tasks: [Suturin]"))
    code, _, err = cli(capsys, "validate", str(suite))
    assert code == 2
    (line,) = lines(err)
    assert f"{suite}:" in line and "Suturin" in line and "did you mean 'Suturing'" in line, line


def test_a_full_run_folder_is_named(env, data_root, capsys, monkeypatch):  # noqa: F811
    import errno
    import os

    from gesturebench import results

    real = results.atomic_write_json if hasattr(results, "atomic_write_json") else None
    from gesturebench import cache as cache_module

    real_replace = os.replace

    def full_disk(src, dst, *args, **kwargs):
        if str(dst).endswith("result.json"):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real_replace(src, dst, *args, **kwargs)

    monkeypatch.setattr(cache_module.os, "replace", full_disk)
    suite = write_suite(env / "s.yaml", data_root, folds="[B]")
    code, _, err = cli(capsys, "run", str(suite), "--out", "run")
    assert code == 2, err
    (line,) = lines(err)
    assert "no space left on device" in line and "run/results/" in line, line
    assert "plugin" not in line
    del real


# ---- an empty transcription is a data error ---------------------------------------------------


@pytest.mark.parametrize("video", ["Suturing_B001", "Suturing_C001"])  # test, then training
def test_an_empty_transcription_is_a_data_error_at_inspect_and_at_plan_time(
        env, capsys, video):  # noqa: F811
    from gesturebench.testing import make_tiny_jigsaws

    root = make_tiny_jigsaws(env / "JIGSAWS")
    (transcription,) = [p for p in root.rglob(f"{video}.txt") if p.parent.name == "transcriptions"]
    transcription.write_text("")
    code, out, err = cli(capsys, "data", "inspect", "--dataset", "jigsaws", "--root", str(root),
                         "--json")
    assert code == 2 and out == ""
    (line,) = lines(err)
    assert f"{transcription}:1: empty transcription" in line, line
    suite = write_suite(env / "s.yaml", root, folds="[B]")
    code, _, err = cli(capsys, "run", str(suite), "--out", "run")
    assert code == 2 and str(transcription) in err
    assert not (env / "run").exists()


def test_a_video_whose_labels_are_all_unlabeled_is_refused_by_the_core(env, capsys,  # noqa: F811
                                                                      monkeypatch):
    """Whatever the loader: the plan refuses a video without one labelled frame."""
    import numpy as np

    from gesturebench.errors import DataError
    from gesturebench.interfaces import UNLABELED
    from gesturebench.stages.plan import check_labelled

    class V:
        id, path = "v1", Path("/data/v1.mp4")

    check_labelled(V(), np.array([UNLABELED, 3, UNLABELED]))
    with pytest.raises(DataError, match="/data/v1.mp4: video v1 has no labelled frame"):
        check_labelled(V(), np.full(5, UNLABELED))


class _UnbuildableExecutorPlugin:
    @hookimpl
    def gesturebench_register_executors(self, register: Any) -> None:
        register("needs-package", f"{__name__}:needs_package",
                 summary="an executor whose package is not installed (test)")


def needs_package(**options: Any) -> Executor:
    from gesturebench.errors import GestureBenchError

    raise GestureBenchError("the needs-package executor needs clusterlib: pip install it")


def test_a_dry_run_without_the_executors_package_plans_here_and_says_so(env, data_root,  # noqa: F811
                                                                        capsys):
    plugins.host().register(_UnbuildableExecutorPlugin(), "needs-package")
    suite = write_suite(env / "s.yaml", data_root, folds="[B]")
    code, out, _ = cli(capsys, "run", str(suite), "--dry-run", "--json", "--executor",
                       "needs-package")
    assert code == 0
    doc = json.loads(out)
    assert any("planned for auto on this host" in n and "clusterlib" in n for n in doc["notes"])
    code, _, err = cli(capsys, "run", str(suite), "--out", "run", "--executor", "needs-package")
    assert code == 2 and "clusterlib" in err and not (env / "run").exists()


def test_a_run_refused_for_an_executor_option_typo_leaves_no_folder(env, data_root,  # noqa: F811
                                                                    capsys):
    suite = write_suite(env / "s.yaml", data_root, folds="[B]")
    code, _, err = cli(capsys, "run", str(suite), "--out", "deep/run", "--executor-option",
                       "partitoin=gpu")
    assert code == 2 and "partitoin" in err
    assert not (env / "deep").exists()


@pytest.mark.parametrize("argv", [
    ["--executor-option", "partitoin=gpu"],
    ["--executor", "slurm", "--executor-option", "gpu=1"],
    ["--executor", "slrum"],
    ["--executor", "local", "--executor-option", "workers=two"],
])
def test_a_dry_run_refuses_executor_typos_too(env, data_root, capsys, argv):  # noqa: F811
    """A dry run is where a user checks a command before submitting it: a misspelt executor
    or option fails there in one line, as the real run would, not as a note."""
    suite = write_suite(env / "s.yaml", data_root, folds="[B]")
    for extra in ([], ["--json"]):
        code, out, err = cli(capsys, "run", str(suite), "--dry-run", *extra, *argv)
        assert code == 2 and out == ""
        assert err.startswith("error: ") and len(err.strip().splitlines()) == 1, err
        assert argv[-1].split("=")[0] in err
