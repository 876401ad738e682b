"""Bridge-Prompt text prompts, built from a clip's label sequence.

A clip's *label sequence* is the run of its unique consecutive frame labels. Each run fills one
ordinal slot (at most ``max_act``); the four prompt kinds are made from it:

- count ("statistical"): ``"This clip contains two actions,"`` (the trailing comma is the
  Bridge-Prompt code's);
- ordinal: ``"this is the first action."`` -- the same for every clip, one per slot;
- semantic, one per slot: ``"Firstly, " + <one of 14 templates>``, or
  ``"The third action does not exist."`` for an empty slot;
- integrated: the clip's actions as sentences made from 9 longer templates, joined by spaces
  (empty slots are left out, and so is the count sentence, as in the code's active version).

Templates are drawn independently for every clip and slot from a ``random.Random`` the caller
seeds, so a step's prompts are reproducible. Both "step" templates, the short and the long,
have no full stop, as in the code ("Secondly, the step is positioning needle Thirdly, ...").
A prompt longer than CLIP's 77-token context (an integrated prompt of six long gesture names)
is cut by the tokenizer, which keeps the end-of-text token.

The loss compares clips by :attr:`ClipPrompts.keys`, whatever template was drawn; empty slots
match each other. ``positives="label"`` (the default, the code's ``gen_label`` on label ids)
keys a slot by its label value, and every unlabeled run -- lead-in, gap or tail -- by one
shared id, as the code gave them all label 0; two gestures with one text (G1 and G14 under
``g14_text: paper``) stay apart. ``positives="text"`` keys a slot by the text it names, so
lead-in, gap and tail are three different things and gestures sharing a text are positives.

Unlabeled runs (JIGSAWS lead-in, tail and gaps) are named by their place in the clip: the first
slot is the lead-in, the last slot the tail (a clip that is one unlabeled run counts as
lead-in, like the Bridge-Prompt code), any other is a gap. ``sil_text="paper"`` uses the
dataset's own texts (``Vocabulary.lead_in`` / ``tail``; JIGSAWS: "Waiting and preparing for the
surgery" / "Finishing the surgery"); ``sil_text="bridge-prompt"`` uses the code's "waiting and
preparing" / "finishing and waiting". A gap is ``gap_text``; by default the dataset's
unlabeled text when lead-in and tail share one (RARP-45: "other", which is what the code called
those frames everywhere), else the code's literal "SIL" (JIGSAWS).

Label text in ``index`` mode (the paper's "ind" ablation): a gesture is named by its
vocabulary index text, e.g. "Firstly, the person is Gesture 3." (``index_phrase="gesture"``,
the default), or by the bare number as the paper's code did, "Firstly, the person is 3."
(``index_phrase="bare"``). An unlabeled run is then "Gesture 0" / "0" in every slot: in the
code the SIL label was the text "0", so the lead-in/tail wording never fired, and an index-only
ablation should not carry descriptive text in any slot.
"""

from __future__ import annotations

import random
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

from gesturebench.errors import DataError, GestureBenchError
from gesturebench.interfaces import UNLABELED, LabelText, Vocabulary
from gesturebench_clip.text import INTEGRATED_TEMPLATES, SEMANTIC_TEMPLATES

#: Roles of an unlabeled run in a label sequence (gesture runs are their label value).
LEAD_IN = "lead_in"
TAIL = "tail"
GAP = "gap"
Slot = int | str

SilText = Literal["paper", "bridge-prompt"]
IndexPhrase = Literal["gesture", "bare"]
Positives = Literal["label", "text"]
#: The key every unlabeled run has under ``positives="label"`` (the code's label 0, "SIL").
UNLABELED_KEY = UNLABELED

ORDINALS = ("first", "second", "third", "fourth", "fifth", "sixth", "seventh", "eighth",
            "ninth", "tenth")
ORDINAL_ADVERBS = ("Firstly", "Secondly", "Thirdly", "Fourthly", "Fifthly", "Sixthly",
                   "Seventhly", "Eighthly", "Ninthly", "Tenthly")
COUNT_WORDS = ("no", "only one", "two", "three", "four", "five", "six", "seven", "eight",
               "nine", "ten")
#: The most actions per clip the wording supports.
MAX_ACT_LIMIT = len(ORDINALS)

#: The Bridge-Prompt code's wording for unlabeled lead-in and tail runs.
BRIDGE_PROMPT_SIL = {LEAD_IN: "waiting and preparing", TAIL: "finishing and waiting"}


def label_sequence(labels: Sequence[int]) -> tuple[int, ...]:
    """The unique consecutive labels of a clip, in order (``UNLABELED`` runs included)."""
    runs: list[int] = []
    for value in labels:
        value = int(value)
        if not runs or runs[-1] != value:
            runs.append(value)
    return tuple(runs)


def assign_roles(runs: Sequence[int]) -> tuple[Slot, ...]:
    """Replace each ``UNLABELED`` run by its role: lead-in (first slot), tail (last), gap."""
    last = len(runs) - 1
    out: list[Slot] = []
    for i, value in enumerate(runs):
        if value != UNLABELED:
            out.append(int(value))
        elif i == 0:
            out.append(LEAD_IN)
        elif i == last:
            out.append(TAIL)
        else:
            out.append(GAP)
    return tuple(out)


def ordinal_prompts(max_act: int) -> list[str]:
    """The ordinal prompts fed to the fusion module, one per slot."""
    return [f"this is the {ORDINALS[k]} action." for k in range(max_act)]


def count_prompt(n_actions: int) -> str:
    if n_actions == 0:
        return "This clip contains no actions."
    if n_actions == 1:
        return "This clip contains only one action,"
    return f"This clip contains {COUNT_WORDS[n_actions]} actions,"


def absent_prompt(k: int) -> str:
    return f"The {ORDINALS[k]} action does not exist."


@dataclass(frozen=True)
class ClipPrompts:
    """The prompts of one clip, and the label keys the loss compares clips by."""

    count: str
    semantic: tuple[str, ...]  #: one per slot, ``max_act`` long
    integrated: str
    #: per slot: its label value (``positives="label"``) or the text named there (``"text"``),
    #: ``None`` if empty
    keys: tuple[int | str | None, ...]
    n_actions: int


class PromptBuilder:
    """Turns label sequences into prompts for one tuning vocabulary.

    Labels are values of ``full_vocabulary``; the text may only name gestures of
    ``vocabulary`` (the tuning subset) -- any other raises :class:`DataError`, so an excluded
    gesture can never reach the text tower.
    """

    def __init__(self, vocabulary: Vocabulary, full_vocabulary: Vocabulary, *,
                 label_text: LabelText = "description", max_act: int = 6,
                 sil_text: SilText = "paper", gap_text: str | None = None,
                 index_phrase: IndexPhrase = "gesture", positives: Positives = "label") -> None:
        if not 1 <= max_act <= MAX_ACT_LIMIT:
            raise GestureBenchError(f"max_act must be 1..{MAX_ACT_LIMIT}, got {max_act}")
        if label_text not in ("description", "index"):
            raise GestureBenchError(f"label_text must be description|index, got {label_text!r}")
        if sil_text not in ("paper", "bridge-prompt"):
            raise GestureBenchError(f"sil_text must be paper|bridge-prompt, got {sil_text!r}")
        if index_phrase not in ("gesture", "bare"):
            raise GestureBenchError(f"index_phrase must be gesture|bare, got {index_phrase!r}")
        if positives not in ("label", "text"):
            raise GestureBenchError(f"positives must be label|text, got {positives!r}")
        self.positives = positives
        self.vocabulary = vocabulary
        self.full_vocabulary = full_vocabulary
        self.label_text = label_text
        self.max_act = max_act
        self.sil_text = sil_text
        if gap_text is None:
            shared = vocabulary.lead_in if vocabulary.lead_in == vocabulary.tail else None
            gap_text = shared or "SIL"
        self.gap_text = gap_text
        self.index_phrase = index_phrase
        self._allowed = set(vocabulary.ids)
        self.ordinals = ordinal_prompts(max_act)

    # ---- label text ------------------------------------------------------------------------

    def slot_text(self, slot: Slot) -> str:
        """What a slot's action is called in the text."""
        if isinstance(slot, str):
            return self._unlabeled_text(slot)
        if not 0 <= slot < len(self.full_vocabulary):
            raise DataError(f"label value {slot} is outside the vocabulary "
                            f"({len(self.full_vocabulary)} labels)")
        gesture = self.full_vocabulary.gestures[slot]
        if gesture.id not in self._allowed:
            raise DataError(f"gesture {gesture.id} is not in the tuning vocabulary "
                            f"({', '.join(self.vocabulary.ids)}); excluded gestures must never "
                            "reach the text")
        if self.label_text == "description":
            return gesture.description
        if self.index_phrase == "bare":
            digits = re.search(r"\d+", gesture.id)
            return digits.group(0) if digits else str(slot)
        return gesture.index_text

    def _unlabeled_text(self, role: str) -> str:
        if self.label_text == "index":
            return "0" if self.index_phrase == "bare" else "Gesture 0"
        if role == GAP:
            return self.gap_text
        if self.sil_text == "bridge-prompt":
            return BRIDGE_PROMPT_SIL[role]
        text = self.vocabulary.lead_in if role == LEAD_IN else self.vocabulary.tail
        return text if text is not None else self.gap_text

    # ---- prompts ---------------------------------------------------------------------------

    def build(self, slots: Sequence[Slot], rng: random.Random) -> ClipPrompts:
        """All prompts of a clip whose label sequence (with roles) is ``slots``."""
        if len(slots) > self.max_act:
            raise GestureBenchError(f"a clip has {len(slots)} actions, more than max_act="
                                    f"{self.max_act}; split or drop it first")
        texts = [self.slot_text(s) for s in slots]
        semantic: list[str] = []
        for k in range(self.max_act):
            if k < len(texts):
                template = SEMANTIC_TEMPLATES[rng.randrange(len(SEMANTIC_TEMPLATES))]
                semantic.append(f"{ORDINAL_ADVERBS[k]}, " + template.format(texts[k]))
            else:
                semantic.append(absent_prompt(k))
        integrated = " ".join(
            f"{ORDINAL_ADVERBS[k]}, "
            + INTEGRATED_TEMPLATES[rng.randrange(len(INTEGRATED_TEMPLATES))].format(text)
            for k, text in enumerate(texts))
        named: tuple[int | str, ...] = tuple(texts) if self.positives == "text" else tuple(
            UNLABELED_KEY if isinstance(slot, str) else int(slot) for slot in slots)
        keys = named + (None,) * (self.max_act - len(texts))
        return ClipPrompts(count=count_prompt(len(texts)), semantic=tuple(semantic),
                           integrated=integrated, keys=keys, n_actions=len(texts))
