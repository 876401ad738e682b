"""Multi-GPU tuning: run one tune stage under ``torchrun`` (DDP), rank 0 writes the entry.

``launch`` writes the stage to a JSON file and starts ``torchrun --standalone
--nproc_per_node N -m gesturebench.stages.ddp FILE CACHE DEVICE``; every rank runs the same
tune code, which joins the process group from torchrun's environment.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tempfile
from dataclasses import asdict
from pathlib import Path

from gesturebench.errors import GestureBenchError
from gesturebench.stages.plan import Stage


def launch(stage: Stage, cache_root: str, device: str, nproc: int) -> None:
    torchrun = shutil.which("torchrun")
    cmd = [torchrun] if torchrun else [sys.executable, "-m", "torch.distributed.run"]
    with tempfile.TemporaryDirectory() as tmp:
        spec = Path(tmp) / "stage.json"
        spec.write_text(json.dumps(asdict(stage)))
        cmd += ["--standalone", f"--nproc_per_node={nproc}", "-m", "gesturebench.stages.ddp",
                str(spec), cache_root, device]
        done = subprocess.run(cmd)
    if done.returncode != 0:
        raise GestureBenchError(f"{stage.label}: torchrun exited with {done.returncode}")


def main(argv: list[str]) -> None:
    from gesturebench.cache import Cache
    from gesturebench.stages.work import StageWorker

    spec, cache_root, device = argv
    doc = json.loads(Path(spec).read_text())
    stage = Stage(**{**doc, "deps": tuple(doc["deps"])})
    StageWorker(cache_root, device)._tune(stage, Cache(cache_root))


if __name__ == "__main__":
    main(sys.argv[1:])
