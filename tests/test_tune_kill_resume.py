"""Tuning each 3D CNN ends normally on this CPU, whatever its bf16 kernels do, and a tuning
killed with SIGKILL and started again ends with the weights of one that never stopped."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

#: each 3D CNN with tiny-preset tuning options; its checkpoint file name in the work folder
ENCODERS = {
    "i3d-r50": ({"tuning": "supervised", "tune_batch_size": 2, "lr": 0.01, "epochs": 4},
                "supervised_tune.pt"),
    "resnet3d": ({"tuning": "supervised", "tune_batch_size": 2, "lr": 0.01, "epochs": 4},
                 "supervised_tune.pt"),
    "i3d-inception": ({"clip_batch": 2, "accumulation": 1, "lr": 0.01, "steps": 8,
                       "checkpoint_every": 1}, None),
    "r3d-50": ({"clip_batch": 2, "accumulation": 1, "lr": 0.01, "steps": 8,
                "checkpoint_every": 1}, None),
}

SCRIPT = textwrap.dedent("""
    import json, sys
    sys.path.insert(0, sys.argv[4])
    from test_encoders import tuning_data
    from gesturebench import create_encoder
    from gesturebench_pytorchvideo.encoder import state_sha256
    enc = create_encoder(sys.argv[1], weights="random", preset="tiny", **json.loads(sys.argv[2]))
    stats = enc.tune(tuning_data(), sys.argv[3])
    print(json.dumps({"sha": state_sha256(enc.net), "precision": stats.get("precision"),
                      "resumed": stats.get("resumed_from_step", stats.get("resumed_from_epoch"))}))
""")


def _tune(name: str, workdir: Path, kill_after_checkpoint: bool = False) -> dict | None:
    options, _ = ENCODERS[name]
    proc = subprocess.Popen([sys.executable, "-c", SCRIPT, name, json.dumps(options),
                             str(workdir), str(Path(__file__).parent)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if kill_after_checkpoint:
        deadline = time.monotonic() + 600
        while proc.poll() is None and time.monotonic() < deadline:
            if any(p.suffix == ".pt" for p in workdir.rglob("*.pt")):
                time.sleep(0.2)  # a step or two past the first checkpoint
                os.kill(proc.pid, signal.SIGKILL)
                proc.wait()
                return None
            time.sleep(0.02)
    out, err = proc.communicate(timeout=900)
    assert proc.returncode == 0, f"{name} tuning failed ({proc.returncode}): {err[-2000:]}"
    return json.loads(out.strip().splitlines()[-1])


@pytest.mark.slow
@pytest.mark.timeout(1800)
@pytest.mark.parametrize("name", list(ENCODERS))
def test_tuning_a_3d_cnn_survives_sigkill_and_resumes_to_the_same_weights(name: str,
                                                                          tmp_path) -> None:
    whole = _tune(name, tmp_path / "whole")
    assert whole["precision"] in ("fp32", "bf16")
    killed = tmp_path / "killed"
    _tune(name, killed, kill_after_checkpoint=True)
    resumed = _tune(name, killed)
    assert resumed["sha"] == whole["sha"], f"{name}: resumed weights differ ({resumed})"
