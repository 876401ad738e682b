"""The table model every renderer draws: rows × (task × metric) columns of fold statistics.

A :class:`Cell` holds one value per fold. Seeds are averaged *within* a fold first, so the spread
shown is the spread across folds (LOUO users), the variation the paper's boxplots show; the number of
seeds is kept for the caption. Means and sample standard deviations (ddof=1) are computed here, and
the "best" of a column is chosen here, on the rounded values the reader sees, so that every format
bolds the same cells.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from decimal import ROUND_HALF_UP, Decimal
from typing import Literal

import numpy as np

from gesturebench.interfaces import natural_key  # plugins' tables import it from here too


@dataclass(frozen=True)
class Metric:
    key: str  #: as in result.json, e.g. ``f1@10``
    label: str  #: column header, e.g. ``F1@10``
    higher_is_better: bool = True


#: The paper's metrics, in its column order. All are percentages where higher is better.
METRICS: dict[str, Metric] = {m.key: m for m in (
    Metric("acc", "Acc."), Metric("edit", "Edit"), Metric("f1@10", "F1@10"),
    Metric("f1@25", "F1@25"), Metric("f1@50", "F1@50"),
)}
METRIC_ORDER: tuple[str, ...] = tuple(METRICS)

TableKind = Literal["metrics", "per_gesture"]


@dataclass(frozen=True)
class Column:
    """One column: a metric (or one gesture's F1@10) of one task."""

    task: str
    metric: str
    gesture: str | None = None

    @property
    def key(self) -> str:
        return f"{self.task}/{self.metric}" + (f"/{self.gesture}" if self.gesture else "")

    @property
    def label(self) -> str:
        if self.gesture:
            return self.gesture
        metric = METRICS.get(self.metric)
        return metric.label if metric else self.metric

    @property
    def higher_is_better(self) -> bool:
        metric = METRICS.get(self.metric)
        return metric.higher_is_better if metric else True


@dataclass(frozen=True)
class Significance:
    """A cell against the same column of a baseline row (``report --significance``): the
    paired sign-flip test over folds and the bootstrap interval of the mean difference."""

    baseline: str  #: the baseline row's label
    n: int  #: folds both rows have
    mean_difference: float  #: this row − the baseline, mean over those folds
    p: float  #: two-sided
    ci_low: float
    ci_high: float
    exact: bool  #: every sign pattern enumerated (else a random sample of them)
    alpha: float = 0.05

    @property
    def significant(self) -> bool:
        return self.p < self.alpha


@dataclass(frozen=True)
class Cell:
    """The statistics of one (row, column): one value per fold, seeds averaged within a fold."""

    values: tuple[float, ...] = ()
    folds: tuple[str, ...] = ()
    n_seeds: tuple[int, ...] = ()  #: seeds averaged in each fold
    synthetic: bool = False  #: any of its results came from synthetic data
    seen: bool = False  #: per-gesture tables: the row's encoder was tuned on this gesture
    delta: float | None = None  #: compare tables: run B − run A of the displayed means
    flag: bool = False  #: reference tables: |Δ| exceeds the run's std over folds
    test: Significance | None = None  #: ``report --significance``: against the baseline row

    @property
    def n(self) -> int:
        return len(self.values)

    @property
    def mean(self) -> float | None:
        return float(np.mean(self.values)) if self.values else None

    @property
    def std(self) -> float | None:
        """Sample standard deviation over folds (ddof=1); ``None`` for a single fold."""
        return float(np.std(self.values, ddof=1)) if len(self.values) > 1 else None


@dataclass(frozen=True)
class Row:
    label: str
    key: str  #: stable identity across runs (used by ``--compare``)
    cells: dict[str, Cell]  #: by :attr:`Column.key`; an absent key is a missing cell
    group: int = 0  #: a single rule is drawn where the group changes (e.g. encoder families)
    block: int = 0  #: a double rule where the block changes; "best" is chosen within a block
    meta: dict[str, str] = field(default_factory=dict)  #: experiment, condition, ... for CSV
    #: compare tables: ``a``, ``b`` or ``delta``; ``quoted``: numbers quoted from a publication
    #: (not computed here); ``reference``: published values beside a run's (``""`` otherwise)
    role: str = ""

    @property
    def computed(self) -> bool:
        """Whether the row holds this run's own numbers (only those can be "best")."""
        return self.role not in ("delta", "quoted", "reference")


@dataclass(frozen=True)
class Shown:
    """A cell as displayed: the strings every renderer formats its own way."""

    status: Literal["value", "missing", "seen", "delta"]
    mean: str = ""
    std: str = ""  #: empty when there is a single fold
    bold: bool = False
    synthetic: bool = False
    flag: bool = False  #: reference tables: |Δ| exceeds the run's std over folds
    significant: bool = False  #: ``--significance``: differs from the baseline row


@dataclass(frozen=True)
class Table:
    id: str  #: file-name-safe identity, e.g. ``table3`` or ``exp-encoders``
    title: str
    columns: tuple[Column, ...]
    rows: tuple[Row, ...]
    number: str | None = None  #: the paper's table number, when this is a paper layout
    kind: TableKind = "metrics"
    pooling: str = "pooled"
    decimals: int = 2
    notes: tuple[str, ...] = ()  #: extra caption sentences
    bold_best: bool = True
    per_gesture: str = "f1@10"  #: per-gesture tables: ``frame`` or ``f1@10``
    baseline: str | None = None  #: ``--significance``: the label of the baseline row

    # ---- display -------------------------------------------------------------------------

    def fmt(self, value: float) -> str:
        """Round half up on the value's shortest decimal form (66.125 → 66.13, as a reader
        rounding the printed number would; plain ``format`` would round half to even)."""
        quantum = Decimal(1).scaleb(-self.decimals)
        rounded = Decimal(repr(float(value))).quantize(quantum, rounding=ROUND_HALF_UP)
        return str(rounded).lstrip("-") if rounded == 0 else str(rounded)  # no "-0.00"

    def displayed(self, value: float) -> float:
        """The value as the reader sees it (rounded to the shown decimals)."""
        return float(self.fmt(value))

    def task_groups(self) -> list[tuple[str, int]]:
        """Consecutive columns of one task: ``[(task, span), ...]``."""
        groups: list[tuple[str, int]] = []
        for col in self.columns:
            if groups and groups[-1][0] == col.task:
                groups[-1] = (col.task, groups[-1][1] + 1)
            else:
                groups.append((col.task, 1))
        return groups

    @property
    def single_task(self) -> bool:
        return len({c.task for c in self.columns}) <= 1

    def best(self) -> set[tuple[int, str]]:
        """(row index, column key) of the best displayed value per column and block; ties all."""
        if not self.bold_best:
            return set()
        best: set[tuple[int, str]] = set()
        for col in self.columns:
            by_block: dict[int, list[tuple[int, float]]] = {}
            for i, row in enumerate(self.rows):
                cell = row.cells.get(col.key)
                if cell is None or cell.seen or cell.mean is None or not row.computed:
                    continue
                by_block.setdefault(row.block, []).append((i, self.displayed(cell.mean)))
            for entries in by_block.values():
                if len(entries) < 2:  # a row alone is not "best" of anything
                    continue
                pick = max if col.higher_is_better else min
                top = pick(v for _, v in entries)
                best.update((i, col.key) for i, v in entries if v == top)
        return best

    def shown(self) -> list[list[Shown]]:
        """Every cell as displayed, row by row, in column order."""
        best = self.best()
        out: list[list[Shown]] = []
        for i, row in enumerate(self.rows):
            line: list[Shown] = []
            for col in self.columns:
                cell = row.cells.get(col.key)
                line.append(self._show(cell, (i, col.key) in best))
            out.append(line)
        return out

    def _show(self, cell: Cell | None, bold: bool) -> Shown:
        if cell is None:
            return Shown("missing")
        if cell.seen:
            return Shown("seen", synthetic=False)
        if cell.delta is not None:
            text = self.fmt(cell.delta)
            if float(text) > 0:
                text = "+" + text
            elif float(text) == 0:
                text = self.fmt(0.0)
            return Shown("delta", mean=text, synthetic=cell.synthetic, flag=cell.flag)
        if cell.mean is None:
            return Shown("missing")
        std = cell.std
        return Shown("value", mean=self.fmt(cell.mean),
                     std=self.fmt(std) if std is not None else "", bold=bold,
                     synthetic=cell.synthetic,
                     significant=cell.test is not None and cell.test.significant)

    # ---- caption -------------------------------------------------------------------------

    @property
    def synthetic(self) -> bool:
        return any(c.synthetic for r in self.rows for c in r.cells.values())

    @property
    def has_seen(self) -> bool:
        return any(c.seen for r in self.rows for c in r.cells.values())

    @property
    def has_flag(self) -> bool:
        return any(c.flag for r in self.rows for c in r.cells.values())

    @property
    def has_quoted(self) -> bool:
        return any(r.role == "quoted" for r in self.rows)

    @property
    def has_missing(self) -> bool:
        return any(shown.status == "missing" for line in self.shown() for shown in line)

    def fold_counts(self) -> list[int]:
        return sorted({c.n for r in self.rows if r.computed for c in r.cells.values()
                       if c.values})

    def seed_counts(self) -> list[int]:
        return sorted({s for r in self.rows if r.computed for c in r.cells.values()
                       for s in c.n_seeds})

    def caption(self, missing: str = "--", seen: str = "–") -> str:
        """Plain-text caption (± † are kept as Unicode; renderers translate them). ``missing``
        and ``seen`` are the marks the renderer draws for those cells."""
        parts = [self.title.rstrip(".") + "."]
        parts.extend(self.notes)
        parts.append(self._statistics_sentence())
        if self.bold_best and any(r.cells for r in self.rows):
            scope = " within each block" if len({r.block for r in self.rows}) > 1 else ""
            parts.append(f"Bold: best per column{scope} (higher is better), compared on the "
                         "displayed values; ties are all bold; a lone value is not bold.")
        if self.has_seen:
            parts.append(f"{seen}: the gesture was seen in prompt-tuning (not zero-shot).")
        if self.has_missing:
            parts.append(f"{missing}: no result.")
        if self.has_flag:
            parts.append("‡: |Δ| exceeds this run's std over folds.")
        if self.baseline is not None:
            parts.append(self.significance_sentence())
        if self.synthetic:
            parts.append("†: synthetic data (the figures check the pipeline; they are not the "
                         "paper's results).")
        return " ".join(parts)

    def significance_sentence(self) -> str:
        """What the ``--significance`` marker means (the caption says it once per table)."""
        tests = [c.test for r in self.rows for c in r.cells.values() if c.test is not None]
        if not tests:
            return (f"Significance: no cell of another row shares folds with the baseline row "
                    f"{self.baseline}; nothing was tested.")
        alpha = tests[0].alpha
        exact = "exact " if all(t.exact for t in tests) else ""
        return (f"*: differs from the baseline row {self.baseline} (two-sided paired "
                f"{exact}sign-flip test over folds of the row − baseline differences, seeds "
                f"averaged within each fold first; p < {alpha:g}); unmarked: p ≥ {alpha:g}. "
                "p-values and bootstrap 95% CIs of the mean difference are in the CSV and "
                "HTML reports.")

    def _statistics_sentence(self) -> str:
        folds = self.fold_counts()
        if not folds and any(r.cells for r in self.rows):
            return "No value of this run."
        n = _span(folds) if folds else "0"
        seeds = self.seed_counts()
        seed_text = (f"; seeds averaged within each fold ({_span(seeds)} seeds)"
                     if seeds and max(seeds) > 1 else "")
        single = ("; a cell from one fold shows no std" if folds and min(folds) == 1 else "")
        pooling = (_PER_GESTURE_TEXT.get(self.per_gesture, self.per_gesture)
                   if self.kind == "per_gesture" else _POOLING_TEXT.get(self.pooling,
                                                                         self.pooling))
        fold_word = "fold" if n == "1" else "folds"
        return (f"Mean ± std (sample std, ddof=1) over n={n} {fold_word}{seed_text}{single}; "
                f"metrics {pooling}.")


_PER_GESTURE_TEXT = {
    "f1@10": "per-class segmental F1@10 from counts pooled over the fold's test videos",
    "frame": "per-class frame-wise F1, 2TP/(2TP+FP+FN) over the fold's test frames",
}
_POOLING_TEXT = {
    "pooled": "pooled over each fold's test videos (pooling: pooled)",
    "per_video": "averaged over each fold's test videos (pooling: per_video)",
}


def _span(values: Sequence[int]) -> str:
    return str(values[0]) if values[0] == values[-1] else f"{values[0]}–{values[-1]}"


def fold_cell(samples: Iterable[tuple[str, int, float | None, bool]]) -> Cell | None:
    """Build a cell from ``(fold, seed, value, synthetic)`` samples: seeds averaged per fold.

    ``None`` values (a metric the runner could not compute) are skipped; a cell without any
    value is missing (``None``).
    """
    by_fold: dict[str, list[float]] = {}
    synthetic = False
    for fold, _seed, value, is_synthetic in samples:
        if value is None or (isinstance(value, float) and math.isnan(value)):
            continue
        by_fold.setdefault(fold, []).append(float(value))
        synthetic = synthetic or is_synthetic
    if not by_fold:
        return None
    folds = tuple(sorted(by_fold, key=natural_key))
    return Cell(values=tuple(float(np.mean(by_fold[f])) for f in folds), folds=folds,
                n_seeds=tuple(len(by_fold[f]) for f in folds), synthetic=synthetic)


