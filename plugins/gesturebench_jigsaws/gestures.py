"""The label texts of JIGSAWS and RARP-45.

JIGSAWS descriptions are the paper's appendix Table 6, lower-cased (as the paper's code writes
them in its gesture mapping), with one correction: Table 6 gives G14 the text of G1,
"reaching for needle with right hand", a copied line. G14 is JIGSAWS' own "reaching for suture
with right hand", as in the paper code's MS-TCN ``mapping.txt`` (the code's Bridge-Prompt
mapping stops at G10, so it has no G14 text of its own). ``g14_text="paper"`` reproduces the
table, under which G1 and G14 frames name one text. RARP-45 texts are those of the paper
code's ``rarp_45_mapping.json``.
"""

from __future__ import annotations

from gesturebench.errors import GestureBenchError
from gesturebench.interfaces import Gesture, Vocabulary

JIGSAWS_DESCRIPTIONS: dict[str, str] = {
    "G1": "Reaching for needle with right hand",
    "G2": "Positioning needle",
    "G3": "Pushing needle through tissue",
    "G4": "Transferring needle from left to right",
    "G5": "Moving to center with needle in grip",
    "G6": "Pulling suture with left hand",
    "G7": "Pulling suture with right hand",
    "G8": "Orienting needle",
    "G9": "Using right hand to help tighten suture",
    "G10": "Loosening more suture",
    "G11": "Dropping suture at end and moving to end points",
    "G12": "Reaching for needle with left hand",
    "G13": "Making C loop around right hand",
    "G14": "Reaching for suture with right hand",  # JIGSAWS; Table 6 repeats G1's text
    "G15": "Pulling suture with both hands",
}
#: Table 6's G14 line, a copy of G1's (``g14_text="paper"``).
PAPER_G14 = "Reaching for needle with right hand"
#: Where the G14 text comes from: JIGSAWS (the default) or the paper's Table 6.
G14_TEXTS = ("jigsaws", "paper")
JIGSAWS_LEAD_IN = "Waiting and preparing for the surgery"
JIGSAWS_TAIL = "Finishing the surgery"

#: RARP-45 integer id → gesture id; 0 ("Other") marks unlabeled frames.
RARP45_IDS: dict[int, str | None] = {0: None, **{i: f"G{i}" for i in range(1, 8)}}
RARP45_OTHER = "other"
RARP45_DESCRIPTIONS: dict[str, str] = {
    "G1": "picking-up the needle",
    "G2": "positioning the needle tip",
    "G3": "pushing the needle through the tissue",
    "G4": "pulling the needle out of the tissue",
    "G5": "tying a knot",
    "G6": "cutting the suture",
    "G7": "returning/dropping the needle",
}


def gesture(gesture_id: str, description: str) -> Gesture:
    """A gesture with its lower-cased description and its index-only text ("Gesture 3")."""
    return Gesture(gesture_id, description.lower(), f"Gesture {gesture_id[1:]}")


def jigsaws_descriptions(g14_text: str = "jigsaws") -> dict[str, str]:
    """The 15 JIGSAWS descriptions, G14's from ``g14_text`` (``jigsaws`` or ``paper``)."""
    if g14_text not in G14_TEXTS:
        raise GestureBenchError(f"g14_text must be {'|'.join(G14_TEXTS)}, got {g14_text!r}")
    if g14_text == "paper":
        return {**JIGSAWS_DESCRIPTIONS, "G14": PAPER_G14}
    return dict(JIGSAWS_DESCRIPTIONS)


def jigsaws_vocabulary(gesture_ids: list[str] | tuple[str, ...] | None = None,
                       g14_text: str = "jigsaws") -> Vocabulary:
    """JIGSAWS gestures (all 15, or ``gesture_ids``) in gesture-number order."""
    texts = jigsaws_descriptions(g14_text)
    ids = [g for g in texts if gesture_ids is None or g in set(gesture_ids)]
    return Vocabulary(tuple(gesture(g, texts[g]) for g in ids),
                      lead_in=JIGSAWS_LEAD_IN, tail=JIGSAWS_TAIL)


def rarp45_vocabulary() -> Vocabulary:
    """The 7 RARP-45 gestures. "Other" frames are unlabeled; their text ("other", the paper
    code's label 0) is given as the lead-in/tail text, the only text those frames have."""
    return Vocabulary(tuple(gesture(g, d) for g, d in RARP45_DESCRIPTIONS.items()),
                      lead_in=RARP45_OTHER, tail=RARP45_OTHER)
