"""The RARP-45 dataset (radical prostatectomy suturing, 60 fps), public release layout.

Segment files are 0-based and end-exclusive already. Id 0 ("Other") frames are unlabeled. The
layout is partly inferred; its patterns live in :mod:`gesturebench_jigsaws.layouts`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from gesturebench.data.video import VideoDecodeError, probe
from gesturebench.errors import DataError, GestureBenchError
from gesturebench.interfaces import Fold, Video, Vocabulary

from . import layouts
from .base import (
    OneTaskDataset,
    as_name_list,
    check_int,
    check_scheme,
    check_unlabeled,
    progress_bar,
    reject_unknown_options,
)
from .catalogue import rarp45_catalogue
from .gestures import RARP45_IDS, rarp45_vocabulary
from .transcripts import fit_to_frames, parse_rarp45_segments, segments_to_labels

SCHEMES = ("official", "explicit")


class Rarp45Dataset(OneTaskDataset):
    """RARP-45 videos with per-frame labels and one fold.

    The fold is ``official`` (the ``RARP-45_train`` folder trains, ``RARP-45_test`` tests), or,
    with ``test_videos=[ids]``, ``explicit`` (those videos test, every other video trains).
    ``unlabeled``: ``drop`` "Other" frames before the head, or keep them as a ``class``.
    """

    name = "rarp45"
    release = "RARP-45"
    default_strides = (6, 15, 30)
    #: a data-free stand-in with the standard folds, for planning without the data
    catalogue = staticmethod(rarp45_catalogue)
    OPTIONS = ("root", "test_videos", "unlabeled", "tolerance", "cache_root")

    def __init__(self, root: Path | str, test_videos: Any = None, unlabeled: str = "drop",
                 tolerance: int = 5, cache_root: Path | str | None = None,
                 **unknown: Any) -> None:
        reject_unknown_options(self.name, unknown, self.OPTIONS)
        super().__init__(Path(root), cache_root)
        if not self.root.is_dir():
            raise DataError(f"{self.name}: root {self.root} is not a directory")
        if not layouts.rarp45_split_dirs(self.root):
            raise DataError(f"{self.name}: no RARP-45_train or RARP-45_test folder under "
                            f"{self.root}")
        self.unlabeled = check_unlabeled(self.name, unlabeled)
        self.tolerance = check_int(self.name, "tolerance", tolerance, minimum=0)
        self.test_videos = as_name_list(test_videos)
        if self.test_videos is not None and not self.test_videos:
            raise GestureBenchError(f"{self.name}: test_videos is empty")

    def _load(self, progress: bool) -> None:
        found = layouts.find_rarp45_videos(self.root)
        videos: dict[str, Video] = {}
        warnings: list[str] = layouts.rarp45_strays(self.root, found)
        vocab = rarp45_vocabulary()
        index = {g: vocab.index(g) for g in vocab.ids}
        bar = progress_bar(progress, f"{self.name}: counting frames", len(found))
        try:
            for f in found:
                bar.advance()
                if not f.segments.is_file():
                    warnings.append(f"{f.video}: no segments file ({f.segments.name}); "
                                    "video skipped")
                    continue
                segs = parse_rarp45_segments(f.segments, RARP45_IDS, warnings=warnings)
                info = probe(f.video)
                n_frames = self._count_frames(f.video)
                if n_frames == 0:
                    raise VideoDecodeError(f.video, "no frame decodes")
                fps = self._frame_rate(f.video, info.fps, warnings, "using the container's")
                segs = fit_to_frames(segs, n_frames, self.tolerance, warnings)
                videos[f.id] = Video(f.id, self.task, f.id, "", f.video, fps, n_frames)
                self._labels[f.id] = segments_to_labels(segs, n_frames, index)
                self._split[f.id] = f.split
                self._label_files[f.id] = f.segments
        finally:
            bar.close()
        if not videos:
            raise DataError(f"{self.name}: no usable video under {self.root}")
        if self.test_videos is not None:
            missing = [v for v in self.test_videos if v not in videos]
            if missing:
                raise GestureBenchError(f"{self.name}: test_videos not found: "
                                        f"{', '.join(missing)}; known: {', '.join(sorted(videos))}")
        self._warnings = warnings
        self._videos = videos

    def full_vocabulary(self) -> Vocabulary:
        return rarp45_vocabulary()

    def gesture_ids(self) -> tuple[str, ...]:
        """G1..G7: segment id ``n`` is ``Gn``; id 0 ("Other") is unlabeled, so the paper
        code's ``keep_labels 3`` keeps Other, G1 and G2."""
        return tuple(g for g in RARP45_IDS.values() if g is not None)

    def folds(self, task: str, scheme: str | None = None) -> list[Fold]:
        """One fold: ``official`` (by folder) or ``explicit`` (``test_videos``; the default
        when given). A split with an empty side gives no fold (and a warning)."""
        self._check_task(task)
        scheme = scheme or ("explicit" if self.test_videos is not None else "official")
        check_scheme(self.name, scheme, SCHEMES)
        if scheme == "explicit" and self.test_videos is None:
            raise GestureBenchError(f"{self.name}: fold scheme 'explicit' needs test_videos")
        ids = [v.id for v in self.videos()]
        if scheme == "official":
            test = {i for i in ids if self._split[i] == "test"}
        else:
            test = set(self.test_videos or ())
        return self._one_fold(task, scheme, [i for i in ids if i not in test], test)

    def config(self) -> dict[str, Any]:
        return {"name": self.name, "unlabeled": self.unlabeled, "tolerance": self.tolerance,
                "test_videos": sorted(self.test_videos) if self.test_videos else None,
                "segments": self._label_files_digest()}
