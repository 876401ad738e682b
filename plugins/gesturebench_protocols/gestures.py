"""The gesture-subset grammar of the built-in protocols (no torch, no dataset needed).

A suite names a zero-shot tuning subset as ``gestures: none`` (no tuning), ``all``, a range
``G1-G5``, a list ``[G3, G4]``, or as the paper code's ``keep_labels: K``, which the dataset
maps onto its own label numbering (JIGSAWS: 6 is G1–G5; RARP-45: 3 is Other, G1 and G2).
The core knows none of this: it asks the protocol to write an axis value (``axis_text``).
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from typing import Any

_RANGE = re.compile(r"^G(\d+)\s*-\s*G?(\d+)$")
_ID = re.compile(r"^G(\d+)$")


def parse_gestures(value: Any) -> tuple[str, ...] | str | None:
    """``none``/null → None (no tuning); ``all`` → "all"; ``G1-G5`` or a list → ids.

    Raises :class:`ValueError` naming the bad item (the suite check reports it at its line).
    """
    if value is None or (isinstance(value, str) and value.lower() == "none"):
        return None
    if isinstance(value, str) and value.lower() == "all":
        return "all"
    items = value if isinstance(value, (list, tuple)) else [value]
    out: list[str] = []
    for item in items:
        if not isinstance(item, str):
            raise ValueError(f"a gesture is written like 'G3', not {item!r}")
        m = _RANGE.match(item.strip())
        if m:
            lo, hi = int(m.group(1)), int(m.group(2))
            if lo > hi:
                raise ValueError(f"empty gesture range {item!r}")
            out.extend(f"G{k}" for k in range(lo, hi + 1))
        elif _ID.match(item.strip()):
            out.append(item.strip())
        else:
            raise ValueError(f"a gesture is written like 'G3' or 'G1-G5', not {item!r}")
    if not out:
        raise ValueError("an empty gesture list; write none for no tuning")
    return tuple(dict.fromkeys(out))


def check_keep_labels(value: Any) -> int | None:
    """``keep_labels``: a whole number of at least 2 (1 keeps only the unlabeled frames)."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int) or value < 2:
        raise ValueError(f"keep_labels is a whole number >= 2 (the code's --keep_labels; 6 "
                         f"keeps JIGSAWS G1-G5), not {value!r}")
    return value


def gestures_text(ids: Sequence[str]) -> str:
    """``('G1', 'G2', 'G3')`` → ``G1-G3``; other lists are joined with ``+``."""
    nums = [int(m.group(1)) for g in ids if (m := _ID.match(str(g)))]
    if len(nums) == len(ids) and nums and nums == list(range(nums[0], nums[-1] + 1)):
        return f"G{nums[0]}-G{nums[-1]}" if len(nums) > 1 else f"G{nums[0]}"
    return "+".join(str(g) for g in ids)


def axis_text(axis: str, value: Any) -> str:
    """How an axis value is written in a cell's name: ``gestures=G1-G5``, ``none``."""
    if value is None:
        return "none"
    if isinstance(value, (list, tuple)):
        return gestures_text(value) if axis == "gestures" else "+".join(map(str, value))
    return str(value)
