"""The per-cell result document (``RUN_DIR/results/.../result.json``) and the run manifest.

One result is one (experiment, condition, encoder, task, fold, seed). ``report`` reads only
these files, so everything a table needs is in them.
"""

from __future__ import annotations

import json
import platform
import re
from pathlib import Path
from typing import Any

from gesturebench import __version__
from gesturebench.cache import atomic_write_json
from gesturebench.errors import GestureBenchError

SCHEMA_VERSION = 1
RESULTS_DIR = "results"
MANIFEST = "manifest.json"


def slug(text: str) -> str:
    """A path-safe rendering of a cell component (``gestures=G1-G5`` stays readable)."""
    return re.sub(r"[^A-Za-z0-9_.=+-]+", "_", text).strip("_") or "_"


def result_path(run_dir: Path, cell: dict[str, Any]) -> Path:
    parts = [cell["experiment"], *cell["condition"].split("/")[1:], cell["task"],
             f"fold={cell['fold']}", f"seed={cell['seed']}"]
    return Path(run_dir, RESULTS_DIR, *(slug(p) for p in parts), "result.json")


def environment_versions(plugins: dict[str, str | None]) -> dict[str, Any]:
    """Versions that can change a number: ours, the plugins', torch's, the GPU's."""
    out: dict[str, Any] = {"gesturebench": __version__, "plugins": plugins,
                           "python": platform.python_version(), "torch": None, "cuda": None,
                           "gpu": None}
    try:
        import torch

        out["torch"] = torch.__version__
        out["cuda"] = torch.version.cuda if torch.cuda.is_available() else None
        out["gpu"] = torch.cuda.get_device_name(0) if torch.cuda.is_available() else None
    except ImportError:  # pragma: no cover
        pass
    return out


def write_result(run_dir: Path, doc: dict[str, Any]) -> Path:
    path = result_path(run_dir, doc["cell"])
    atomic_write_json(path, doc)
    return path


def load_results(run_dir: Path, *, include_failed: bool = False) -> list[dict[str, Any]]:
    """Every result document under ``run_dir/results``; one-line error for a bad file."""
    root = Path(run_dir) / RESULTS_DIR
    docs = []
    for path in sorted(root.rglob("result.json")):
        try:
            doc = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise GestureBenchError(f"{path}: not a result file: {exc}") from None
        if doc.get("schema_version") != SCHEMA_VERSION:
            raise GestureBenchError(f"{path}: schema_version {doc.get('schema_version')!r}, "
                                    f"expected {SCHEMA_VERSION}")
        if doc.get("status", "ok") != "ok" and not include_failed:
            continue
        docs.append(doc)
    return docs
