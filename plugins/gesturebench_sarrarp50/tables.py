"""The SAR-RARP50 report table, scored as the challenge ranks action recognition.

The challenge's evaluator (EndoVis 2022, SAR-RARP50) scores each test video's 10 Hz rows over
its 8 classes ("other" included): the video's accuracy (the share of rows predicted right)
and its segmental F1@10 (no class left out as background). Its action score is
√(mean accuracy × mean F1@10), the means over the test videos. This table gives those three
per row: accuracy and F1@10 as mean ± std over the test videos (seeds averaged per video),
and the score from the two means. The numbers are the challenge's when the cell scored what
it scores: ``extract: {stride: 6}`` (one feature per 10 Hz row at 60 fps) and the dataset's
``other: class``; a row scored otherwise (the 60 fps, other-dropped view) is named in a note.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from gesturebench.report.layouts import (
    LayoutOptions,
    TableLayout,
    drafts,
    encoder_label,
    row_meta,
)
from gesturebench.report.load import Result
from gesturebench.report.table import Cell, Column, Row, Table, fold_cell, natural_key

DATASET = "sar-rarp50"
#: feature frames per 10 Hz row at the release's 60 fps
ROW_STRIDE = 6
TASK = "RARP"
ACC, F1, SCORE = "acc", "f1@10", "score"


def by_video(r: Result) -> dict[str, dict[str, Any]]:
    """Each test video's own scores (``result.json``'s ``metrics.by_video``)."""
    return dict((r.raw.get("metrics") or {}).get("by_video") or {})


def video_cell(results: Sequence[Result], metric: str) -> Cell | None:
    """One value per test video (seeds averaged per video), over every fold's videos."""
    return fold_cell((vid, r.seed, scores.get(metric), r.synthetic)
                     for r in results for vid, scores in by_video(r).items())


def challenge_score(acc: Cell | None, f1: Cell | None) -> Cell | None:
    """√(mean accuracy × mean F1@10): the challenge's action score, from the two means."""
    if acc is None or f1 is None or acc.mean is None or f1.mean is None:
        return None
    return Cell(values=(math.sqrt(acc.mean * f1.mean),), folds=("all",), n_seeds=(1,),
                synthetic=acc.synthetic or f1.synthetic)


def scoring_differs(r: Result) -> str | None:
    """Why a cell was not scored as the challenge scores (``None``: it was)."""
    config = r.raw.get("config") or {}
    stride = int((config.get("extract") or {}).get("stride", 1))
    other = (config.get("dataset") or {}).get("other", "class")
    why = []
    if stride != ROW_STRIDE:
        why.append(f"stride {stride}, not {ROW_STRIDE} (one frame per 10 Hz row)")
    if other != "class":
        why.append("'other' unlabeled, not a class")
    return ", ".join(why) or None


class SarRarp50Tables(TableLayout):
    """One table per run of SAR-RARP50 results: accuracy, F1@10 and the challenge's score."""

    title = "SAR-RARP50 action recognition, scored as the challenge ranks it"

    def claims(self, result: Result) -> bool:
        return result.dataset == DATASET

    def build(self, results: Sequence[Result], options: LayoutOptions) -> list[Table]:
        mine = [r for r in results if self.claims(r) and r.ok]
        if not mine:
            return []
        columns = (Column(TASK, ACC), Column(TASK, F1), Column(TASK, SCORE))
        rows, differ = [], {}
        ordered = sorted(drafts(mine), key=lambda d: (natural_key(encoder_label(d.first)),
                                                      natural_key(d.key)))
        for draft in ordered:
            acc, f1 = video_cell(draft.results, ACC), video_cell(draft.results, F1)
            cells = {k: c for k, c in ((columns[0].key, acc), (columns[1].key, f1),
                                       (columns[2].key, challenge_score(acc, f1)))
                     if c is not None}
            label = f"{encoder_label(draft.first)}: {draft.key.split('/', 1)[-1]}"
            rows.append(Row(label=label, key=draft.key, cells=cells, meta=row_meta(draft)))
            for r in draft.results:
                if (why := scoring_differs(r)) is not None:
                    differ[label] = why
        notes = ["Acc. and F1@10: mean ± std over the test videos, each scored on its own "
                 "(the challenge's per-video scores); score: √(mean Acc. × mean F1@10), the "
                 "challenge's action-recognition ranking figure."]
        if differ:
            notes.append("Not the challenge's scoring: " + "; ".join(
                f"{label} ({why})" for label, why in differ.items()) + ".")
        return [Table(id="sar-rarp50", title="SAR-RARP50 action recognition, as the "
                      "challenge scores it (per test video, 8 classes at 10 Hz)",
                      columns=columns, rows=tuple(rows), pooling="per_video",
                      decimals=options.decimals, notes=tuple(notes))]
