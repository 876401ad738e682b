"""The 76 columns of a JIGSAWS kinematics file, and the named groups a suite may select.

Four manipulators of 19 columns each, in this order: the left and right master tool
manipulators (MTM, the surgeon's hands), then the left and right patient-side manipulators
(PSM, the instruments). Each block is the tool tip's position (3), rotation matrix (9),
linear velocity (3), angular velocity (3) and gripper angle (1). Plain Python: no numpy.
"""

from __future__ import annotations

ARMS = ("mtm_left", "mtm_right", "psm_left", "psm_right")
#: per-arm parts: (name, offset in the arm's block, width)
PARTS = (("position", 0, 3), ("rotation", 3, 9), ("velocity", 12, 6), ("gripper", 18, 1))
BLOCK = 19
N_COLUMNS = len(ARMS) * BLOCK  # 76


def _columns(arms: tuple[str, ...], parts: tuple[str, ...]) -> list[int]:
    out = []
    for a, arm in enumerate(ARMS):
        if arm not in arms:
            continue
        for name, offset, width in PARTS:
            if name in parts:
                out.extend(range(a * BLOCK + offset, a * BLOCK + offset + width))
    return out


def _groups() -> dict[str, list[int]]:
    parts = tuple(p for p, _, _ in PARTS)
    groups = {"all": list(range(N_COLUMNS)),
              "mtm": _columns(ARMS[:2], parts), "psm": _columns(ARMS[2:], parts)}
    for side in ("mtm", "psm"):
        arms = tuple(a for a in ARMS if a.startswith(side))
        for part in parts:
            groups[f"{side}_{part}"] = _columns(arms, (part,))
    return groups


#: group name -> 0-based column indices (``psm_position``: both instruments' tips, 6 columns)
GROUPS: dict[str, list[int]] = _groups()


def columns_of(groups: list[str]) -> list[int]:
    """Sorted unique columns of ``groups`` (names checked by the options model)."""
    return sorted({c for g in groups for c in GROUPS[g]})
