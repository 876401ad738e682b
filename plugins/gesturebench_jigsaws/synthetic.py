"""The ``synthetic`` dataset: generated JIGSAWS-layout data, read by the JIGSAWS loader.

``root: auto`` generates the tree once into the cache, keyed by the generator's parameters
and version (``<cache>/synthetic/<key[:2]>/<key>/``, written atomically), so every run with the
same parameters shares it. Any other root is generated if missing or empty and read as is
otherwise.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from gesturebench.cache import Cache, content_key
from gesturebench.data.synth import SynthParams, generate, write_tree
from gesturebench.errors import GestureBenchError

from .base import as_name_list, check_int, reject_unknown_options
from .jigsaws import JigsawsDataset

CACHE_KIND = "synthetic"


class SyntheticDataset(JigsawsDataset):
    """Synthetic surgical-gesture videos (see :mod:`gesturebench.data.synth`).

    Generator options: ``seed``, ``users`` (B, C, ...), ``tasks``, ``trials``, ``min_seconds``,
    ``max_seconds``, ``fps``, ``width``, ``height``, ``codec``. Loader options as for
    ``jigsaws``: ``capture``, ``unlabeled``, ``tolerance``, ``cache_root``.
    """

    name = "synthetic"
    synthetic = True
    OPTIONS = ("root", "seed", "users", "tasks", "trials", "min_seconds", "max_seconds", "fps",
               "width", "height", "codec", "capture", "unlabeled", "tolerance", "cache_root",
               "progress")

    def __init__(self, root: Path | str = "auto", seed: int = 0, users: int = 8,
                 tasks: Any = ("Suturing", "Knot_Tying"), trials: int = 3,
                 min_seconds: float = 20.0, max_seconds: float = 40.0, fps: float = 10.0,
                 width: int = 160, height: int = 120, codec: str = "MJPG", capture: int = 1,
                 unlabeled: str = "drop", tolerance: int = 5,
                 cache_root: Path | str | None = None, progress: bool = False,
                 **unknown: Any) -> None:
        reject_unknown_options(self.name, unknown, self.OPTIONS)
        n = self.name
        self.params = SynthParams(
            seed=check_int(n, "seed", seed), users=check_int(n, "users", users, 1),
            tasks=tuple(as_name_list(tasks) or ()), trials=check_int(n, "trials", trials, 1),
            min_seconds=_float(n, "min_seconds", min_seconds),
            max_seconds=_float(n, "max_seconds", max_seconds), fps=_float(n, "fps", fps),
            width=check_int(n, "width", width, 1), height=check_int(n, "height", height, 1),
            codec=str(codec))
        notes: list[str] = []
        if str(root) == "auto":
            resolved = self._generate_in_cache(Cache(cache_root) if cache_root else Cache(),
                                               progress)
        else:
            resolved = Path(root).expanduser()
            if not resolved.exists() or (resolved.is_dir() and not any(resolved.iterdir())):
                generate(resolved, self.params, progress=progress)
            else:
                notes = self._check_existing(resolved)
        super().__init__(resolved, tasks=list(self.params.tasks), capture=capture,
                         unlabeled=unlabeled, tolerance=tolerance, cache_root=cache_root)
        self._notes = notes

    def _generate_in_cache(self, cache: Cache, progress: bool) -> Path:
        key = content_key(self.params.to_json())
        entry = cache.get(CACHE_KIND, key)
        if entry is None:
            with cache.writer(CACHE_KIND, key, meta=self.params.to_json()) as scratch:
                write_tree(scratch, self.params, progress=progress)
            entry = cache.path(CACHE_KIND, key)
        return entry

    def _check_existing(self, root: Path) -> list[str]:
        """An existing root is read as is; say so if it was made with other parameters."""
        info = root / "synthetic.json"
        try:
            made_with = json.loads(info.read_text())["params"]
        except (OSError, ValueError, KeyError):
            return [f"{root}: no readable synthetic.json; read as an existing JIGSAWS tree"]
        if made_with != self.params.to_json():
            return [f"{root}: generated with other parameters ({info}); read as is"]
        return []

    def _load(self, progress: bool) -> None:
        super()._load(progress)
        self._warnings = self._notes + self._warnings

    def config(self) -> dict[str, Any]:
        doc = super().config()
        doc["name"] = self.name
        doc["generator"] = self.params.to_json()
        return doc


def _float(dataset: str, option: str, value: Any) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        raise GestureBenchError(f"{dataset}: {option} must be a number, got {value!r}") from None
