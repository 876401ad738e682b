"""Reading a dataset's small text files (labels, transcriptions, kinematics) with one-line
errors: every loader needs the same refusals, and each must name the file and the line.

A UTF-8 byte-order mark is dropped (Windows editors write one). Anything but a regular file
(a FIFO or a device named like a label file) is refused before it is opened, so a read can
never block.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from gesturebench.errors import DataError

__all__ = ["read_data_text"]


def read_data_text(path: str | os.PathLike[str], what: str = "file") -> str:
    """The text of ``path``; :class:`DataError` naming it (and the line of a byte that is not
    UTF-8) when it is missing, unreadable, not a regular file or not UTF-8 text."""
    path = Path(path)
    try:
        mode = path.stat().st_mode
        if not stat.S_ISREG(mode):
            raise DataError(f"{path}: not a regular file (a {_kind(mode)}); expected a {what}")
        data = path.read_bytes()
    except OSError as exc:
        raise DataError(f"{path}: cannot read {what} ({exc.strerror or exc})") from None
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise DataError(f"{path}:{line}: not UTF-8 text (byte 0x{data[exc.start]:02x}); "
                        f"expected a {what}") from None


def _kind(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "folder"
    if stat.S_ISFIFO(mode):
        return "named pipe"
    if stat.S_ISSOCK(mode):
        return "socket"
    return "device"
