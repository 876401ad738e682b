"""The JIGSAWS dataset, read from the release layout (see :mod:`gesturebench_jigsaws.layouts`).

Transcriptions are 1-based and inclusive on disk; they are converted once, here, to 0-based
half-open segments. A video's length is the number of frames that really decode (counted once
and cached by the video's fingerprint), and transcriptions are held to it.
"""

from __future__ import annotations

import hashlib
from collections import defaultdict
from pathlib import Path
from typing import Any

from gesturebench.data.video import VideoDecodeError, is_frame_source, probe
from gesturebench.errors import DataError, GestureBenchError
from gesturebench.interfaces import Fold, Video, Vocabulary

from . import layouts
from .base import (
    LoadedDataset,
    as_name_list,
    check_int,
    check_scheme,
    check_unlabeled,
    progress_bar,
    reject_unknown_options,
)
from .catalogue import jigsaws_catalogue
from .gestures import G14_TEXTS, JIGSAWS_DESCRIPTIONS, jigsaws_vocabulary
from .transcripts import (
    LabelledSegment,
    fit_to_frames,
    gesture_number,
    parse_jigsaws_transcription,
    segments_to_labels,
)

JIGSAWS_FPS = 30.0
SCHEMES = ("louo", "loso")


class JigsawsDataset(LoadedDataset):
    """JIGSAWS videos of one camera with per-frame gesture labels and LOUO/LOSO folds.

    ``tasks``: which tasks are served, i.e. have folds (default: those present under ``root``);
    every task on disk is read for tuning pools (``tuning_tasks: all``). ``capture``: 1 (left, the
    paper's) or 2. ``unlabeled``: ``drop`` (the paper: frames no gesture covers are removed
    before the head) or ``class`` (kept as one extra class). ``tolerance``: how many frames a
    transcription may run past the decodable end before it is an error rather than clamped.
    ``cache_root``: where frame counts are cached (default: the gesturebench cache).
    ``g14_text``: ``jigsaws`` (G14 is "reaching for suture with right hand") or ``paper`` (the
    paper's Table 6, which copied G1's text; see :mod:`gesturebench_jigsaws.gestures`).
    """

    name = "jigsaws"
    default_strides = (4, 8, 16)
    #: a data-free stand-in with the standard folds, for planning without the data
    catalogue = staticmethod(jigsaws_catalogue)
    OPTIONS = ("root", "tasks", "capture", "unlabeled", "tolerance", "cache_root", "g14_text")

    def __init__(self, root: Path | str, tasks: Any = None, capture: int = 1,
                 unlabeled: str = "drop", tolerance: int = 5,
                 cache_root: Path | str | None = None, g14_text: str = "jigsaws",
                 **unknown: Any) -> None:
        reject_unknown_options(self.name, unknown, self.OPTIONS)
        super().__init__(Path(root), cache_root)
        if g14_text not in G14_TEXTS:
            raise GestureBenchError(f"{self.name}: g14_text must be {'|'.join(G14_TEXTS)}, "
                                    f"got {g14_text!r}")
        self.g14_text = g14_text
        if not self.root.is_dir():
            raise DataError(f"{self.name}: root {self.root} is not a directory")
        self.capture = check_int(self.name, "capture", capture, minimum=1)
        if self.capture not in (1, 2):
            raise GestureBenchError(f"{self.name}: capture must be 1 or 2, got {capture!r}")
        self.unlabeled = check_unlabeled(self.name, unlabeled)
        self.tolerance = check_int(self.name, "tolerance", tolerance, minimum=0)
        present = layouts.jigsaws_tasks_present(self.root)
        wanted = as_name_list(tasks)
        self._lookalikes = layouts.jigsaws_task_lookalikes(self.root)
        if wanted is None:
            if not present:
                raise DataError(f"{self.name}: no task folder (<Task>/video or "
                                f"frames/<Task>/video for "
                                f"{', '.join(layouts.JIGSAWS_TASKS)}) under {self.root}"
                                f"{self._rename_hint()}")
            wanted = list(present)
        for task in wanted:
            if task not in layouts.JIGSAWS_TASKS:
                raise GestureBenchError(f"{self.name}: unknown task {task!r}; known: "
                                        f"{', '.join(layouts.JIGSAWS_TASKS)}")
            if task not in present:
                raise DataError(f"{self.name}: task {task} requested but "
                                f"{self.root / task / layouts.JIGSAWS_VIDEO_DIR} does not exist"
                                f"{self._rename_hint()}")
        self._requested = tuple(t for t in layouts.JIGSAWS_TASKS if t in wanted)
        #: every task on disk: the ones not served are read only for tuning pools
        self._present: tuple[str, ...] = tuple(present)
        self._tasks: tuple[str, ...] = self._requested
        self._vocabularies: dict[str, Vocabulary] = {}
        self._transcripts: dict[str, Path] = {}

    def _rename_hint(self) -> str:
        return "".join(f"; {self.root / folder} is spelt otherwise than {task}: rename it"
                       for folder, task in self._lookalikes.items())

    # ---- loading --------------------------------------------------------------------------

    def _load(self, progress: bool) -> None:
        videos, segments, warnings = self._read_tasks(self._requested, progress, strict=True)
        self._tasks = tuple(t for t in self._requested if any(v.task == t for v in videos.values()))
        for task in self._requested:
            if task not in self._tasks:
                warnings.append(f"{self.root / task}: no usable {task} video; task left out")
        if not videos:
            raise DataError(f"{self.name}: no usable video under {self.root}")
        self._index(videos, segments)
        warnings.extend(f"{self.root / folder}: named like the {task} folder, which JIGSAWS "
                        f"spells {task}; not read (rename it)"
                        for folder, task in self._lookalikes.items())
        self._warnings = warnings
        self._videos = videos

    def _load_pool(self) -> dict[str, Video]:
        """The tasks on disk that are not served (Needle Passing when a suite evaluates Knot
        Tying and Suturing): read only for tuning pools, and leniently, since a video the
        suite never evaluates must not stop it: a bad one is left out with a warning."""
        extra = tuple(t for t in self._present if t not in self._requested)
        videos, segments, warnings = self._read_tasks(extra, False, strict=False)
        self._index(videos, segments)
        self._warnings.extend(warnings)
        return videos

    def _read_tasks(self, tasks: tuple[str, ...], progress: bool, strict: bool
                    ) -> tuple[dict[str, Video], dict[str, list[LabelledSegment]], list[str]]:
        found = {task: layouts.find_jigsaws_videos(self.root, task, self.capture)
                 for task in tasks}
        bar = progress_bar(progress, f"{self.name}: counting frames",
                           sum(len(v) for v in found.values()))
        videos: dict[str, Video] = {}
        segments: dict[str, list[LabelledSegment]] = {}
        warnings: list[str] = []
        try:
            for task in tasks:
                with_video = {f.transcription for f in found[task]}
                for t in layouts.find_jigsaws_transcriptions(self.root, task):
                    if t not in with_video:
                        warnings.append(f"{t}: transcription without a capture{self.capture} "
                                        "video; skipped")
                for f in found[task]:
                    bar.advance()
                    if not f.transcription.is_file():
                        warnings.append(f"{f.video}: no transcription ({f.transcription.name}); "
                                        "video skipped")
                        continue
                    try:
                        segs = parse_jigsaws_transcription(
                            f.transcription, JIGSAWS_DESCRIPTIONS, warnings=warnings)
                        video = self._read_video(f, warnings)
                        segments[f.id] = fit_to_frames(segs, video.n_frames, self.tolerance,
                                                       warnings)
                    except DataError as exc:
                        if strict:
                            raise
                        warnings.append(f"{exc}; left out of the tuning pool")
                        continue
                    videos[f.id] = video
                    self._transcripts[f.id] = f.transcription
        finally:
            bar.close()
        return videos, segments, warnings

    def _index(self, videos: dict[str, Video],
               segments: dict[str, list[LabelledSegment]]) -> None:
        """Per-task vocabularies (the gestures its transcriptions use) and label arrays."""
        for task in sorted({v.task for v in videos.values()}):
            used = {s.label for vid, segs in segments.items() if videos[vid].task == task
                    for s in segs}
            self._vocabularies[task] = jigsaws_vocabulary(sorted(used, key=gesture_number),
                                                          self.g14_text)
        for vid, video in videos.items():
            vocab = self._vocabularies[video.task]
            index = {g: vocab.index(g) for g in vocab.ids}
            self._labels[vid] = segments_to_labels(segments[vid], video.n_frames, index)

    def _read_video(self, f: layouts.JigsawsFile, warnings: list[str]) -> Video:
        info = probe(f.video)
        n_frames = self._count_frames(f.video)
        if n_frames == 0:
            raise VideoDecodeError(f.video, "no frame decodes")
        fps = info.fps
        if is_frame_source(f.video):  # frames have no rate; the paper's code extracts at 30
            fps = JIGSAWS_FPS
        elif not fps > 0:
            warnings.append(f"{f.video}: container gives no frame rate; assuming {JIGSAWS_FPS:g}")
            fps = JIGSAWS_FPS
        return Video(f.id, f.task, f.user, f.trial, f.video, fps, n_frames)

    # ---- Dataset API ----------------------------------------------------------------------

    @property
    def tasks(self) -> tuple[str, ...]:
        return self._tasks

    def vocabulary(self, task: str) -> Vocabulary:
        """The gestures that occur in ``task``'s transcriptions, by number (Suturing: 10).
        A task on disk that is not served (a tuning pool's) has one too."""
        self.load()
        if task not in self._vocabularies and task in self._present:
            self.pool_videos()
        if task not in self._vocabularies:
            self._check_task(task)
        return self._vocabularies[task]

    def full_vocabulary(self) -> Vocabulary:
        """All 15 JIGSAWS gestures (the paper code's MS-TCN++ label space)."""
        return jigsaws_vocabulary(g14_text=self.g14_text)

    def gesture_ids(self) -> tuple[str, ...]:
        """G1..G15: a transcription's ``Gn`` is label number ``n``; 0 is unlabeled."""
        return tuple(JIGSAWS_DESCRIPTIONS)

    def transcription_path(self, video: Video) -> Path:
        self.load()
        return self._transcripts[video.id]

    def folds(self, task: str, scheme: str | None = None) -> list[Fold]:
        """``louo`` (default): one fold per user of ``task``, named by the user letter.
        ``loso``: one fold per super-trial, the trial's last digit ("1".."5")."""
        scheme = scheme or "louo"
        check_scheme(self.name, scheme, SCHEMES)
        self.load()
        self._check_task(task)
        groups: dict[str, list[str]] = defaultdict(list)
        for v in self.videos():
            if v.task == task:
                groups[v.user if scheme == "louo" else v.trial[-1]].append(v.id)
        everything = sorted(i for ids in groups.values() for i in ids)
        folds = []
        for name in sorted(groups):
            test = tuple(sorted(groups[name]))
            train = tuple(i for i in everything if i not in set(test))
            if train:
                folds.append(Fold(name, task, train, test, scheme=scheme))
            else:  # a task with one user/super-trial has nothing to train on
                note = (f"{self.name}: {task} has only {scheme} group {name!r}; "
                        "no fold (it would have no training video)")
                if note not in self._warnings:
                    self._warnings.append(note)
        return folds

    def config(self) -> dict[str, Any]:
        """Name, options and a hash of the transcriptions in use (never the root path)."""
        self.load()
        assert self._videos is not None
        h = hashlib.sha256()
        for vid in sorted(self._videos):
            h.update(f"{vid}\0{self._videos[vid].n_frames}\0".encode())
            h.update(self._transcripts[vid].read_bytes())
            h.update(b"\0")
        doc = {"name": self.name, "tasks": list(self.tasks), "capture": self.capture,
               "unlabeled": self.unlabeled, "tolerance": self.tolerance,
               "transcripts": h.hexdigest()}
        if self.g14_text != "jigsaws":  # only then: what reads no text keeps its keys
            doc["g14_text"] = self.g14_text
        extra = [t for t in self._present if t not in self._requested]
        if extra:  # the tuning pool's labels too, from the files (no frame counting)
            pool = hashlib.sha256()
            for task in extra:
                for path in layouts.find_jigsaws_transcriptions(self.root, task):
                    pool.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
            doc["pool"] = {"tasks": extra, "transcripts": pool.hexdigest()}
        return doc
