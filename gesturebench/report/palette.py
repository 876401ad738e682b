"""One colour per gesture, the same in every figure of a report (timelines, legends).

Colours follow the gestures' ids in natural order over every task of the run (``G1`` always
has the first colour), from matplotlib's qualitative ``tab20`` and then ``tab20b``; the
unlabeled class is grey.
"""

from __future__ import annotations

from collections.abc import Iterable

import matplotlib

from gesturebench.report.table import natural_key
from gesturebench.run.segmentations import UNLABELED_ID

UNLABELED_COLOUR = "#BBBBBB"


def _colours() -> list[str]:
    out = []
    for name in ("tab20", "tab20b"):
        cmap = matplotlib.colormaps[name]
        # tab20 pairs a strong and a light tone: the strong ones first, then the light ones
        out += [matplotlib.colors.to_hex(cmap(i)) for i in (*range(0, 20, 2), *range(1, 20, 2))]
    return out


def gesture_colours(ids: Iterable[str]) -> dict[str, str]:
    """Class id → colour, for every id of the run."""
    palette = _colours()
    known = sorted({i for i in ids if i != UNLABELED_ID}, key=natural_key)
    colours = {g: palette[k % len(palette)] for k, g in enumerate(known)}
    colours[UNLABELED_ID] = UNLABELED_COLOUR
    return colours
