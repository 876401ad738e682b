"""SAR-RARP50 (EndoVis 2022): 50 RARP suturing videos, 7 gestures plus "other", 10 Hz labels.

Registered through the public hook with lazy ``"module:attr"`` strings, so listing plugins
imports this file and the options model only (no OpenCV, no numpy, no torch).

Its table layout scores as the challenge ranks (:mod:`.tables`).

Capabilities: ``generate`` (``gesturebench data synth --dataset sar-rarp50`` writes generated
data in the published layout) and ``fixture`` (``gesturebench.testing.write_fixture``
writes the small real-layout tree with the quirks of the release that the tests read).
"""

from __future__ import annotations

from typing import Any

from gesturebench.hookspecs import hookimpl

__version__ = "0.1.0"


@hookimpl
def gesturebench_register_datasets(register: Any) -> None:
    register("sar-rarp50", "gesturebench_sarrarp50.dataset:SarRarp50Dataset",
             options="gesturebench_sarrarp50.options:SarRarp50Options", label="SAR-RARP50",
             family="rarp", catalogue="gesturebench_sarrarp50.catalogue:sarrarp50_catalogue",
             capabilities=("generate", "fixture"),
             needs=("jigsaws",),  # the dataset base, the RARP-45 vocabulary
             summary="SAR-RARP50 (EndoVis 2022) RARP suturing, 10 Hz labels on 60 fps video, "
                     "official train/test split or k-fold CV")


@hookimpl
def gesturebench_register_tables(register: Any) -> None:
    register("sar-rarp50", "gesturebench_sarrarp50.tables:SarRarp50Tables",
             summary="SAR-RARP50: per-video accuracy, F1@10 and the challenge's "
                     "sqrt(acc x F1@10), mean ± std over the test videos")
