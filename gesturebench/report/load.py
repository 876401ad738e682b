"""Read ``RUN_DIR/results/**/result.json`` into :class:`Result` records.

The report never runs a model: these files are its only input. They are read through the one
result model, :class:`gesturebench.results.ResultDoc`; older schema versions that it can map are
upgraded, any other is refused in one line.
"""

from __future__ import annotations

import json
import re
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from gesturebench.errors import GestureBenchError, GestureBenchWarning
from gesturebench.results import MANIFEST, MetricsDoc, parse_result_doc

RESULT_FILE = "result.json"


@dataclass(frozen=True)
class Result:
    """One result file: one (experiment, condition, encoder, task, fold, seed)."""

    path: Path
    experiment: str
    table: str | None
    protocol: str
    encoder: str
    encoder_label: str | None
    head: str
    dataset: str
    task: str
    fold: str
    seed: int
    axes: Mapping[str, Any]
    condition: str
    cell_key: str
    pooled: Mapping[str, float | None]
    per_video: Mapping[str, float | None]
    per_gesture: Mapping[str, float | None]  #: F1@10 per class, pooled counts
    seen: tuple[str, ...] | None  #: gestures the encoder was tuned on (None: not stated)
    unseen: tuple[str, ...]
    all_seen: bool
    synthetic: bool
    n_test_videos: int | None = None
    #: frame-wise F1 per class (2TP / (2TP + FP + FN) over the fold's frames)
    per_gesture_frame: Mapping[str, float | None] = field(default_factory=dict)
    status: str = "ok"  #: ``failed`` cells have no metrics; tables show them as missing
    error: str | None = None
    raw: Mapping[str, Any] = field(default_factory=dict, repr=False, compare=False)
    #: the cell's segmentations (:mod:`gesturebench.run.segmentations`), relative to the run
    #: folder, and (read by :func:`load_report_results`) its path; ``None``: not kept
    predictions_file: str | None = None
    predictions: Path | None = None

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def metrics(self, pooling: str) -> Mapping[str, float | None]:
        """The summary metrics under ``pooling`` (``pooled`` or ``per_video``)."""
        return self.pooled if pooling == "pooled" else self.per_video


def parse_result(data: Any, path: Path) -> Result:
    """Validate one decoded result document; errors name ``path`` on one line."""
    if not isinstance(data, dict):
        raise GestureBenchError(f"{path}: malformed result: expected a JSON object")
    model = parse_result_doc(data, path)
    cell = model.cell
    metrics = model.metrics or MetricsDoc(pooled={})
    return Result(
        path=path, experiment=cell.experiment, table=cell.table, protocol=cell.protocol,
        encoder=cell.encoder, encoder_label=cell.encoder_label, head=cell.head,
        dataset=cell.dataset, task=cell.task, fold=cell.fold, seed=cell.seed, axes=cell.axes,
        condition=cell.condition, cell_key=model.cell_key, pooled=metrics.pooled,
        per_video=metrics.per_video, per_gesture=metrics.per_gesture,
        per_gesture_frame=metrics.per_gesture_frame,
        seen=tuple(model.gestures.seen) if model.gestures.seen is not None else None,
        unseen=tuple(model.gestures.unseen), all_seen=model.gestures.all_seen,
        synthetic=model.synthetic, n_test_videos=model.n_test_videos, status=model.status,
        error=model.error, raw=data,
        predictions_file=_predictions_file(model.predictions, path),
    )


_PREDICTIONS = re.compile(r"predictions/[0-9a-f]{16,128}\.npz")


def _predictions_file(relative: str | None, result_file: Path) -> str | None:
    """The predictions file, relative to the run folder: only a file of its ``predictions/``
    folder, named by its content key (a result file cannot point the report elsewhere)."""
    if relative is not None and not _PREDICTIONS.fullmatch(relative):
        raise GestureBenchError(f"{result_file}: malformed result: predictions: "
                                f"{relative!r} is not predictions/<key>.npz")
    return relative


def load_result(path: Path) -> Result:
    """Read and validate one ``result.json``."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise GestureBenchError(f"{path}: cannot read result: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise GestureBenchError(f"{path}: not UTF-8 text (byte {exc.object[exc.start]:#04x} at "
                                f"offset {exc.start}); a damaged result file") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise GestureBenchError(f"{path}:{exc.lineno}: malformed result JSON: {exc.msg}") from None
    return parse_result(data, Path(path))


def result_files(run_dir: Path) -> list[Path]:
    """The ``result.json`` files of the run, in a stable order: those its ``manifest.json``
    lists (cells of an earlier run into the same folder, of a dropped encoder or a changed
    label, are left out, with a warning that names them). A run that has not finished (its
    manifest, written when it starts, says ``running`` or ``interrupted``) says so; without a
    manifest every file under ``RUN_DIR/results`` is read."""
    run_dir = Path(run_dir)
    found = sorted((run_dir / "results").rglob(RESULT_FILE))
    manifest = run_dir / MANIFEST
    if manifest.exists() and not manifest.is_file():
        raise GestureBenchError(f"{manifest}: not a file (a run writes its manifest there); "
                                "remove it to report every result file")
    if not manifest.is_file():  # results written by hand, or by an older gesturebench
        return found
    try:
        doc = json.loads(manifest.read_bytes())
        listed = [run_dir / c["result"] for c in doc["cells"]]
    except (OSError, ValueError, KeyError, TypeError):
        raise GestureBenchError(f"{manifest}: damaged run manifest (not the JSON a run "
                                "writes); remove it to report every result file") from None
    state = doc.get("state", "finished")
    lost = [p for p in listed if not p.is_file()]
    if state != "finished":
        warnings.warn(f"{run_dir}: the run is unfinished ({MANIFEST} says {state!r}); "
                      f"{len(lost)} of its {len(listed)} cells have no result yet; rerun it to "
                      "resume", GestureBenchWarning, stacklevel=2)
    elif lost:  # the run wrote them: something removed them since
        names = ", ".join(str(p.relative_to(run_dir)) for p in lost[:3])
        warnings.warn(f"{run_dir}: {len(lost)} of the {len(listed)} cells that the finished "
                      f"run wrote have no result file now (removed since?): {names}"
                      + (", ..." if len(lost) > 3 else "") + "; rerun the suite into this "
                      "folder to restore them", GestureBenchWarning, stacklevel=2)
    keep = set(listed)
    others = [p for p in found if p not in keep]
    if others:
        names = ", ".join(str(p.relative_to(run_dir)) for p in others[:3])
        warnings.warn(f"{run_dir}: {len(others)} result file(s) that this run's {MANIFEST} does "
                      f"not list are left out (another run's cells): {names}"
                      + (", ..." if len(others) > 3 else ""), GestureBenchWarning, stacklevel=2)
    return [p for p in found if p in keep]


def load_report_results(run_dir: Path | str) -> list[Result]:
    """All results of a run, failed cells included (``Result.ok`` is false; they carry no
    metrics). A run without any successful result is a user error (one line)."""
    run_dir = Path(run_dir)
    if run_dir.exists() and not run_dir.is_dir():
        raise GestureBenchError(f"{run_dir}: a file, not a run folder (give the --out "
                                "folder of `gesturebench run`)")
    if not run_dir.is_dir():
        raise GestureBenchError(f"{run_dir}: no such run directory")
    files = result_files(run_dir)
    if not files:
        raise GestureBenchError(f"{run_dir}: no results (expected {run_dir / 'results'}"
                                f"/**/{RESULT_FILE}; has the run finished any cell?)")
    results = [load_result(f) for f in files]
    results = [replace(r, predictions=run_dir / r.predictions_file) if r.predictions_file
               else r for r in results]
    if not any(r.ok for r in results):
        first = results[0]
        raise GestureBenchError(f"{run_dir}: all {len(results)} cells failed (first: "
                                f"{first.path}: {first.error or first.status})")
    return results
