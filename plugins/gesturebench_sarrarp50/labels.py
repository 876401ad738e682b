"""``action_discrete.txt``: one ``frame_index,class_id`` line every 6 frames (10 Hz at 60 fps).

Parsing is strict: frame indices are non-negative integers, strictly increasing; class ids are
0 ("other") to 7. Anything else is a :class:`DataError` naming ``file:line``. Blank lines
(the release's files may end with one) are ignored.

**Expansion to video frames.** An annotation labels the frame it names and the frames after it
up to the next annotation (sample and hold). The last annotation holds for one annotation
period (``round(fps / 10)`` frames, 6 at 60 fps); frames after that are unlabeled. This is the
rule of the public loaders: the challenge toolkit only scores the annotated 10 Hz frames, and
the public full-frame-rate loaders fill a per-frame array initialised to the ignore index
(``-100``) from the annotations, clamp at the video's last frame, and leave every frame after
the last annotation at the ignore index, so a video longer than its labels is never given
invented labels. A hold cut short by the video's end is normal; a row naming a frame past the
decodable end is dropped with a warning if it is at most ``tolerance`` frames past, and is a
:class:`DataError` naming its ``file:line`` otherwise.

Class 0 ("other") is gesture ``G0`` under the dataset's ``other: class`` (the challenge's 8
classes), and unlabeled under ``other: unlabeled``, as RARP-45's id 0 is; ``n`` is gesture
``Gn``. Frames no annotation covers are always unlabeled.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gesturebench.data.textfiles import read_data_text
from gesturebench.errors import DataError
from gesturebench.interfaces import UNLABELED

ANNOTATION_HZ = 10.0
#: SAR-RARP50 class id -> gesture id; 0 ("other") marks unlabeled frames
CLASS_IDS: dict[int, str | None] = {0: None, **{i: f"G{i}" for i in range(1, 8)}}


@dataclass(frozen=True)
class Annotation:
    frame: int
    class_id: int
    line: int


def annotation_period(fps: float) -> int:
    """Video frames per annotation: 6 at 60 fps."""
    return max(1, round(fps / ANNOTATION_HZ)) if fps > 0 else 6


def parse_action_discrete(path: Path) -> list[Annotation]:
    """The annotations of one file, in order; one-line :class:`DataError` on any bad line."""
    path = Path(path)
    text = read_data_text(path, "action_discrete.txt")
    out: list[Annotation] = []
    for no, raw in enumerate(text.splitlines(), start=1):
        fields = raw.replace(",", " ").split()
        if not fields:
            continue
        if len(fields) != 2:
            raise DataError(f"{path}:{no}: expected 'frame_index,class_id', got {raw.strip()!r}")
        try:
            frame, class_id = int(fields[0]), int(fields[1])
        except ValueError:
            raise DataError(f"{path}:{no}: expected two integers, got {raw.strip()!r}") from None
        if frame < 0:
            raise DataError(f"{path}:{no}: frame index {frame} < 0")
        if class_id not in CLASS_IDS:
            raise DataError(f"{path}:{no}: unknown class id {class_id}; known: "
                            f"{', '.join(str(i) for i in CLASS_IDS)}")
        if out and frame <= out[-1].frame:
            raise DataError(f"{path}:{no}: frame index {frame} is not after the previous "
                            f"annotation's ({out[-1].frame}, line {out[-1].line})")
        out.append(Annotation(frame, class_id, no))
    if not out:
        raise DataError(f"{path}: no annotation")
    return out


def expand(annotations: list[Annotation], path: Path, n_frames: int, fps: float,
           tolerance: int, warnings: list[str]) -> np.ndarray:
    """Per-frame class ids (``-1`` where no annotation holds) for a video of ``n_frames``.

    A hold cut short by the video's end is normal (the last row holds up to ``period - 1``
    frames the video may not have). A row that names a frame past the end is dropped with a
    warning, within ``tolerance`` frames; further past is a :class:`DataError`."""
    period = annotation_period(fps)
    out = np.full(n_frames, -1, dtype=np.int64)
    for a, nxt in zip(annotations, annotations[1:] + [None], strict=True):
        if a.frame >= n_frames:
            over = a.frame + 1 - n_frames
            if over > tolerance:
                raise DataError(f"{path}:{a.line}: annotation of frame {a.frame} is {over} "
                                f"frame(s) past the video's {n_frames} decodable frames "
                                f"(tolerance {tolerance})")
            warnings.append(f"{path}:{a.line}: annotation of frame {a.frame} is past the "
                            f"video's {n_frames} decodable frames; dropped")
            continue
        end = nxt.frame if nxt is not None else a.frame + period
        out[a.frame:min(end, n_frames)] = a.class_id
    gaps = [(a, b) for a, b in zip(annotations, annotations[1:], strict=False)
             if b.frame - a.frame >= 2 * period and a.frame < n_frames]
    if gaps:
        a, b = gaps[0]
        warnings.append(f"{path}:{a.line}: {len(gaps)} gap(s) in the {ANNOTATION_HZ:g} Hz "
                        f"annotations (one row every {period} frames), the first from frame "
                        f"{a.frame} (line {a.line}) to {b.frame} (line {b.line}); each row is "
                        "held until the next")
    tail = n_frames - min(n_frames, annotations[-1].frame + period)
    if tail > 0:
        warnings.append(f"{path}: the video has {tail} frame(s) after the last annotation "
                        f"(line {annotations[-1].line}); they are unlabeled")
    return out


def to_labels(class_ids: np.ndarray, index: dict[str, int]) -> np.ndarray:
    """Class ids -> label values of the vocabulary (``UNLABELED`` for gaps, and for "other"
    unless the vocabulary has it as ``G0``)."""
    lut = np.full(len(CLASS_IDS) + 1, UNLABELED, dtype=np.int64)  # last slot: -1 (no label)
    for cid, gesture in CLASS_IDS.items():
        if gesture is not None:
            lut[cid] = index[gesture]
    if "G0" in index:
        lut[0] = index["G0"]
    return lut[class_ids]
