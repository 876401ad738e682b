"""The precision that ``auto`` picks, and the bf16 self-test behind it.

Faked: the CPU's capability (fast bf16 or not) and the self-test's verdicts, so that an Intel
machine with AMX, an AMD EPYC whose bf16 Conv3d backward corrupts memory, and a CPU without
bf16 are each tested on any machine. Real: the self-test on the machine at hand, and children
that crash or hang, which it must survive.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from gesturebench import bf16check, device
from gesturebench.bf16check import CASES, needs, verdict_of
from gesturebench.cli import main
from gesturebench.device import PrecisionError, resolve_precision

ALL_PASS = {f"{c.name}/{m}": {"ok": True, "error": 0.003, "reason": None}
            for c in CASES for m in ("forward", "backward")}
#: what an AMD EPYC with AVX-512-BF16 and torch 2.14.1 gives: 3D convolution backward breaks
AMD_LIKE = {**ALL_PASS,
            "conv3d-stem-k7/backward": {"ok": False, "error": None,
                                        "reason": "killed the process (signal SIGABRT)"}}


@pytest.fixture
def machine(monkeypatch, tmp_path):
    """``machine(fast=..., checks=...)`` fakes the CPU and the self-test's record."""
    def fake(*, fast: bool, checks: dict) -> None:
        bf16check.forget()
        monkeypatch.setenv("GESTUREBENCH_MACHINE_DIR", str(tmp_path / "machine"))
        monkeypatch.setattr(device, "cpu_has_bf16", lambda: fast)
        monkeypatch.setattr(bf16check, "run_selftest",
                            lambda *a, **k: {"checks": checks, "seconds": 0.0})

    yield fake
    bf16check.forget()


def test_intel_with_amx_uses_bf16_for_every_work(machine) -> None:
    machine(fast=True, checks=ALL_PASS)
    for work in bf16check.WORKS:
        assert resolve_precision("cpu", "auto", work) == "bf16"
        assert resolve_precision("cpu", "bf16", work) == "bf16"


def test_amd_with_broken_conv3d_backward_trains_3d_cnns_in_fp32(machine) -> None:
    machine(fast=True, checks=AMD_LIKE)
    assert resolve_precision("cpu", "auto", "inference") == "bf16"
    assert resolve_precision("cpu", "auto", "training") == "bf16"
    assert resolve_precision("cpu", "auto", "training-3d") == "fp32"
    with pytest.raises(PrecisionError) as exc:
        resolve_precision("cpu", "bf16", "training-3d")
    message = str(exc.value)
    assert "\n" not in message and "Conv3d" in message and "SIGABRT" in message
    assert resolve_precision("cpu", "fp32", "training-3d") == "fp32"


def test_a_cpu_without_bf16_picks_fp32_and_honours_a_correct_explicit_bf16(machine) -> None:
    machine(fast=False, checks=ALL_PASS)
    assert {resolve_precision("cpu", "auto", w) for w in bf16check.WORKS} == {"fp32"}
    assert resolve_precision("cpu", "bf16", "training") == "bf16"  # slow, but correct


def test_gpu_kernels_are_not_self_tested(machine, monkeypatch) -> None:
    machine(fast=True, checks=AMD_LIKE)
    monkeypatch.setattr(device, "bf16_supported", lambda dev: True)
    assert resolve_precision("cuda", "bf16", "training-3d") == "bf16"


def test_each_work_needs_its_own_checks() -> None:
    record = {"checks": AMD_LIKE}
    assert verdict_of(record, "inference").ok and verdict_of(record, "training").ok
    assert not verdict_of(record, "training-3d").ok
    assert not verdict_of({"checks": {}}, "inference").ok  # untested is not correct
    assert all(mode == "forward" for _, mode in needs("inference"))
    with pytest.raises(Exception, match="unknown kind of work"):
        needs("trainng")


def test_the_verdict_is_cached_per_machine_and_a_damaged_file_is_rerun(tmp_path,
                                                                        monkeypatch) -> None:
    monkeypatch.setenv("GESTUREBENCH_MACHINE_DIR", str(tmp_path))
    bf16check.forget()
    runs = []

    def fake_run() -> dict:
        runs.append(1)
        return {"checks": ALL_PASS, "seconds": 0.0}

    first = bf16check.selftest_record(run=fake_run)
    bf16check.forget()
    assert bf16check.selftest_record(run=fake_run)["checks"] == first["checks"]
    assert len(runs) == 1  # read back from the file
    path = Path(first["path"])
    assert path.parent == tmp_path and first["identity"]["torch"]
    for damage in ("{not json", json.dumps({"identity": {"cpu": "other"}, "checks": {}}),
                   json.dumps({**json.loads(path.read_text()), "checks": {"x": {"ok": 1}}})):
        path.write_text(damage)
        bf16check.forget()
        bf16check.selftest_record(run=fake_run)
        assert json.loads(path.read_text())["checks"] == ALL_PASS
    assert len(runs) == 4


def test_a_verdict_that_cannot_be_saved_is_warned(tmp_path, monkeypatch) -> None:
    from gesturebench.errors import GestureBenchWarning

    (tmp_path / "a-file").write_text("")
    monkeypatch.setenv("GESTUREBENCH_MACHINE_DIR", str(tmp_path / "a-file"))
    bf16check.forget()
    with pytest.warns(GestureBenchWarning, match=r"cannot save the bf16 self-test verdict at "
                                                 r".*a-file/bf16-selftest-.*: it runs again"):
        record = bf16check.selftest_record(run=lambda: {"checks": ALL_PASS, "seconds": 0.0})
    assert record["checks"] == ALL_PASS
    bf16check.forget()
    bf16check.forget()


CRASHING_CHILD = textwrap.dedent("""
    import json, os, sys, time
    for case, mode in [tuple(c) for c in json.loads(sys.argv[1])]:
        print(json.dumps({"event": "start", "case": case, "mode": mode}), flush=True)
        if case == "crash" and mode == "backward":
            sys.stderr.write("double free or corruption (!prev)\\n"); sys.stderr.flush()
            os.abort()
        if case == "hang" and mode == "forward":
            time.sleep(60)
        error = 0.5 if case == "wrong" else 0.001
        print(json.dumps({"event": "done", "case": case, "mode": mode, "error": error}),
              flush=True)
""")


def test_the_self_test_survives_a_crash_and_a_hang_and_blames_each_check() -> None:
    cases = tuple(bf16check.Case(n, n, False) for n in ("good", "crash", "hang", "wrong"))
    started = time.monotonic()
    record = bf16check.run_selftest(timeout=2.0, child=CRASHING_CHILD, cases=cases)
    checks = record["checks"]
    assert time.monotonic() - started < 30
    assert checks["good/forward"]["ok"] and checks["good/backward"]["ok"]
    assert checks["crash/forward"]["ok"]
    crash = checks["crash/backward"]
    assert not crash["ok"] and "SIGABRT" in crash["reason"] and "double free" in crash["reason"]
    assert not checks["hang/forward"]["ok"] and "hung" in checks["hang/forward"]["reason"]
    assert checks["hang/backward"]["ok"]  # the checks after a hang still ran, in a new child
    assert not checks["wrong/forward"]["ok"] and "50.0% off" in checks["wrong/forward"]["reason"]


def test_a_child_that_cannot_start_fails_every_check_once() -> None:
    cases = (bf16check.Case("a", "a", False),)
    record = bf16check.run_selftest(timeout=5.0, child="raise SystemExit(3)", cases=cases)
    assert [c["ok"] for c in record["checks"].values()] == [False, False]


def test_the_real_self_test_on_this_machine() -> None:
    """Runs once per session (conftest gives it a folder); whatever this CPU is, every check
    has a verdict, and ``auto`` follows it."""
    record = bf16check.selftest_record()
    assert set(record["checks"]) == {f"{c.name}/{m}" for c in CASES
                                     for m in ("forward", "backward")}
    for work in bf16check.WORKS:
        verdict = verdict_of(record, work)
        assert verdict.ok or verdict.reason
        want = "bf16" if verdict.ok and device.bf16_supported("cpu") else "fp32"
        assert resolve_precision("cpu", "auto", work) == want
    for name, check in record["checks"].items():
        assert check["ok"] == (check["error"] is not None
                               and check["error"] <= bf16check.TOLERANCE), name


def _fake_record(machine_dir: Path, checks: dict) -> None:
    """A verdict file that a child ``gesturebench`` process reads as this machine's."""
    identity = bf16check.machine_identity()
    path = machine_dir / bf16check._verdict_path(identity).name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"identity": identity, "checks": checks, "seconds": 0}))


def test_an_explicit_bf16_that_this_machine_computes_wrongly_is_refused_at_its_line(
        tiny_suite, tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.setenv("GESTUREBENCH_MACHINE_DIR", str(tmp_path / "machine"))
    monkeypatch.setenv("GESTUREBENCH_CACHE", str(tmp_path / "cache"))
    _fake_record(tmp_path / "machine", AMD_LIKE)
    bf16check.forget()
    suite = tiny_suite({"name": "i3d-r50", "weights": "random", "preset": "tiny",
                        "tuning": "supervised", "tune_precision": "bf16"})
    try:
        code = main(["run", str(suite), "--dry-run", "--device", "cpu"])
    finally:
        bf16check.forget()
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and f"{suite}:" in err[0] and "tune_precision" in err[0]
    assert "bf16 refused for training-3d" in err[0] and "Conv3d" in err[0]
    assert not (tmp_path / "cache" / "tuned").exists()


def test_doctor_shows_the_choice_and_why(tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.setenv("GESTUREBENCH_MACHINE_DIR", str(tmp_path))
    _fake_record(tmp_path, AMD_LIKE)
    monkeypatch.setattr(device, "cpu_has_bf16", lambda: True)
    bf16check.forget()
    try:
        assert main(["doctor", "--json", "--device", "cpu"]) == 0
    finally:
        bf16check.forget()
    report = json.loads(capsys.readouterr().out)
    assert report["precision"]["training-3d"]["auto"] == "fp32"
    assert "Conv3d" in report["precision"]["training-3d"]["reason"]
    assert report["precision"]["inference"]["auto"] == "bf16"
    assert report["selftest"]["checks"]["conv3d-stem-k7/backward"]["ok"] is False


def test_a_hanging_test_fails_within_its_bound_and_prints_its_stack(tmp_path) -> None:
    """The project's pytest settings (pytest-timeout): a test stuck in C code, as a kernel
    would be, still ends the run with every thread's stack."""
    (tmp_path / "test_stuck.py").write_text(textwrap.dedent("""
        import os

        def test_stuck_in_a_kernel():
            read_end, _ = os.pipe()
            os.read(read_end, 1)  # blocks in C, like a kernel that never returns
    """))
    started = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "pytest", "-p", "no:cacheprovider",
                           "-o", "timeout=3", "-o", "timeout_method=thread",
                           str(tmp_path / "test_stuck.py")],
                          capture_output=True, text=True, timeout=120, cwd=tmp_path)
    output = proc.stdout + proc.stderr
    assert proc.returncode != 0
    assert time.monotonic() - started < 60
    assert "Timeout" in output and "test_stuck_in_a_kernel" in output and "os.read" in output


def test_the_suite_sets_a_bound_on_every_test(pytestconfig) -> None:
    assert float(pytestconfig.getini("timeout")) > 0
    assert pytestconfig.getini("timeout_method") == "thread"
