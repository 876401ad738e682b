"""Where SAR-RARP50 keeps its files (the published layout, confirmed from public loaders).

One folder per video, holding the left endoscope video and the 10 Hz gesture labels::

    <root>/<split folders...>/video_NN/video_left.avi
    <root>/<split folders...>/video_NN/action_discrete.txt

The challenge toolkit (surgical-vision/SAR_RARP50-evaluation: its ``unpack`` command finds
video folders by ``video_left.avi``, its evaluation reads ``action_discrete.txt`` right under
each ``video_*`` folder) documents ``train1/``, ``train2/`` and ``test/`` split folders; other
public loaders unpack into ``training_set/`` and ``testing_set/``, and the training archive
also holds fragments such as ``video_11_1``. So any number of folder levels between the root
and ``video_*`` is accepted: a video below a folder with a word that starts with ``test``
(``test``, ``testing_set``, ``SAR_RARP50_test_set``) is in the official test split, every
other video trains. A video's id is its folder's name.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from gesturebench.data.tree import find_below
from gesturebench.errors import DataError

VIDEO_DIR_PREFIX = "video_"
VIDEO_FILE = "video_left.avi"
LABELS_FILE = "action_discrete.txt"
TEST_PREFIX = "test"  #: a split folder with a word starting so holds the official test split


@dataclass(frozen=True)
class VideoFolder:
    id: str  #: the folder's name, e.g. ``video_41``
    split: str  #: ``train`` or ``test``
    video: Path
    labels: Path


def split_of(folder: Path, root: Path) -> str:
    """``test`` if a folder between ``root`` and the video folder has a word that starts
    with ``test`` (``test/``, ``testing_set/``, ``SAR_RARP50_test_set/``), else ``train``."""
    parents = folder.relative_to(root).parts[:-1]
    words = (w for p in parents for w in re.split(r"[^a-z0-9]+", p.lower()))
    return "test" if any(w.startswith(TEST_PREFIX) for w in words) else "train"


#: the release's official test videos (``video_41`` to ``video_50``)
OFFICIAL_TEST = range(41, 51)


def official_split(video_id: str) -> str | None:
    """``test`` or ``train`` for a video id of the release (``video_41``, the fragment
    ``video_11_1``); ``None`` for another name."""
    m = re.fullmatch(rf"{VIDEO_DIR_PREFIX}(\d+)(?:_\d+)?", video_id)
    if m is None:
        return None
    return "test" if int(m.group(1)) in OFFICIAL_TEST else "train"


def find_videos(root: Path) -> list[VideoFolder]:
    """Every video folder below ``root`` (a ``video_*`` folder holding the video or its
    labels), sorted by id. A folder that lacks one of the two files, or two folders with the
    same name, are :class:`DataError` naming the file."""
    root = Path(root)
    found: dict[str, VideoFolder] = {}
    for folder in (p for p in find_below(root, f"{VIDEO_DIR_PREFIX}*") if p.is_dir()):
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
