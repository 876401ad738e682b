"""Parsers for segment files, and per-frame label arrays built from them.

Every parser converts to the one convention used everywhere else: 0-based frames, ``end``
exclusive. Each segment remembers its file line so that later checks (against the video's real
frame count) can still point at ``file:line``.
"""

from __future__ import annotations

import re
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gesturebench.data.textfiles import read_data_text
from gesturebench.errors import DataError
from gesturebench.interfaces import UNLABELED

_GESTURE = re.compile(r"^G(\d+)$")


@dataclass(frozen=True)
class LabelledSegment:
    """Frames ``[start, end)`` labelled ``label``, read from ``path`` at ``line``."""

    start: int
    end: int
    label: str
    path: Path
    line: int

    @property
    def where(self) -> str:
        return f"{self.path}:{self.line}"


def gesture_number(gesture_id: str) -> int:
    """``"G12"`` → 12 (for sorting vocabularies by number, not by string)."""
    m = _GESTURE.match(gesture_id)
    if m is None:
        raise ValueError(f"not a gesture id: {gesture_id!r}")
    return int(m.group(1))


def _lines(path: Path) -> list[tuple[int, list[str]]]:
    text = read_data_text(path, "segments file")
    out = []
    for no, raw in enumerate(text.splitlines(), start=1):
        fields = raw.replace(",", " ").split()
        if fields:  # blank lines and trailing whitespace are fine
            out.append((no, fields))
    return out


def _int(path: Path, no: int, value: str, what: str) -> int:
    try:
        return int(value)
    except ValueError:
        raise DataError(f"{path}:{no}: {what} {value!r} is not an integer") from None


#: Two segments that share this many frames disagree on their boundary, by an inclusive
#: against exclusive end (``1 52 G1`` then ``52 90 G5``): mended, with a warning.
BOUNDARY_FRAMES = 1


def _resolve_overlaps(segments: list[LabelledSegment],
                      warnings: list[str] | None) -> list[LabelledSegment]:
    """Segments sorted by start, none overlapping. Two that share at most
    :data:`BOUNDARY_FRAMES` frames are mended as the paper's code reads them, the later line
    overwriting the shared frames (a segment around the other keeps its frames on both
    sides), and noted in ``warnings``. A wider overlap, or any without ``warnings``, is a
    :class:`DataError` naming both lines."""
    ordered = sorted(segments, key=lambda s: (s.start, s.line))
    overlaps = []
    for i, cur in enumerate(ordered):
        for prev in ordered[:i]:
            shared = min(prev.end, cur.end) - cur.start
            if shared <= 0:
                continue
            first, later = sorted((prev, cur), key=lambda s: s.line)
            if shared > BOUNDARY_FRAMES or warnings is None:
                raise DataError(f"{later.where}: segment {_shown(later)} overlaps the segment "
                                f"on line {first.line} ({_shown(first)}) by {shared} frame(s)")
            overlaps.append((first, later, shared))
    if not overlaps:
        return ordered
    assert warnings is not None
    for first, later, shared in overlaps:
        warnings.append(f"{later.where}: segment {_shown(later)} overlaps the segment on line "
                        f"{first.line} ({_shown(first)}) by {shared} frame(s); this later line "
                        "keeps the shared frame(s)")
    return _painted(ordered)


def _painted(segments: Sequence[LabelledSegment]) -> list[LabelledSegment]:
    """The runs left when each segment's frames are labelled in line order, a later line
    overwriting an earlier one (the paper's code fills its label array so)."""
    base = min(s.start for s in segments)
    owner: list[LabelledSegment | None] = [None] * (max(s.end for s in segments) - base)
    for seg in sorted(segments, key=lambda s: s.line):
        owner[seg.start - base:seg.end - base] = [seg] * (seg.end - seg.start)
    out: list[LabelledSegment] = []
    run_start = 0
    for i in range(1, len(owner) + 1):
        if i == len(owner) or owner[i] is not owner[run_start]:
            seg = owner[run_start]
            if seg is not None:
                out.append(LabelledSegment(base + run_start, base + i, seg.label, seg.path,
                                           seg.line))
            run_start = i
    return out


def _shown(segment: LabelledSegment) -> str:
    return segment.label or "unlabeled"


def parse_jigsaws_transcription(path: Path, known: Collection[str] | None = None, *,
                                warnings: list[str] | None = None) -> list[LabelledSegment]:
    """Read a JIGSAWS transcription: lines ``start end Gk``, 1-based and inclusive.

    Returns segments sorted by start, converted to 0-based half-open ``[start-1, end)``.
    ``known`` restricts the gesture ids (``None``: any ``G<number>``). Malformed lines,
    unknown labels and overlapping segments (but for a one-frame boundary, mended and noted
    in ``warnings`` where given) raise :class:`DataError` naming ``file:line``.
    """
    path = Path(path)
    segments = []
    for no, fields in _lines(path):
        if len(fields) != 3:
            raise DataError(f"{path}:{no}: expected 'start end Gk', got {' '.join(fields)!r}")
        start = _int(path, no, fields[0], "start")
        end = _int(path, no, fields[1], "end")
        label = fields[2]
        if _GESTURE.match(label) is None or (known is not None and label not in known):
            hint = f"; known: {', '.join(sorted(known, key=gesture_number))}" if known else ""
            raise DataError(f"{path}:{no}: unknown gesture label {label!r}{hint}")
        if start < 1:
            raise DataError(f"{path}:{no}: start frame {start} < 1 (JIGSAWS frames are 1-based)")
        if end < start:
            raise DataError(f"{path}:{no}: end frame {end} is before start frame {start}")
        segments.append(LabelledSegment(start - 1, end, label, path, no))
    if not segments:  # a video without one labelled frame can neither train nor be scored
        raise DataError(f"{path}:1: empty transcription: no 'start end Gk' line")
    return _resolve_overlaps(segments, warnings)


def parse_rarp45_segments(path: Path, ids: Mapping[int, str | None], *,
                          warnings: list[str] | None = None) -> list[LabelledSegment]:
    """Read a RARP-45 segments file: lines ``start end id``, 0-based, end exclusive.

    ``ids`` maps each valid integer id to a gesture id, or to ``None`` for ids that mark
    unlabeled frames (0, "Other"); those segments are validated and then left out.
    Overlaps: as :func:`parse_jigsaws_transcription`.
    """
    path = Path(path)
    segments = []
    for no, fields in _lines(path):
        if len(fields) != 3:
            raise DataError(f"{path}:{no}: expected 'start end id', got {' '.join(fields)!r}")
        start = _int(path, no, fields[0], "start")
        end = _int(path, no, fields[1], "end")
        raw = _int(path, no, fields[2], "gesture id")
        if raw not in ids:
            raise DataError(f"{path}:{no}: unknown gesture id {raw}; known: "
                            f"{', '.join(str(i) for i in sorted(ids))}")
        if start < 0:
            raise DataError(f"{path}:{no}: start frame {start} < 0 (RARP-45 frames are 0-based)")
        if end <= start:
            raise DataError(f"{path}:{no}: end frame {end} is not after start frame {start} "
                            "(end is exclusive)")
        label = ids[raw]
        segments.append(LabelledSegment(start, end, label if label is not None else "", path, no))
    if not segments:  # a video without one labelled frame can neither train nor be scored
        raise DataError(f"{path}:1: empty segments file: no 'start end id' line")
    labelled = [s for s in _resolve_overlaps(segments, warnings) if s.label]
    if not labelled:
        raise DataError(f"{path}: every segment is unlabeled (id "
                        f"{', '.join(str(i) for i, g in ids.items() if g is None)}): no gesture "
                        "to train on or score")
    return labelled


def fit_to_frames(segments: Sequence[LabelledSegment], n_frames: int, tolerance: int,
                  warnings: list[str]) -> list[LabelledSegment]:
    """Hold segments to a video's real frame count.

    A segment ending at most ``tolerance`` frames past the end is clamped, with a warning (real
    JIGSAWS transcriptions overrun the decodable frames by a few); further past is a
    :class:`DataError` naming ``file:line``. A segment left empty by clamping is dropped.
    """
    out = []
    for s in segments:
        if s.end <= n_frames:
            out.append(s)
            continue
        over = s.end - n_frames
        if over > tolerance:
            raise DataError(f"{s.where}: segment {s.label} ends at frame {s.end} but the video "
                            f"has only {n_frames} decodable frames ({over} past the end; "
                            f"tolerance {tolerance})")
        if s.start >= n_frames:
            warnings.append(f"{s.where}: segment {s.label} starts after the last decodable frame "
                            f"({n_frames}); dropped")
            continue
        warnings.append(f"{s.where}: segment {s.label} ends {over} frame(s) past the video's "
                        f"{n_frames} decodable frames; clamped")
        out.append(LabelledSegment(s.start, n_frames, s.label, s.path, s.line))
    if segments and not out:  # the label file's fault, so it is the one named
        raise DataError(f"{segments[0].path}: no segment within the video's {n_frames} "
                        "decodable frames (each starts after its last frame): is this the "
                        "video's label file?")
    return out


def segments_to_labels(segments: Sequence[LabelledSegment], n_frames: int,
                       index: Mapping[str, int]) -> np.ndarray:
    """Per-frame int64 labels: ``index[label]`` inside segments, :data:`UNLABELED` elsewhere.
    Segments must already fit ``n_frames`` (see :func:`fit_to_frames`)."""
    labels = np.full(n_frames, UNLABELED, dtype=np.int64)
    for s in segments:
        labels[s.start:s.end] = index[s.label]
    return labels
