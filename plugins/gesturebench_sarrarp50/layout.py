"""Where SAR-RARP50 keeps its files (the published layout, confirmed from public loaders).

One folder per video, holding the left endoscope video and the 10 Hz gesture labels::

    <root>/<split folders...>/video_NN/video_left.avi
    <root>/<split folders...>/video_NN/action_discrete.txt

The challenge toolkit (surgical-vision/SAR_RARP50-evaluation: its ``unpack`` command finds
video folders by ``video_left.avi``, its evaluation reads ``action_discrete.txt`` right under
each ``video_*`` folder) documents ``train1/``, ``train2/`` and ``test/`` split folders; other
public loaders unpack into ``training_set/`` and ``testing_set/``, and the training archive
also holds fragments such as ``video_11_1``. So any number of folder levels between the root
and ``video_*`` is accepted: a video below a folder whose name starts with ``test`` is in the
official test split, every other video trains. A video's id is its folder's name.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from gesturebench.errors import DataError

VIDEO_DIR_PREFIX = "video_"
VIDEO_FILE = "video_left.avi"
LABELS_FILE = "action_discrete.txt"
TEST_PREFIX = "test"  #: a split folder whose name starts with this holds the official test split


@dataclass(frozen=True)
class VideoFolder:
    id: str  #: the folder's name, e.g. ``video_41``
    split: str  #: ``train`` or ``test``
    video: Path
    labels: Path


def split_of(folder: Path, root: Path) -> str:
    """``test`` if a folder between ``root`` and the video folder starts with ``test``."""
    parents = folder.relative_to(root).parts[:-1]
    return "test" if any(p.lower().startswith(TEST_PREFIX) for p in parents) else "train"


def find_videos(root: Path) -> list[VideoFolder]:
    """Every video folder below ``root`` (a ``video_*`` folder holding the video or its
    labels), sorted by id. A folder that lacks one of the two files, or two folders with the
    same name, are :class:`DataError` naming the file."""
    root = Path(root)
    found: dict[str, VideoFolder] = {}
    for folder in sorted(p for p in root.rglob(f"{VIDEO_DIR_PREFIX}*") if p.is_dir()):
        video, labels = folder / VIDEO_FILE, folder / LABELS_FILE
        if not video.is_file() and not labels.is_file():
            continue  # not a video folder (e.g. a zip's leftover)
        for path, other in ((video, labels), (labels, video)):
            if not path.is_file():
                raise DataError(f"{path}: missing (the video folder has {other.name})")
        if folder.name in found:
            raise DataError(f"{folder}: video id {folder.name!r} is also used by "
                            f"{found[folder.name].video.parent}")
        found[folder.name] = VideoFolder(folder.name, split_of(folder, root), video, labels)
    return [found[k] for k in sorted(found)]
