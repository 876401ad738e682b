"""The ``synthetic`` dataset: generated JIGSAWS-layout data, read by the JIGSAWS loader.

``root: auto`` generates the tree once into the cache, keyed by the generator's parameters
and version (``<cache>/synthetic/<key[:2]>/<key>/``, written atomically), so every run with the
same parameters shares it. Any other root is generated if missing or empty and read as is
otherwise.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from gesturebench.cache import Cache, content_key
from gesturebench.errors import GestureBenchError

from .base import as_name_list, check_int, reject_unknown_options
from .jigsaws import JigsawsDataset
from .layouts import JIGSAWS_TASKS
from .synth import generate, write_tree
from .synth_params import SynthParams

CACHE_KIND = "synthetic"


class SyntheticDataset(JigsawsDataset):
    """Synthetic surgical-gesture videos (see :mod:`gesturebench_jigsaws.synth`).

    Generator options: ``seed``, ``users`` (B, C, ...), ``tasks`` (generated and served),
    ``extra_tasks`` (generated too, but only read for tuning pools, as Needle Passing is when
    a suite evaluates Knot Tying and Suturing), ``trials``, ``min_seconds``, ``max_seconds``,
    ``fps``, ``width``, ``height``, ``codec``. Loader options as for ``jigsaws``: ``capture``,
    ``unlabeled``, ``tolerance``, ``cache_root``, ``g14_text``.
    """

    name = "synthetic"
    synthetic = True
    OPTIONS = ("root", "seed", "users", "tasks", "extra_tasks", "trials", "min_seconds",
               "max_seconds", "fps", "width", "height", "codec", "capture", "unlabeled",
               "tolerance", "cache_root", "progress", "g14_text")
    #: the generator's options (``gesturebench data synth --set KEY=VALUE``)
    GENERATOR_OPTIONS = ("seed", "users", "tasks", "extra_tasks", "trials", "min_seconds",
                         "max_seconds", "fps", "width", "height", "codec")

    def __init__(self, root: Path | str = "auto", seed: int = 0, users: int = 8,
                 tasks: Any = ("Suturing", "Knot_Tying"), extra_tasks: Any = None,
                 trials: int = 3, min_seconds: float = 20.0, max_seconds: float = 40.0,
                 fps: float = 10.0, width: int = 160, height: int = 120, codec: str = "MJPG",
                 capture: int = 1, unlabeled: str = "drop", tolerance: int = 5,
                 cache_root: Path | str | None = None, progress: bool = False,
                 g14_text: str = "jigsaws", **unknown: Any) -> None:
        reject_unknown_options(self.name, unknown, self.OPTIONS)
        served = tuple(as_name_list(tasks) or ())
        self.params = synth_params(self.name, seed=seed, users=users, tasks=tasks,
                                   extra_tasks=extra_tasks, trials=trials,
                                   min_seconds=min_seconds, max_seconds=max_seconds, fps=fps,
                                   width=width, height=height, codec=codec)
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
        super().__init__(resolved, tasks=list(served or self.params.tasks), capture=capture,
                         unlabeled=unlabeled, tolerance=tolerance, cache_root=cache_root,
                         g14_text=g14_text)
        self._notes = notes

    @classmethod
    def generate(cls, out: Path, options: Mapping[str, Any], *, progress: bool = False,
                 overwrite: bool = False) -> str:
        """``gesturebench data synth OUT --set KEY=VALUE``: write the tree into ``out``."""
        reject_unknown_options(f"{cls.name} generator", {
            k: v for k, v in options.items() if k not in cls.GENERATOR_OPTIONS},
            cls.GENERATOR_OPTIONS)
        params = synth_params(cls.name, **{"tasks": list(JIGSAWS_TASKS), **options})
        summary = generate(out, params, progress=progress, overwrite=overwrite)
        frames = sum(v["n_frames"] for v in summary["videos"])
        return (f"wrote {len(summary['videos'])} trials x 2 cameras of "
                f"{', '.join(params.tasks)} ({frames / params.fps / 60:.1f} min per camera) "
                f"to {out}")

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


def synth_params(dataset: str, *, seed: Any = 0, users: Any = 8,
                 tasks: Any = ("Suturing", "Knot_Tying"), extra_tasks: Any = None,
                 trials: Any = 3, min_seconds: Any = 20.0, max_seconds: Any = 40.0,
                 fps: Any = 10.0, width: Any = 160, height: Any = 120,
                 codec: Any = "MJPG") -> SynthParams:
    """Checked generator parameters; the generated tasks are ``tasks`` then ``extra_tasks``."""
    served = tuple(as_name_list(tasks) or ())
    extra = tuple(t for t in as_name_list(extra_tasks) or () if t not in served)
    n = dataset
    return SynthParams(
        seed=check_int(n, "seed", seed), users=check_int(n, "users", users, 1),
        tasks=served + extra, trials=check_int(n, "trials", trials, 1),
        min_seconds=_float(n, "min_seconds", min_seconds),
        max_seconds=_float(n, "max_seconds", max_seconds), fps=_float(n, "fps", fps),
        width=check_int(n, "width", width, 1), height=check_int(n, "height", height, 1),
        codec=str(codec))


def _float(dataset: str, option: str, value: Any) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        raise GestureBenchError(f"{dataset}: {option} must be a number, got {value!r}") from None
