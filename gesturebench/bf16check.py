"""Whether this machine computes bf16 correctly, by a self-test that runs in a child process.

Why: a CPU can advertise fast bf16 and still compute it wrongly. On an AMD EPYC with
AVX-512-BF16 and no AMX, torch 2.14.1's oneDNN bf16 ``Conv3d`` backward corrupts the heap: the
process aborts ("double free or corruption"), hangs, or survives with wrong gradients. So
``precision: auto`` picks bf16 for a kind of work only where the kernels of that work passed
this test here, and an explicit ``bf16`` is refused where they did not
(:func:`gesturebench.device.resolve_precision`).

The test runs each kernel in fp32 and twice in bf16 autocast, in a child process that may crash
or hang without harm: a case that kills its child, or runs past :data:`CASE_TIMEOUT_S`, fails,
and the remaining cases go on in a fresh child. The verdict is cached per machine (CPU model and
flags), torch version and :data:`CHECK_VERSION`, in
``$GESTUREBENCH_MACHINE_DIR`` (default ``~/.cache/gesturebench/machine``), so it runs once per machine.
"""

from __future__ import annotations

import contextlib
import functools
import json
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from gesturebench.errors import GestureBenchError

Work = Literal["inference", "training", "training-3d"]
#: what each kind of work means; plugins name one where they declare a precision option
WORKS: dict[str, str] = {
    "inference": "forward passes: feature extraction, 2D and 3D convolutions, attention",
    "training": "forward and backward passes of linear, attention, 1D and 2D convolution "
                "layers (CLIP and Bridge-Prompt tuning, heads)",
    "training-3d": "training that includes 3D convolutions (I3D and 3D-ResNet tuning)",
}
CHECK_VERSION = 1
CASE_TIMEOUT_S = 120.0
#: relative Frobenius error of bf16 against fp32 above which a result is wrong (bf16 keeps
#: 8 bits: honest kernels stay near 0.5 %)
TOLERANCE = 0.03
MACHINE_DIR_ENV = "GESTUREBENCH_MACHINE_DIR"


@dataclass(frozen=True)
class Case:
    """One kernel: built from a seed, run forward (and backward)."""

    name: str
    describe: str
    conv3d: bool


CASES: tuple[Case, ...] = (
    Case("matmul", "Linear 256->256 on (64, 256)", False),
    Case("attention", "scaled dot-product attention (2, 4, 64, 32)", False),
    Case("conv1d-dilated", "Conv1d 64->64, kernel 3, dilation 8 on (1, 64, 512)", False),
    Case("conv2d-stem", "Conv2d 3->64, kernel 7, stride 2 on (2, 3, 64, 64)", False),
    Case("conv3d-stem", "Conv3d 3->64, kernel (5, 7, 7), stride (1, 2, 2) on (2, 3, 4, 64, 64)",
         True),
    Case("conv3d-stem-k7", "Conv3d 3->64, kernel 7, stride (1, 2, 2) on (2, 3, 4, 64, 64)", True),
    Case("conv3d-temporal", "Conv3d 64->64, kernel (3, 1, 1) on (2, 64, 4, 16, 16)", True),
    Case("conv3d-spatial", "Conv3d 64->64, kernel (1, 3, 3) on (2, 64, 4, 16, 16)", True),
)


def needs(work: str) -> list[tuple[str, str]]:
    """The ``(case, mode)`` checks that ``work`` needs to pass."""
    if work not in WORKS:
        raise GestureBenchError(f"unknown kind of work {work!r}; known: {', '.join(WORKS)}")
    if work == "inference":
        return [(c.name, "forward") for c in CASES]
    return [(c.name, "backward") for c in CASES if work == "training-3d" or not c.conv3d]


# ---- the child ------------------------------------------------------------------------------


def _build(name: str) -> tuple[Any, Any]:
    """``(module or callable, input)`` of one case, from a fixed seed."""
    import torch
    import torch.nn.functional as F

    torch.manual_seed(0)
    if name == "matmul":
        return torch.nn.Linear(256, 256), torch.randn(64, 256)
    if name == "attention":
        def attend(x: Any) -> Any:
            return F.scaled_dot_product_attention(x, x.flip(-2), x.roll(1, -1))
        return attend, torch.randn(2, 4, 64, 32)
    if name == "conv1d-dilated":
        return torch.nn.Conv1d(64, 64, 3, dilation=8, padding=8), torch.randn(1, 64, 512)
    if name == "conv2d-stem":
        return torch.nn.Conv2d(3, 64, 7, stride=2, padding=3), torch.randn(2, 3, 64, 64)
    if name == "conv3d-stem":
        return (torch.nn.Conv3d(3, 64, (5, 7, 7), stride=(1, 2, 2), padding=(2, 3, 3)),
                torch.randn(2, 3, 4, 64, 64))
    if name == "conv3d-stem-k7":
        return (torch.nn.Conv3d(3, 64, 7, stride=(1, 2, 2), padding=3),
                torch.randn(2, 3, 4, 64, 64))
    if name == "conv3d-temporal":
        return (torch.nn.Conv3d(64, 64, (3, 1, 1), padding=(1, 0, 0)),
                torch.randn(2, 64, 4, 16, 16))
    if name == "conv3d-spatial":
        return (torch.nn.Conv3d(64, 64, (1, 3, 3), padding=(0, 1, 1)),
                torch.randn(2, 64, 4, 16, 16))
    raise KeyError(name)


def _run(name: str, mode: str, bf16: bool) -> list[Any]:
    """The case's output (and, for ``backward``, the input's and parameters' gradients)."""
    import torch

    fn, x = _build(name)
    params = list(fn.parameters()) if isinstance(fn, torch.nn.Module) else []
    x.requires_grad_(mode == "backward")
    context = (torch.autocast("cpu", dtype=torch.bfloat16) if bf16
               else contextlib.nullcontext())
    with torch.set_grad_enabled(mode == "backward"), context:
        y = fn(x)
    out = [y.detach().float()]
    if mode == "backward":
        upstream = torch.randn(y.shape, generator=torch.Generator().manual_seed(1))
        (y.float() * upstream).sum().backward()
        out += [x.grad.float()] + [p.grad.float() for p in params]
    return out


def _error(reference: list[Any], other: list[Any]) -> float:
    import torch

    worst = 0.0
    for a, b in zip(reference, other, strict=True):
        if not torch.isfinite(b).all():
            return float("inf")
        worst = max(worst, float((a - b).norm() / a.norm().clamp_min(1e-12)))
    return worst


def child_main(checks: list[tuple[str, str]]) -> None:
    """Run ``checks`` in order, printing one JSON line before and after each (the parent
    blames the last one started if this process dies)."""
    def say(**fields: Any) -> None:
        sys.stdout.write(json.dumps(fields) + "\n")
        sys.stdout.flush()

    for name, mode in checks:
        say(event="start", case=name, mode=mode)
        reference = _run(name, mode, bf16=False)
        error = max(_error(reference, _run(name, mode, bf16=True)) for _ in range(2))
        say(event="done", case=name, mode=mode, error=error)


# ---- the parent -----------------------------------------------------------------------------


def machine_identity() -> dict[str, Any]:
    """What decides which kernels run: the CPU and torch."""
    import platform

    import torch

    model, flags = platform.processor(), []
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name") and model in ("", platform.machine()):
                model = line.split(":", 1)[1].strip()
            elif line.startswith("flags") and not flags:
                flags = sorted(line.split(":", 1)[1].split())
    return {"cpu": model, "flags": flags, "machine": platform.machine(),
            "torch": torch.__version__,
            "capability": str(torch.backends.cpu.get_cpu_capability()),
            "check": CHECK_VERSION}


def machine_dir() -> Path:
    """Where verdicts live: a property of the machine, not of a run's cache (``--cache``)."""
    return Path(os.environ.get(MACHINE_DIR_ENV) or
                Path.home() / ".cache" / "gesturebench" / "machine")


def _verdict_path(identity: dict[str, Any]) -> Path:
    from gesturebench.cache import content_key

    return machine_dir() / f"bf16-selftest-{content_key(identity)[:16]}.json"


def _signal_name(code: int) -> str:
    with contextlib.suppress(ValueError):
        return f"signal {signal.Signals(-code).name}"
    return f"exit code {code}"


#: the child's program: it runs the checks given as JSON in ``sys.argv[1]``
CHILD = ("import json, sys; from gesturebench.bf16check import child_main; "
         "child_main([tuple(c) for c in json.loads(sys.argv[1])])")


def _spawn(checks: list[tuple[str, str]], timeout: float, child: str
           ) -> tuple[dict[tuple[str, str], Any], tuple[str, str] | None, str]:
    """Run ``checks`` in one child: ``(results so far, the check it died in, how)``."""
    env = dict(os.environ, MALLOC_PERTURB_="165",  # a corrupted heap shows sooner
               PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
    proc = subprocess.Popen([sys.executable, "-c", child, json.dumps(checks)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                            start_new_session=True)
    lines: queue.Queue[str | None] = queue.Queue()

    def read() -> None:
        for line in proc.stdout:  # type: ignore[union-attr]
            lines.put(line)
        lines.put(None)

    threading.Thread(target=read, daemon=True).start()
    results: dict[tuple[str, str], Any] = {}
    current: tuple[str, str] | None = None
    how = ""
    try:
        while True:
            try:
                line = lines.get(timeout=timeout)
            except queue.Empty:
                how = f"did not finish in {timeout:.0f} s (hung)"
                break
            if line is None:
                break
            with contextlib.suppress(ValueError):
                msg = json.loads(line)
                if msg["event"] == "start":
                    current = (msg["case"], msg["mode"])
                else:
                    results[(msg["case"], msg["mode"])] = msg["error"]
                    current = None
    finally:
        if proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
        code_ = proc.wait()
        stderr = (proc.stderr.read() if proc.stderr else "").strip().splitlines()  # type: ignore[union-attr]
    if not how and current is not None:
        tail = f": {stderr[-1][:200]}" if stderr else ""
        how = f"killed the process ({_signal_name(code_)}){tail}"
    elif not how and code_ != 0:  # died outside a case (torch failed to import, say)
        current = current or (checks[len(results)] if len(results) < len(checks) else None)
        how = f"the self-test process failed ({_signal_name(code_)})"
    return results, current, how


def run_selftest(timeout: float = CASE_TIMEOUT_S, child: str = CHILD,
                 cases: tuple[Case, ...] = CASES) -> dict[str, Any]:
    """Run every check, each crash or hang failing its check and the rest going on."""
    todo = [(c.name, mode) for c in cases for mode in ("forward", "backward")]
    checks: dict[str, dict[str, Any]] = {}
    started = time.monotonic()
    while todo:
        results, died_in, how = _spawn(todo, timeout, child)
        for (name, mode), error in results.items():
            ok = error <= TOLERANCE
            finite = error != float("inf")
            wrong = f"is {error:.1%} off fp32" if finite else "gives non-finite values"
            checks[f"{name}/{mode}"] = {"ok": ok, "error": error if finite else None,
                                        "reason": None if ok else wrong}
        done = set(results)
        if died_in is not None:
            checks[f"{died_in[0]}/{died_in[1]}"] = {"ok": False, "error": None, "reason": how}
            done.add(died_in)
        elif not results:  # nothing ran and nobody to blame: stop rather than loop
            for name, mode in todo:
                checks[f"{name}/{mode}"] = {"ok": False, "error": None, "reason": how or
                                            "the self-test process gave no answer"}
            break
        todo = [c for c in todo if c not in done]
    return {"checks": checks, "seconds": round(time.monotonic() - started, 2),
            "tolerance": TOLERANCE}


@dataclass(frozen=True)
class Verdict:
    """bf16 on this machine for one kind of work: correct or not, and why not."""

    work: str
    ok: bool
    reason: str = ""


def _describe(case: str) -> str:
    return next((c.describe for c in CASES if c.name == case), case)


def verdict_of(record: dict[str, Any], work: str) -> Verdict:
    """The verdict of a self-test record for ``work``: every check it needs must pass."""
    for name, mode in needs(work):
        check = record["checks"].get(f"{name}/{mode}")
        if check is None:
            return Verdict(work, False, f"{_describe(name)} {mode} was not tested")
        if not check["ok"]:
            return Verdict(work, False, f"bf16 {_describe(name)} {mode} {check['reason']}")
    return Verdict(work, True)


def _load(path: Path, identity: dict[str, Any]) -> dict[str, Any] | None:
    """A cached record, or ``None`` if absent or damaged (then it is run again)."""
    try:
        record = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(record, dict) or record.get("identity") != identity or not isinstance(
            record.get("checks"), dict):
        return None
    if not all(isinstance(v, dict) and isinstance(v.get("ok"), bool)
               for v in record["checks"].values()):
        return None
    if not {f"{c.name}/{m}" for c in CASES for m in ("forward", "backward")} <= set(
            record["checks"]):
        return None  # made by another set of cases: test again
    return record


_MEMO: dict[str, dict[str, Any]] = {}


def selftest_record(*, recheck: bool = False,
                    run: Callable[[], dict[str, Any]] | None = None) -> dict[str, Any]:
    """This machine's self-test record: from the file cache, else ``run`` (default
    :func:`run_selftest`) now, and cached."""
    from gesturebench.cache import atomic_write_json

    identity = machine_identity()
    path = _verdict_path(identity)
    memo_key = str(path)
    if not recheck and memo_key in _MEMO:
        return _MEMO[memo_key]
    record = None if recheck else _load(path, identity)
    if record is None:
        record = {"identity": identity, **(run or run_selftest)(), "checked": time.strftime("%Y-%m-%dT%H:%M:%S")}
        try:
            atomic_write_json(path, record)
        except OSError as exc:  # unwritable: kept for this process only, and said so
            import warnings

            from gesturebench.errors import GestureBenchWarning

            warnings.warn(f"cannot save the bf16 self-test verdict at {path} "
                          f"({exc.strerror or exc}; is ${MACHINE_DIR_ENV} a folder?): it runs "
                          "again in the next process", GestureBenchWarning, stacklevel=2)
    record["path"] = str(path)
    _MEMO[memo_key] = record
    return record


@functools.cache
def _cpu_verdict(work: str) -> Verdict:
    return verdict_of(selftest_record(), work)


def cpu_bf16_verdict(work: str) -> Verdict:
    """Whether bf16 ``work`` computes correctly on this CPU (self-test, cached)."""
    needs(work)  # an unknown work fails here, not after a self-test
    return _cpu_verdict(work)


def forget() -> None:
    """Drop this process's memo (tests, and ``doctor --recheck``)."""
    _MEMO.clear()
    _cpu_verdict.cache_clear()
