"""Where JIGSAWS and RARP-45 keep their files: every path pattern, in one place.

JIGSAWS (the release as distributed, one folder per task)::

    <root>/<Task>/video/<Task>_<U><NNN>_capture1.avi      left camera (used by default)
    <root>/<Task>/video/<Task>_<U><NNN>_capture2.avi      right camera
    <root>/<Task>/transcriptions/<Task>_<U><NNN>.txt      "start end Gk", 1-based, inclusive

``<Task>`` is Suturing, Knot_Tying or Needle_Passing, ``<U>`` the user letter (B–I) and
``<NNN>`` the trial (001–005; its last digit is the super-trial used by LOSO).

JIGSAWS as extracted frames (the paper's code: ``ffmpeg -i <video> -r 30 .../img_%05d.jpg``,
one folder per video, in a ``frames`` folder beside the tasks)::

    <root>/frames/<Task>/video/<Task>_<U><NNN>_capture1/img_00001.jpg, img_00002.jpg, ...
    <root>/<Task>/transcriptions/<Task>_<U><NNN>.txt

A trial's video file is used where there is one, its frame folder otherwise. Frame
``img_00001.jpg`` is frame 0 (transcription frame 1).

RARP-45 (public release, two archives)::

    <root>/RARP-45_train/train/<video>/DVC/EndoscopeImageMemory_0_sync.avi
    <root>/RARP-45_train/train/<video>/DVC/EndoscopeImageMemory_0_sync.segments.txt
    <root>/RARP-45_test/test/<video>/DVC/...                (same shape)

``<video>`` is a folder such as ``Log_<id>_<date>``. This layout is **inferred** (from the
path depth in the paper's code and another public repository), not confirmed against the
archives, so the search is deliberately tolerant: every ``*_sync.avi`` found at any depth below
``RARP-45_train`` / ``RARP-45_test`` is a video, its segments file is the same name with
``.segments.txt`` in place of ``.avi``, and its id is the first folder below the split folder
(an inner ``train``/``test`` folder is skipped if present). A folder that holds both
cameras (``EndoscopeImageMemory_0_sync.avi`` and ``_1_sync.avi``) gives the left one, ``_0``,
which the paper's code reads. Linked folders are followed. Files that look like data but fit
no video (a segments file alone, ``.AVI``, a name without ``_sync``) are skipped with a
warning. ``root`` may also be one of the ``RARP-45_*`` folders itself. Change the constants below, and nothing else, if the real
archives differ.
"""

from __future__ import annotations

import fnmatch
import os
import re
from dataclasses import dataclass
from pathlib import Path

from gesturebench.data.tree import find_below, folders_below
from gesturebench.errors import DataError

# ---- JIGSAWS ---------------------------------------------------------------------------------

JIGSAWS_TASKS: tuple[str, ...] = ("Suturing", "Knot_Tying", "Needle_Passing")
JIGSAWS_VIDEO_DIR = "video"
JIGSAWS_TRANSCRIPTION_DIR = "transcriptions"
#: ``Suturing_B001_capture1.avi`` → task, user, trial, capture
JIGSAWS_VIDEO_NAME = re.compile(
    r"^(?P<task>[A-Za-z_]+?)_(?P<user>[A-Z])(?P<trial>\d{3})_capture(?P<capture>\d)\.avi$")
#: the folder of extracted frames, beside the task folders (the paper's code)
JIGSAWS_FRAMES_DIR = "frames"
#: ``Suturing_B001_capture1``: one frame folder per video, named like the video without
#: ``.avi``; it holds ``img_00001.jpg``, ... (any numbered images; see gesturebench.data.video)
JIGSAWS_FRAME_FOLDER_NAME = re.compile(
    r"^(?P<task>[A-Za-z_]+?)_(?P<user>[A-Z])(?P<trial>\d{3})_capture(?P<capture>\d)$")


def jigsaws_frames_dir(root: Path, task: str) -> Path:
    """``<root>/frames/<Task>/video``: where the paper's code extracts a task's frames."""
    return Path(root) / JIGSAWS_FRAMES_DIR / task / JIGSAWS_VIDEO_DIR


def jigsaws_video_path(root: Path, task: str, user: str, trial: str, capture: int) -> Path:
    return Path(root) / task / JIGSAWS_VIDEO_DIR / f"{task}_{user}{trial}_capture{capture}.avi"


def jigsaws_transcription_path(root: Path, task: str, user: str, trial: str) -> Path:
    return Path(root) / task / JIGSAWS_TRANSCRIPTION_DIR / f"{task}_{user}{trial}.txt"


def jigsaws_video_id(task: str, user: str, trial: str) -> str:
    """``Suturing_B001``: the transcription's stem, the same for both cameras."""
    return f"{task}_{user}{trial}"


@dataclass(frozen=True)
class JigsawsFile:
    task: str
    user: str
    trial: str
    video: Path
    transcription: Path

    @property
    def id(self) -> str:
        return jigsaws_video_id(self.task, self.user, self.trial)


def jigsaws_tasks_present(root: Path) -> tuple[str, ...]:
    """The known tasks that have a video (or extracted-frames) folder under ``root``, in the
    canonical order."""
    return tuple(t for t in JIGSAWS_TASKS if (Path(root) / t / JIGSAWS_VIDEO_DIR).is_dir()
                 or jigsaws_frames_dir(root, t).is_dir())


def jigsaws_task_lookalikes(root: Path) -> dict[str, str]:
    """``{folder: task}`` for the folders under ``root`` that name a task in another spelling
    (``suturing``, ``Knot Tying``, ``needle-passing``): never read, so a loader says so."""
    def plain(name: str) -> str:
        return re.sub(r"[^a-z]", "", name.lower())

    known = {plain(t): t for t in JIGSAWS_TASKS}
    try:
        names = sorted(e.name for e in os.scandir(root) if e.is_dir())
    except OSError:
        return {}
    return {n: known[plain(n)] for n in names if n not in JIGSAWS_TASKS and plain(n) in known}


def readable_folder(folder: Path) -> Path:
    """``folder``, after checking it can be listed: a glob in a folder we may not read finds
    nothing, which would then be reported as "no video" instead of "permission denied"."""
    if folder.is_dir() and not os.access(folder, os.R_OK | os.X_OK):
        raise DataError(f"{folder}: permission denied (the folder cannot be listed)")
    return folder


def find_jigsaws_videos(root: Path, task: str, capture: int) -> list[JigsawsFile]:
    """Every ``capture`` video of ``task``, sorted by id, with its (maybe missing)
    transcription: the video file where there is one, else the trial's frame folder."""
    found: dict[str, JigsawsFile] = {}
    sources = ((Path(root) / task / JIGSAWS_VIDEO_DIR, f"{task}_*_capture{capture}.avi",
                JIGSAWS_VIDEO_NAME),
               (jigsaws_frames_dir(root, task), f"{task}_*_capture{capture}",
                JIGSAWS_FRAME_FOLDER_NAME))
    for folder, pattern, name in sources:
        for path in sorted(readable_folder(folder).glob(pattern)):
            m = name.match(path.name)
            if m is None or m["task"] != task or (name is JIGSAWS_FRAME_FOLDER_NAME
                                                  and not path.is_dir()):
                continue
            f = JigsawsFile(task, m["user"], m["trial"], path,
                            jigsaws_transcription_path(root, task, m["user"], m["trial"]))
            found.setdefault(f.id, f)
    return [found[k] for k in sorted(found)]


def find_jigsaws_transcriptions(root: Path, task: str) -> list[Path]:
    folder = readable_folder(Path(root) / task / JIGSAWS_TRANSCRIPTION_DIR)
    return sorted(folder.glob(f"{task}_*.txt"))


# ---- RARP-45 ---------------------------------------------------------------------------------

RARP45_SPLITS: tuple[str, ...] = ("train", "test")
RARP45_SPLIT_DIR = "RARP-45_{split}"  #: the archive folder of each split
RARP45_VIDEO_GLOB = "*_sync.avi"  #: searched at any depth below the split folder
#: the left endoscope camera: the one read where a folder holds both (the paper's code globs it)
RARP45_CAMERA = "EndoscopeImageMemory_0_sync.avi"
RARP45_SEGMENTS_SUFFIX = ".segments.txt"  #: replaces ``.avi`` in the video's name
#: other names a video may have been saved under (warned about, never read)
RARP45_VIDEO_SUFFIXES = (".avi", ".mp4", ".mov", ".mkv")


@dataclass(frozen=True)
class Rarp45File:
    split: str  #: ``train`` or ``test``: the official folder it was found in
    id: str
    video: Path
    segments: Path


def rarp45_split_dirs(root: Path) -> dict[str, Path]:
    """``{"train": .../RARP-45_train, "test": ...}`` for the splits present under ``root``;
    ``root`` may itself be a split folder."""
    root = Path(root)
    dirs = {}
    for split in RARP45_SPLITS:
        name = RARP45_SPLIT_DIR.format(split=split)
        if root.name == name:
            dirs[split] = root
        elif (root / name).is_dir():
            dirs[split] = root / name
    return dirs


def rarp45_segments_path(video: Path) -> Path:
    return video.with_name(video.name[: -len(".avi")] + RARP45_SEGMENTS_SUFFIX)


def find_rarp45_videos(root: Path) -> list[Rarp45File]:
    """Every RARP-45 video below ``root``, sorted by split then id. Raises if two videos would
    get the same id."""
    found: list[Rarp45File] = []
    seen: dict[str, Path] = {}
    for split, split_dir in rarp45_split_dirs(root).items():
        for folder in (split_dir, *folders_below(split_dir)):
            readable_folder(folder)
        for video in find_below(split_dir, RARP45_VIDEO_GLOB):
            parts = video.relative_to(split_dir).parts
            if len(parts) > 1 and parts[0] in RARP45_SPLITS:
                parts = parts[1:]
            video_id = parts[0] if len(parts) > 1 else video.stem
            if video_id in seen:
                other = seen[video_id]
                if other.parent == video.parent and RARP45_CAMERA in (video.name, other.name):
                    # both cameras of one recording: the left one, as the paper's code reads
                    keep = video if video.name == RARP45_CAMERA else other
                    seen[video_id] = keep
                    found = [f for f in found if f.id != video_id]
                    found.append(Rarp45File(split, video_id, keep, rarp45_segments_path(keep)))
                    continue
                raise DataError(f"{video}: RARP-45 video id {video_id!r} is also used by "
                                f"{other}")
            seen[video_id] = video
            found.append(Rarp45File(split, video_id, video, rarp45_segments_path(video)))
    return sorted(found, key=lambda f: (RARP45_SPLITS.index(f.split), f.id))


def rarp45_strays(root: Path, found: list[Rarp45File]) -> list[str]:
    """Warnings for the files below the split folders that look like RARP-45 data but are no
    found video's: a segments file without its video, a video named otherwise than
    ``*_sync.avi`` (``.AVI``, ``.mp4``, no ``_sync``). Skipping them silently would shrink a
    split without a word. A file beside a found video (an unsynchronised copy of it, say) is
    that recording's, not a lost one."""
    segments = {f.segments for f in found}
    read_folders = {f.video.parent for f in found}
    out = []
    for split_dir in rarp45_split_dirs(root).values():
        for path in find_below(split_dir, "*"):
            name = path.name.lower()
            if name.endswith(RARP45_SEGMENTS_SUFFIX):
                video = path.with_name(path.name[:-len(RARP45_SEGMENTS_SUFFIX)] + ".avi")
                if path in segments or video.is_file():  # the other camera's: not a stray
                    continue
                out.append(f"{path}: a segments file without its video "
                           f"({path.name[:-len(RARP45_SEGMENTS_SUFFIX)]}.avi); skipped")
            elif (name.endswith(RARP45_VIDEO_SUFFIXES) and path.parent not in read_folders
                  and path.is_file() and not fnmatch.fnmatchcase(path.name, RARP45_VIDEO_GLOB)):
                out.append(f"{path}: not named as a RARP-45 video ({RARP45_VIDEO_GLOB}); "
                           "skipped")
    return out
