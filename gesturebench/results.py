"""The per-cell result document (``RUN_DIR/results/.../result.json``) and the run manifest.

One result is one (experiment, condition, encoder, task, fold, seed). ``report`` reads only
these files, so everything a table needs is in them.
"""

from __future__ import annotations

import hashlib
import json
import platform
import re
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from gesturebench import __version__
from gesturebench.cache import atomic_write_json
from gesturebench.errors import GestureBenchError

#: The version of :class:`ResultDoc`. 2: ``keyed_by_name``, per-gesture frame F1, key inputs
#: by content. Version 1 files are read by mapping them (:func:`upgrade`).
SCHEMA_VERSION = 2
READABLE_VERSIONS = (1, 2)
RESULTS_DIR = "results"
MANIFEST = "manifest.json"


class _Doc(BaseModel):
    model_config = ConfigDict(extra="forbid", populate_by_name=True, protected_namespaces=())


class CellDoc(_Doc):
    """Which cell a result is: experiment, condition, encoder, task, fold, seed."""

    experiment: str
    table: str | None = None
    protocol: str
    encoder: str
    encoder_label: str | None = None
    head: str
    dataset: str
    task: str
    fold: str
    seed: int
    axes: dict[str, Any] = Field(default_factory=dict)
    condition: str

    @field_validator("table", "fold", mode="before")
    @classmethod
    def _number_to_str(cls, value: Any) -> Any:  # ``table: 3`` and ``fold: 1`` are fine too
        return str(value) if isinstance(value, int) and not isinstance(value, bool) else value


class MetricsDoc(_Doc):
    """Scores in percent: pooled over the fold's frames, averaged per video, per gesture."""

    model_config = ConfigDict(extra="allow", populate_by_name=True)
    pooled: dict[str, float | None]
    per_video: dict[str, float | None] = Field(default_factory=dict)
    per_gesture: dict[str, float | None] = Field(default_factory=dict, alias="per_gesture_f1@10")
    per_gesture_frame: dict[str, float | None] = Field(default_factory=dict,
                                                       alias="per_gesture_frame_f1")


class GesturesDoc(_Doc):
    seen: list[str] | None = None
    unseen: list[str] = Field(default_factory=list)
    all_seen: bool = False


class ResultDoc(_Doc):
    """One ``result.json``: written by the runner and read by ``report`` through this model."""

    model_config = ConfigDict(extra="allow", populate_by_name=True, protected_namespaces=())
    schema_version: int = SCHEMA_VERSION
    suite: str = ""
    status: str = "ok"
    error: str | None = None
    cell: CellDoc
    cell_key: str = ""
    config: dict[str, Any] = Field(default_factory=dict)
    gestures: GesturesDoc = Field(default_factory=GesturesDoc)
    split_hash: str | None = None
    fold: dict[str, list[str]] = Field(default_factory=dict)
    tuning_split_hash: str | None = None
    tuning: dict[str, Any] | None = None
    upstream: dict[str, Any] = Field(default_factory=dict)
    features: dict[str, str] = Field(default_factory=dict)
    weights: Any = None
    weights_sha256: str | None = None
    keyed_by_name: bool = False  #: the encoder could not be built: keys are name-based
    versions: dict[str, Any] = Field(default_factory=dict)
    timings: dict[str, float] = Field(default_factory=dict)
    synthetic: bool = False
    n_test_videos: int | None = None
    #: the device, the CPU, the precisions used and what bf16 may be used for here
    numerics: dict[str, Any] = Field(default_factory=dict)
    metrics: MetricsDoc | None = None  #: ``None`` for a failed cell
    #: ``predictions/<score key>.npz`` in the run folder (:mod:`gesturebench.segmentations`)
    predictions: str | None = None

    def to_json(self) -> dict[str, Any]:
        return self.model_dump(mode="json", by_alias=True)


class ManifestCell(_Doc):
    """One cell of a run: its name, how it ended and its result file (relative to the run)."""

    model_config = ConfigDict(extra="allow")
    name: str
    status: str
    result: str


class RunManifest(_Doc):
    """``RUN_DIR/manifest.json``: the run's record, written by the runner as it starts
    (``running``: a killed run leaves it so, and ``report`` says the run is unfinished), and
    again when it is ``interrupted`` or ``finished``."""

    suite: str
    suite_file: str
    suite_config: dict[str, Any]
    gesturebench: str = __version__
    device: str
    executor: str
    cache: str
    seconds: float
    stages: dict[str, int]  #: stages per kind
    state: Literal["running", "interrupted", "finished"]
    cells: list[ManifestCell]  #: the cells ``report`` shows
    failed_stages: dict[str, str] = Field(default_factory=dict)  #: stage key → one-line error
    #: the stages computed by this run (``None``: an executor that runs them elsewhere)
    executed_stages: list[str] | None = None
    key_inputs: dict[str, dict[str, Any]] = Field(default_factory=dict)
    warnings: list[str] = Field(default_factory=list)
    logs: dict[str, str] = Field(default_factory=dict)  #: failed stage key → its log file

    def to_json(self) -> dict[str, Any]:
        return self.model_dump(mode="json")


def upgrade(data: dict[str, Any]) -> dict[str, Any]:
    """Map an older result document onto the current schema (version 1 lacks only optional
    fields)."""
    return {**data, "schema_version": SCHEMA_VERSION}


def parse_result_doc(data: Any, where: Path | str) -> ResultDoc:
    """Validate one decoded result document; any problem is one line naming ``where``."""
    if not isinstance(data, dict):
        raise GestureBenchError(f"{where}: malformed result: expected a JSON object")
    version = data.get("schema_version")
    if version not in READABLE_VERSIONS:
        raise GestureBenchError(f"{where}: unsupported result schema_version {version!r} "
                                f"(this gesturebench reads versions "
                                f"{', '.join(map(str, READABLE_VERSIONS))})")
    try:
        doc = ResultDoc.model_validate(upgrade(data))
    except ValidationError as exc:
        first = exc.errors()[0]
        loc = ".".join(str(p) for p in first["loc"]) or "(top level)"
        raise GestureBenchError(f"{where}: malformed result: {loc}: {first['msg']}") from None
    if doc.status == "ok" and doc.metrics is None:
        raise GestureBenchError(f"{where}: malformed result: metrics: missing for a cell with "
                                "status ok")
    return doc


_UNSAFE = re.compile(r"[^A-Za-z0-9_.=+-]+")
_MAX_PART = 120


def slug(text: Any) -> str:
    """A path-safe rendering of one path component (``gestures=G1-G5`` stays readable).

    Result paths are built from suite values (experiment names, encoder labels, axis values),
    so this never returns ``.``, ``..``, an empty or absolute part, or one longer than 120
    characters: no suite value can lead a write outside the run folder. A value that had to be
    changed gets a short hash of itself, so two values that differ only in what was changed
    never share a file."""
    text = str(text)
    safe = _UNSAFE.sub("_", text).strip("_").lstrip(".")
    if not safe or safe != text or len(safe) > _MAX_PART:
        digest = hashlib.sha256(text.encode("utf-8", "surrogatepass")).hexdigest()[:8]
        safe = f"{safe[:_MAX_PART - 9] or '_'}~{digest}"
    return safe


def result_path(run_dir: Path, cell: dict[str, Any]) -> Path:
    """``RUN_DIR/results/<experiment>/<condition parts>/<task>/fold=F/seed=S/result.json``;
    every part goes through :func:`slug`, so the path stays inside ``RUN_DIR/results``."""
    parts = [cell["experiment"], *str(cell["condition"]).split("/")[1:], cell["task"],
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


def write_result(run_dir: Path, doc: ResultDoc | dict[str, Any]) -> Path:
    """Write ``doc`` (validated through :class:`ResultDoc`) atomically."""
    checked = (doc if isinstance(doc, ResultDoc) else ResultDoc.model_validate(doc)).to_json()
    path = result_path(run_dir, checked["cell"])
    atomic_write_json(path, checked)
    return path


def load_results(run_dir: Path, *, include_failed: bool = False) -> list[dict[str, Any]]:
    """Every result document under ``run_dir/results``; one-line error for a bad file."""
    root = Path(run_dir) / RESULTS_DIR
    docs = []
    for path in sorted(root.rglob("result.json")):
        try:
            data = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise GestureBenchError(f"{path}: not a result file: {exc}") from None
        doc = parse_result_doc(data, path).to_json()
        if doc.get("status", "ok") != "ok" and not include_failed:
            continue
        docs.append(doc)
    return docs
