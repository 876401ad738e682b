"""The ``jigsaws-kinematics`` encoder: per-frame robot kinematics instead of pixels.

Files: ``<root>/<Task>/kinematics/AllGestures/<Task>_<U><NNN>.txt``, one whitespace-separated
row of 76 values per video frame (row ``i`` is frame ``i``; JIGSAWS records both at 30 Hz).
``root`` unset reads them next to each video (``<Task>/video/..`` -> ``<Task>/kinematics/..``).
Either way the encoder declares the file it reads for each video (:meth:`files_read`, the
capability ``reads-files``), so the planner keys the features of that video, and every tune
stage that standardises on it, by the file's content: an edited file reruns exactly the
stages that read it. A value that is not finite (``nan``, ``inf``) is a ``DataError`` naming
file:line.

Alignment follows the dataset's frames exactly, with the rules its label files follow: the
video's decodable frame count is the length; extra rows are trimmed; a shortfall of at most
``tolerance`` frames repeats the last row (clamping); a longer shortfall is a ``DataError``
naming the file. Any difference is a warning. Features are taken at the extract stride.

Standardisation (``standardise: train``) is the tune stage of each fold: mean and standard
deviation of every column over every row of the fold's tuning videos (its training users
only, as the protocol plans them), saved as the stage's weights. The tuned encoder key, and
so every feature of the fold, is keyed by that stage, i.e. by the training videos.
"""

from __future__ import annotations

import json
import math
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gesturebench.cache import atomic_write_text
from gesturebench.data.textfiles import read_data_text
from gesturebench.errors import DataError, GestureBenchError, GestureBenchWarning
from gesturebench.interfaces import Encoder, EncoderSpec, TuningData, Video

from .columns import GROUPS, N_COLUMNS, columns_of
from .options import tuning_mode

KINEMATICS_DIR = ("kinematics", "AllGestures")
STD_FLOOR = 1e-8  #: a constant column is centred, not divided by zero


def task_of(video_id: str) -> str:
    """``Knot_Tying_B001`` -> ``Knot_Tying``."""
    return video_id.rsplit("_", 1)[0]


def kinematics_path(video_id: str, *, root: str | Path | None = None,
                    video_path: str | Path | None = None) -> Path:
    """Where a video's kinematics are: under ``root``, or next to the video's folder."""
    if root is not None:
        base = Path(root).expanduser() / task_of(video_id)
    elif video_path is not None:
        base = Path(video_path).parents[1]
    else:
        raise GestureBenchError(f"jigsaws-kinematics: no root and no video path for {video_id}")
    return base.joinpath(*KINEMATICS_DIR, f"{video_id}.txt")


_ROWS: dict[tuple[str, int, int], np.ndarray] = {}


def read_kinematics(path: Path) -> np.ndarray:
    """``(rows, 76)`` float64; a malformed line is a :class:`DataError` naming file:line."""
    path = Path(path)
    try:
        stat = path.stat()
    except OSError:
        raise DataError(f"{path}: no kinematics file") from None
    memo = (str(path), stat.st_size, stat.st_mtime_ns)
    if memo in _ROWS:
        return _ROWS[memo]
    rows = []
    for no, line in enumerate(read_data_text(path, "kinematics file").splitlines(), start=1):
        fields = line.split()
        if not fields:
            continue
        if len(fields) != N_COLUMNS:
            raise DataError(f"{path}:{no}: {len(fields)} values, expected {N_COLUMNS}")
        try:
            values = [float(x) for x in fields]
        except ValueError:
            raise DataError(f"{path}:{no}: not a number among its values") from None
        if not all(math.isfinite(v) for v in values):
            column = next(i for i, v in enumerate(values) if not math.isfinite(v))
            raise DataError(f"{path}:{no}: non-finite value {fields[column]!r} in column "
                            f"{column + 1}")
        rows.append(values)
    if not rows:
        raise DataError(f"{path}: no kinematics row")
    array = np.asarray(rows, dtype=np.float64)
    if len(_ROWS) > 64:
        _ROWS.clear()
    _ROWS[memo] = array
    return array


def align(rows: np.ndarray, n_frames: int, tolerance: int, path: Path) -> np.ndarray:
    """The row of each of the video's ``n_frames`` frames (the rules in the module docstring)."""
    if len(rows) == n_frames:
        return rows
    if len(rows) < n_frames and n_frames - len(rows) > tolerance:
        raise DataError(f"{path}: {len(rows)} kinematics rows for the video's {n_frames} "
                        f"decodable frames ({n_frames - len(rows)} short; tolerance "
                        f"{tolerance})")
    what = ("trimmed" if len(rows) > n_frames else "the last row repeated")
    warnings.warn(f"{path}: {len(rows)} kinematics rows for the video's {n_frames} frames; "
                  f"{what}", GestureBenchWarning, stacklevel=2)
    return rows[np.minimum(np.arange(n_frames), len(rows) - 1)]


class KinematicsEncoder(Encoder):
    """Robot kinematics per video frame; ``encode_video`` replaces pixel batches."""

    def __init__(self, groups: list[str] | tuple[str, ...] = ("all",),
                 standardise: str = "train", root: str | None = None,
                 tolerance: int = 5) -> None:
        groups = [groups] if isinstance(groups, str) else list(groups)
        unknown = [g for g in groups if g not in GROUPS]
        if unknown or not groups:
            raise GestureBenchError(f"jigsaws-kinematics: unknown column group "
                                    f"{(unknown or [''])[0]!r}; known: {', '.join(GROUPS)}")
        if standardise not in ("train", "none"):
            raise GestureBenchError(f"jigsaws-kinematics: standardise must be train or none, "
                                    f"got {standardise!r}")
        if root is not None and not Path(root).expanduser().is_dir():
            raise GestureBenchError(f"jigsaws-kinematics: root {root} is not a directory")
        self.groups, self.standardise, self.root = groups, standardise, root
        self.tolerance = int(tolerance)
        self.columns = columns_of(groups)
        self.stats: dict[str, Any] | None = None
        mode = tuning_mode({"standardise": standardise})
        self.spec = EncoderSpec(name="jigsaws-kinematics", feature_dim=len(self.columns),
                                input_size=1, mean=(0.0, 0.0, 0.0), std=(1.0, 1.0, 1.0),
                                weights="none", tuning=mode)

    @classmethod
    def tuning_mode(cls, options: Any) -> str:
        return tuning_mode(options)

    def config(self) -> dict[str, Any]:
        return {"groups": list(self.groups), "columns": self.columns,
                "standardise": self.standardise, "tolerance": self.tolerance}

    def files_read(self, video: Video) -> Sequence[Path]:
        """The kinematics file of ``video``: its content keys the stages that read it."""
        return [self._path(video.id, video.path)]

    def encode(self, batch: Any) -> Any:
        raise GestureBenchError("jigsaws-kinematics reads kinematics files, not pixels: "
                                "features come from encode_video")

    # ---- the signal ------------------------------------------------------------------------

    def _path(self, video_id: str, video_path: str | Path | None) -> Path:
        return kinematics_path(video_id, root=self.root, video_path=video_path)

    def encode_video(self, video: Video, *, stride: int = 1) -> np.ndarray:
        """``(ceil(n_frames / stride), D)`` float16 features of ``video``'s frames."""
        if self.standardise == "train" and self.stats is None:
            raise GestureBenchError("jigsaws-kinematics: standardise: train needs the fold's "
                                    "tune stage, and this protocol planned none (use "
                                    "standardise: none)")
        path = self._path(video.id, video.path)
        rows = align(read_kinematics(path), video.n_frames, self.tolerance, path)
        x = rows[::stride][:, self.columns]
        if self.stats is not None:
            x = (x - np.asarray(self.stats["mean"])) / np.asarray(self.stats["std"])
        return x.astype(np.float16)

    # ---- standardisation: the tune stage -----------------------------------------------------

    def tune(self, data: TuningData, workdir: Path, *, device: str = "cpu",
             progress: Any = None) -> dict[str, Any]:
        paths = data.meta.get("paths", {})
        rows = [read_kinematics(self._path(v, paths.get(v)))[:, self.columns]
                for v in data.video_ids]
        stacked = np.concatenate(rows)
        std = stacked.std(axis=0)
        self.stats = {"mean": stacked.mean(axis=0).tolist(),
                      "std": np.where(std < STD_FLOOR, 1.0, std).tolist(),
                      "videos": list(data.video_ids),
                      "users": sorted({v.rsplit("_", 1)[1][0] for v in data.video_ids})}
        return {"videos": len(rows), "rows": int(len(stacked)), "users": self.stats["users"]}

    def save_tuned(self, path: Path) -> None:
        if self.stats is None:
            raise GestureBenchError("jigsaws-kinematics: nothing to save before tune()")
        atomic_write_text(Path(path), json.dumps(self.stats))

    def load_tuned(self, path: Path) -> None:
        self.stats = json.loads(Path(path).read_text())
        if len(self.stats["mean"]) != len(self.columns):
            raise GestureBenchError(f"jigsaws-kinematics: {path} holds statistics of "
                                    f"{len(self.stats['mean'])} columns, not {len(self.columns)}")
