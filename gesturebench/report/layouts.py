"""Results → tables: table layouts from plugins, and the generic table of each experiment.

A table layout is a plugin (hook ``gesturebench_register_tables``): it *claims* results (the
paper's layouts claim those whose ``table:`` is one of the paper's numbers) and builds tables
from them. Every result that no layout claims lands in one generic table per experiment: rows
= conditions (encoder and the axes, as the protocol wrote them in the condition), columns =
task × metric. The building blocks below (row drafts, unique labels, metric rows) are public
so that layouts share the generic table's rules: seeds averaged within a fold, mean ± std over
folds, two different results for one cell refused.
"""

from __future__ import annotations

import abc
import re
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

from gesturebench.errors import GestureBenchError
from gesturebench.report.load import Result
from gesturebench.report.table import METRIC_ORDER, Cell, Column, Row, Table, fold_cell, natural_key

POOLINGS = ("pooled", "per_video")
#: per-gesture scores: frame-wise F1 (2TP / (2TP + FP + FN) over a fold's frames) or the
#: segmental F1@10; ``None`` lets each layout choose
PER_GESTURE = ("frame", "f1@10")


@dataclass(frozen=True)
class LayoutOptions:
    """What ``gesturebench report`` asks of every layout."""

    pooling: str = "pooled"
    decimals: int = 2
    per_gesture: str | None = None  #: ``frame``, ``f1@10`` or ``None`` (the layout's default)
    full: bool = False  #: every unseen gesture and every row, not only a published layout


@dataclass(frozen=True)
class ReferenceValue:
    """One published number: table id (``table3``), row label, column and value."""

    table: str
    row: str
    task: str
    metric: str | None  #: ``acc``, ``f1@10``, ...; ``None`` for a per-gesture column
    gesture: str | None
    value: float
    #: a caveat the publication itself calls for (a value it contradicts elsewhere, ...),
    #: printed among the notes of the table it is shown in
    note: str = ""

    def matches(self, column: Column) -> bool:
        if column.task != self.task:
            return False
        if self.gesture is not None:  # a per-gesture value, whichever per-gesture score
            return column.gesture == self.gesture
        return column.gesture is None and column.metric == self.metric


class TableLayout(abc.ABC):
    """A plugin's table layout (registered with ``gesturebench_register_tables``)."""

    #: one line for ``gesturebench plugins`` and for reference tables' captions
    title: str = ""

    @abc.abstractmethod
    def claims(self, result: Result) -> bool:
        """Whether ``result`` belongs to this layout's tables (and not to a generic one)."""

    @abc.abstractmethod
    def build(self, results: Sequence[Result], options: LayoutOptions) -> list[Table]:
        """Tables from ``results`` (every result of the run, so that a derived table can
        read another one's results); claimed results that fit no table may be left out."""

    def reference_values(self) -> Sequence[ReferenceValue]:
        """Published numbers to print beside a run's (``report --reference NAME``)."""
        return ()


def registered_layouts() -> list[tuple[str, TableLayout]]:
    """Every installed table layout, by name."""
    from gesturebench.plugins import registry

    return [(entry.name, entry.create()) for entry in registry("tables")]


# ---- labels ------------------------------------------------------------------------------

def encoder_label(result: Result) -> str:
    """The display label the run recorded (a suite's ``label:``, else the plugin's)."""
    return result.encoder_label or result.encoder


def task_label(task: str) -> str:
    return task.replace("_", " ")


def condition_axes_text(result: Result) -> list[str]:
    """The condition's axis parts, as the protocol wrote them (``gestures=G1-G5``)."""
    return [p for p in result.condition.split("/")[2:] if "=" in p]


def generic_row_label(result: Result) -> str:
    """The encoder, then what the axes change, as the condition writes them."""
    return ", ".join([encoder_label(result), *condition_axes_text(result)])


def order_tasks(tasks: Iterable[str], first: Sequence[str] = ()) -> list[str]:
    """``first`` (a layout's preferred order) then the others in natural order."""
    tasks = set(tasks)
    known = [t for t in first if t in tasks]
    return known + sorted(tasks - set(first), key=natural_key)


# ---- grouping ----------------------------------------------------------------------------

def row_key(result: Result) -> str:
    """The row a result belongs to: its condition without the cross-task source task (the
    source is the other task, so one "cross-task" row spans both tasks)."""
    parts = [p for p in result.condition.split("/") if not p.startswith("source_task=")]
    return "/".join(parts)


def split_by_source(results: Sequence[Result]) -> Callable[[Result], str]:
    """Row keys; keeps the source task in the key where one row × task would get two sources."""
    sources: dict[tuple[str, str], set[str]] = {}
    for r in results:
        sources.setdefault((row_key(r), r.task), set()).add(str(r.axes.get("source_task")))
    clash = {k for (k, _t), s in sources.items() if len(s) > 1}

    def key(r: Result) -> str:
        return r.condition if row_key(r) in clash else row_key(r)

    return key


def check_unique(results: Sequence[Result], key: Callable[[Result], str]) -> list[Result]:
    """Drop exact duplicates (one cell in two experiments); refuse two different results for one
    (row, task, fold, seed), naming both files."""
    seen: dict[tuple[str, str, str, int], Result] = {}
    unique: list[Result] = []
    for r in results:
        ident = (key(r), r.task, r.fold, r.seed)
        other = seen.get(ident)
        if other is None:
            seen[ident] = r
            unique.append(r)
            continue
        if (dict(other.pooled), dict(other.per_video), dict(other.per_gesture)) == (
                dict(r.pooled), dict(r.per_video), dict(r.per_gesture)):
            continue
        raise GestureBenchError(
            f"{r.path}: a second, different result for condition {r.condition!r}, task "
            f"{r.task}, fold {r.fold}, seed {r.seed} (the first is {other.path})")
    return unique


@dataclass
class RowDraft:
    """The results of one future row."""

    key: str
    results: list[Result]

    @property
    def first(self) -> Result:
        return self.results[0]


def drafts(results: Sequence[Result]) -> list[RowDraft]:
    key = split_by_source(results)
    unique = check_unique(results, key)
    found: dict[str, RowDraft] = {}
    for r in unique:
        found.setdefault(key(r), RowDraft(key(r), [])).results.append(r)
    return list(found.values())


def unique_labels(rows: Sequence[RowDraft], label: Callable[[Result], str],
                  prefix_encoder: bool) -> list[str]:
    """Row labels; where rows share one, add what tells them apart and differs among them: the
    encoder (condition tables), the head, the dataset; at last the condition itself."""
    labels = [label(d.first) for d in rows]
    attempts: list[tuple[Callable[[RowDraft], str], Callable[[str, str], str]]] = [
        (lambda d: d.first.head, lambda lab, v: f"{lab}, head={v}"),
        (lambda d: d.first.dataset, lambda lab, v: f"{lab}, dataset={v}"),
        (lambda d: d.key, lambda _lab, v: v),
    ]
    if prefix_encoder:
        attempts.insert(0, (lambda d: encoder_label(d.first), lambda lab, v: f"{v}: {lab}"))
    for value, extend in attempts:
        clashing: dict[str, list[int]] = {}
        for i, lab in enumerate(labels):
            clashing.setdefault(lab, []).append(i)
        for members in clashing.values():
            values = [value(rows[i]) for i in members]
            if len(members) > 1 and len(set(values)) > 1:
                for i, v in zip(members, values, strict=True):
                    labels[i] = extend(labels[i], v)
    return labels


def row_meta(draft: RowDraft) -> dict[str, str]:
    r = draft.first
    experiments = sorted({x.experiment for x in draft.results})
    return {"experiment": ",".join(experiments), "condition": draft.key, "protocol": r.protocol,
            "encoder": r.encoder, "encoder_label": encoder_label(r), "head": r.head,
            "dataset": r.dataset}


def metric_cell(results: Iterable[Result], task: str, metric: str, pooling: str) -> Cell | None:
    return fold_cell((r.fold, r.seed, r.metrics(pooling).get(metric), r.synthetic)
                     for r in results if r.task == task)


def per_gesture_values(result: Result, kind: str) -> Any:
    """A result's per-gesture scores of ``kind`` (``frame`` or ``f1@10``)."""
    return result.per_gesture_frame if kind == "frame" else result.per_gesture


def metric_columns(results: Sequence[Result], pooling: str, extra: bool,
                   task_order: Sequence[str] = ()) -> tuple[Column, ...]:
    metrics = list(METRIC_ORDER)
    if extra:  # a plugin's own metrics, after the paper's
        found = {m for r in results for m in r.metrics(pooling)}
        metrics += sorted(found - set(metrics))
    return tuple(Column(t, m) for t in order_tasks({r.task for r in results}, task_order)
                 for m in metrics)


def table_notes(results: Sequence[Result]) -> tuple[str, ...]:
    datasets = ", ".join(sorted({r.dataset for r in results}))
    heads = ", ".join(sorted({r.head for r in results}))
    notes = [f"Dataset: {datasets}; head: {heads}."]
    failed = sum(not r.ok for r in results)
    if failed:
        notes.append(f"Failed cells, left out: {failed} of {len(results)}.")
    return tuple(notes)


def metric_rows(rows: Sequence[RowDraft], columns: Sequence[Column], pooling: str,
                labels: Sequence[str], group: Callable[[Result], int],
                block: Callable[[Result], int]) -> list[Row]:
    out = []
    for draft, label in zip(rows, labels, strict=True):
        cells = {}
        for col in columns:
            cell = metric_cell(draft.results, col.task, col.metric, pooling)
            if cell is not None:
                cells[col.key] = cell
        out.append(Row(label=label, key=draft.key, cells=cells, group=group(draft.first),
                       block=block(draft.first), meta=row_meta(draft)))
    return out


def generic_table(results: Sequence[Result], options: LayoutOptions, *, table_id: str,
                  title: str) -> Table:
    """Rows = conditions (ordered by encoder label, then condition), columns = task ×
    metric, a plugin's own metrics after the paper's."""
    rows = drafts(results)
    rows.sort(key=lambda d: (natural_key(encoder_label(d.first)), natural_key(d.key)))
    labels = unique_labels(rows, generic_row_label, prefix_encoder=False)
    columns = metric_columns(results, options.pooling, extra=True)
    built = metric_rows(rows, columns, options.pooling, labels, group=lambda r: 0,
                        block=lambda r: 0)
    return Table(id=table_id, title=title, columns=columns, rows=tuple(built),
                 pooling=options.pooling, decimals=options.decimals, notes=table_notes(results))


def table_id_part(text: str) -> str:
    """``text`` as part of a table id (a file name in ``--out DIR``): other characters than
    letters, digits and ``._-`` become ``-``."""
    return re.sub(r"[^A-Za-z0-9._-]+", "-", text).strip("-") or "table"


def build_tables(results: Sequence[Result], pooling: str = "pooled", decimals: int = 2, *,
                 per_gesture: str | None = None, full: bool = False,
                 layouts: Sequence[tuple[str, TableLayout]] | None = None) -> list[Table]:
    """Every table of a run: each layout's tables first (layouts in name order), then one
    generic table per experiment whose results no layout claimed (by experiment name)."""
    if pooling not in POOLINGS:
        raise GestureBenchError(f"unknown pooling {pooling!r} (use pooled or per_video)")
    if per_gesture is not None and per_gesture not in PER_GESTURE:
        raise GestureBenchError(f"unknown per-gesture score {per_gesture!r} (use "
                                f"{' or '.join(PER_GESTURE)})")
    options = LayoutOptions(pooling=pooling, decimals=decimals, per_gesture=per_gesture,
                            full=full)
    layouts = registered_layouts() if layouts is None else layouts
    claimed: set[int] = set()
    tables: list[Table] = []
    for _name, layout in layouts:
        mine = [r for r in results if layout.claims(r)]
        claimed.update(id(r) for r in mine)
        if mine:
            tables.extend(layout.build(results, options))
    generic: dict[str, list[Result]] = {}
    for r in results:
        if id(r) not in claimed:
            generic.setdefault(r.experiment, []).append(r)
    for name in sorted(generic, key=natural_key):
        rows = generic[name]
        tag = {r.table for r in rows} - {None}
        title = f"Experiment {name}" + (f" (table {', '.join(sorted(tag))})" if tag else "")
        tables.append(generic_table(rows, options, table_id=f"exp-{table_id_part(name)}",
                                    title=title))
    return tables


def select_tables(tables: Sequence[Table], wanted: Sequence[str] | None) -> list[Table]:
    """Keep the tables named in ``wanted`` (``3``, ``table3`` or an experiment name)."""
    if not wanted:
        return list(tables)
    keys: dict[str, Table] = {}
    for t in tables:
        keys.update({t.id: t, t.id.removeprefix("exp-"): t})
        if t.number:
            keys[t.number] = t
    unknown = [w for w in wanted if w not in keys]
    if unknown:
        from gesturebench.plugins import did_you_mean

        raise GestureBenchError(f"no table {unknown[0]!r} in this run"
                                f"{did_you_mean(unknown[0], list(keys))} (tables: "
                                f"{', '.join(t.id for t in tables)})")
    picked = {id(keys[w]) for w in wanted}
    return [t for t in tables if id(t) in picked]
