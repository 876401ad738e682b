"""Multi-GPU tuning: run one tune stage under ``torchrun`` (DDP), rank 0 writes the entry.

``launch`` writes the stage to a JSON file and starts ``torchrun --standalone
--nproc_per_node N -m gesturebench.stages.work FILE CACHE DEVICE``; every rank runs the same
tune code (:func:`gesturebench.stages.work.main`), which joins the process group from
torchrun's environment.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from gesturebench.errors import GestureBenchError
from gesturebench.stages.specs import Stage

#: the module torchrun runs on every rank
RANK_MODULE = "gesturebench.stages.work"


def launch(stage: Stage, cache_root: str, device: str, nproc: int) -> None:
    torchrun = shutil.which("torchrun")
    cmd = [torchrun] if torchrun else [sys.executable, "-m", "torch.distributed.run"]
    with tempfile.TemporaryDirectory() as tmp:
        spec = Path(tmp) / "stage.json"
        spec.write_text(stage.model_dump_json())
        cmd += ["--standalone", f"--nproc_per_node={nproc}", "-m", RANK_MODULE,
                str(spec), cache_root, device]
        done = subprocess.run(cmd)
    if done.returncode != 0:
        raise GestureBenchError(f"{stage.label}: torchrun exited with {done.returncode}")


def read_stage(path: str | Path) -> Stage:
    """The stage :func:`launch` wrote."""
    return Stage.model_validate_json(Path(path).read_text())
