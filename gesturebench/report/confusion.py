"""Confusion matrices: per condition and task, true class × predicted class over frames.

Counts are summed over every fold and seed of the condition (every scored test frame), then
each row is divided by its sum: a row reads "of the frames of this gesture, the share predicted
as each". One figure per (experiment, task, condition), written to
``DIR/confusion/<experiment>/<task>/<condition>.png``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from gesturebench.report.layouts import encoder_label, generic_row_label
from gesturebench.report.load import Result
from gesturebench.report.plots import save_png
from gesturebench.report.table import natural_key
from gesturebench.report.timelines import with_predictions
from gesturebench.results import slug
from gesturebench.run.segmentations import read_segmentations


def confusion_counts(pairs: Sequence[tuple[np.ndarray, np.ndarray]], n_classes: int
                     ) -> np.ndarray:
    """``counts[t, p]``: frames of true class ``t`` predicted as ``p``."""
    counts = np.zeros((n_classes, n_classes), dtype=np.int64)
    for truth, prediction in pairs:
        ok = (truth >= 0) & (truth < n_classes) & (prediction >= 0) & (prediction < n_classes)
        np.add.at(counts, (truth[ok].astype(np.int64), prediction[ok].astype(np.int64)), 1)
    return counts


def row_normalised(counts: np.ndarray) -> np.ndarray:
    """Each row over its sum (a class without frames stays a row of zeros)."""
    sums = counts.sum(axis=1, keepdims=True)
    return np.divide(counts, sums, out=np.zeros(counts.shape, dtype=np.float64),
                     where=sums > 0)


def confusion_figure(title: str, matrix: np.ndarray, classes: Sequence[str],
                     frames: int) -> Figure:
    n = len(classes)
    side = max(4.0, 0.42 * n + 2.0)
    fig = Figure(figsize=(side + 1.0, side))
    ax = fig.add_axes((0.16, 0.14, 0.7, 0.72))
    image = ax.imshow(matrix, vmin=0.0, vmax=1.0, cmap="Blues")
    ax.set_xticks(range(n))
    ax.set_yticks(range(n))
    ax.set_xticklabels(classes, rotation=60, ha="right", fontsize=7)
    ax.set_yticklabels(classes, fontsize=7)
    ax.set_xlabel("predicted", fontsize=8)
    ax.set_ylabel("true", fontsize=8)
    ax.set_title(f"{title}\nrow-normalised over {frames} frames", fontsize=8)
    if n <= 20:
        for t in range(n):
            for p in range(n):
                if matrix[t, p] >= 0.005:
                    ax.text(p, t, f"{matrix[t, p]:.2f}", ha="center", va="center", fontsize=6,
                            color="white" if matrix[t, p] > 0.6 else "black")
    fig.colorbar(image, ax=ax, fraction=0.046, pad=0.04)
    return fig


def write_confusions(results: Sequence[Result], out_dir: Path | str) -> list[Path]:
    """One row-normalised confusion matrix per (experiment, task, condition)."""
    groups: dict[tuple[str, str, str], list[Result]] = {}
    for r in with_predictions(results):
        groups.setdefault((r.experiment, r.task, r.condition), []).append(r)
    written = []
    for (experiment, task, condition), members in sorted(
            groups.items(), key=lambda kv: (natural_key(kv[0][0]), natural_key(kv[0][1]),
                                            natural_key(encoder_label(kv[1][0])),
                                            natural_key(kv[0][2]))):
        pairs, classes = [], None
        for r in members:
            seg = read_segmentations(r.predictions)
            classes = classes or seg.classes
            pairs += [(v.truth, v.prediction) for v in seg.videos]
        counts = confusion_counts(pairs, len(classes))
        folds = len({r.fold for r in members})
        seeds = len({r.seed for r in members})
        title = (f"{experiment} · {task.replace('_', ' ')} · {generic_row_label(members[0])} "
                 f"({folds} fold{'s' if folds > 1 else ''}, {seeds} seed"
                 f"{'s' if seeds > 1 else ''})")
        fig = confusion_figure(title, row_normalised(counts), classes, int(counts.sum()))
        name = slug(condition.split("/", 1)[-1].replace("/", "_")) + ".png"
        written.append(save_png(fig, Path(out_dir, "confusion", slug(experiment), slug(task),
                                          name)))
    return written
