"""Built-in gesturebench plugin: open-vocabulary gesture recognition.

Heads that name gestures by their label texts (``text-match``, trained on nothing; ``gzsl``,
a supervised head for the seen gestures stacked with text matching for the unseen ones), the
``open-vocabulary`` protocol (the head sees only the tuning subset's labels) and its report
tables. Registration only: numpy and torch are imported when an object is created.
"""

from __future__ import annotations

from typing import Any

from gesturebench.capabilities import LABEL_TEXTS, VIDEO_USERS
from gesturebench.hookspecs import hookimpl

__version__ = "0.1.0"


@hookimpl
def gesturebench_register_heads(register: Any) -> None:
    register("text-match", "gesturebench_openvocab.heads:TextMatchHead", label="text-match",
             options="gesturebench_openvocab.options:TextMatchOptions", family="open-vocabulary",
             capabilities=(LABEL_TEXTS,),
             summary="each frame is the gesture whose label text is most similar (no "
                     "training); decode: argmax | smooth | viterbi (duration prior)")
    register("gzsl", "gesturebench_openvocab.heads:GzslHead", label="GZSL",
             options="gesturebench_openvocab.options:GzslOptions", family="open-vocabulary",
             capabilities=(LABEL_TEXTS, VIDEO_USERS),
             summary="a supervised head (MS-TCN++) for the seen gestures, text matching for "
                     "the unseen ones, by calibrated stacking on a held-out training user")


@hookimpl
def gesturebench_register_protocols(register: Any) -> None:
    register("open-vocabulary", "gesturebench_openvocab.protocol:OpenVocabulary",
             options="gesturebench_openvocab.options:OpenVocabularyOptions",
             needs=("protocols",),  # it is the zero-shot protocol, with its options
             summary="tune on a gesture subset as zero-shot; the head sees only its labels; "
                     "scored on every gesture")


@hookimpl
def gesturebench_register_tables(register: Any) -> None:
    register("open-vocabulary", "gesturebench_openvocab.tables:OpenVocabularyTables",
             summary="open-vocabulary tables: text matching beside the paper's supervised "
                     "head, with its Tables 5 and 7 rows")
