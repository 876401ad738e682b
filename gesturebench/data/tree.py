"""Walking a dataset's folder tree, following linked folders.

Datasets are often assembled from several disks with symbolic links (a split folder, or one
video's folder, linked in). ``Path.rglob`` on Python 3.11 does not descend into a linked folder,
so its videos would vanish without a word; this walk follows links, and visits each real
folder once, so that a link back up the tree cannot loop.
"""

from __future__ import annotations

import fnmatch
import os
from collections.abc import Iterator
from pathlib import Path

__all__ = ["find_below", "folders_below"]


def folders_below(root: str | os.PathLike[str]) -> Iterator[Path]:
    """Every folder below ``root`` (not ``root`` itself), linked ones followed, each real
    folder once, parents before children; unreadable folders are yielded, not entered."""
    seen = {os.path.realpath(root)}
    pending = [Path(root)]
    while pending:
        folder = pending.pop()
        try:
            entries = sorted(os.scandir(folder), key=lambda e: e.name, reverse=True)
        except OSError:
            continue  # the loader's own checks say why, where it needs the folder
        for entry in entries:
            try:
                is_dir = entry.is_dir()  # follows a link
            except OSError:
                continue
            if not is_dir:
                continue
            real = os.path.realpath(entry.path)
            if real in seen:
                continue
            seen.add(real)
            yield Path(entry.path)
            pending.append(Path(entry.path))


def find_below(root: str | os.PathLike[str], pattern: str) -> list[Path]:
    """The paths below ``root`` (files and folders, linked folders followed) whose name
    matches the glob ``pattern``, sorted: ``Path.rglob(pattern)`` that sees linked folders."""
    out = []
    for folder in (Path(root), *folders_below(root)):
        try:
            names = os.listdir(folder)
        except OSError:
            continue
        out.extend(folder / n for n in names if fnmatch.fnmatchcase(n, pattern))
    return sorted(out)
