"""Results → tables: the paper's layouts (by ``cell.table``) and a generic one per experiment.

Paper tables are numbered as in the compiled paper: 1 JIGSAWS encoders, 2 RARP-45 encoders, 3 JIGSAWS
zero-shot + cross-task, 4 RARP-45 zero-shot, 5 per-unseen-gesture F1@10 on JIGSAWS, 7 per-gesture
F1@10 on RARP-45 (6 and 8 are static tables, not results). Tables 5 and 7 are built from the results
tagged ``5``/``7`` or, when there are none, from the per-gesture metrics of Tables 3/4. Results with
no table or another number get one generic table per experiment: rows = conditions, columns = task ×
metric.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any, Literal

from gesturebench.errors import GestureBenchError
from gesturebench.report.load import Result
from gesturebench.report.table import METRIC_ORDER, Cell, Column, Row, Table, fold_cell, natural_key

#: Display names of the built-in encoders, as the paper writes them (a suite ``label:`` wins).
DEFAULT_LABELS: dict[str, str] = {
    "resnet3d": "3DResNet", "i3d-r50": "I3D", "clip-vit-b16": "CLIP-ViT",
    "clip-rn50": "CLIP-ResNet50", "bridge-prompt-rn50": "BP-ResNet50",
    "bridge-prompt-vit-b16": "BP-ViT",
}
#: Row order of Tables 1 and 2, and the family each encoder belongs to (a rule between families).
ENCODER_ORDER: tuple[str, ...] = tuple(DEFAULT_LABELS)
ENCODER_FAMILY: dict[str, int] = {"resnet3d": 0, "i3d-r50": 0, "clip-vit-b16": 1, "clip-rn50": 1,
                                  "bridge-prompt-rn50": 2, "bridge-prompt-vit-b16": 2}
#: The paper's task order (Knot Tying before Suturing); other tasks follow in natural order.
TASK_ORDER: tuple[str, ...] = ("Knot_Tying", "Suturing", "Needle_Passing")

Layout = Literal["encoders", "zero_shot", "per_gesture"]


@dataclass(frozen=True)
class PaperTable:
    number: str
    title: str
    layout: Layout
    family_rules: bool = False  #: a rule between encoder families (Table 1)
    index_block: bool = False  #: "(ind)" rows below a double rule (Table 7)
    source: str | None = None  #: per-gesture tables: the table whose results feed it


PAPER_TABLES: dict[str, PaperTable] = {t.number: t for t in (
    PaperTable("1", "Gesture recognition by video encoder, within-task (paper Table 1, JIGSAWS)",
               "encoders", family_rules=True),
    PaperTable("2", "Gesture recognition by video encoder, within-task (paper Table 2, RARP-45)",
               "encoders"),
    PaperTable("3", "Zero-shot gesture recognition with prompt-tuning on gesture subsets; "
               "cross-task below the double rule (paper Table 3, JIGSAWS)", "zero_shot"),
    PaperTable("4", "Zero-shot gesture recognition with prompt-tuning on gesture subsets "
               "(paper Table 4, RARP-45)", "zero_shot"),
    PaperTable("5", "Zero-shot F1@10 per gesture unseen in prompt-tuning (paper Table 5, JIGSAWS)",
               "per_gesture", source="3"),
    PaperTable("7", "Zero-shot F1@10 per gesture unseen in prompt-tuning (paper Table 7, RARP-45)",
               "per_gesture", index_block=True, source="4"),
)}


# ---- labels ------------------------------------------------------------------------------

def encoder_label(result: Result) -> str:
    return result.encoder_label or DEFAULT_LABELS.get(result.encoder, result.encoder)


def task_label(task: str) -> str:
    return task.replace("_", " ")


def gestures_text(result: Result) -> str | None:
    """``No gestures`` / ``All gestures`` / ``n gestures`` from the ``gestures`` axis."""
    if "gestures" not in result.axes:
        return "All gestures" if result.all_seen else None
    value = result.axes["gestures"]
    if value is None:
        return "No gestures"
    if value == "all" or result.all_seen:
        return "All gestures"
    if isinstance(value, (list, tuple)):
        return f"{len(value)} gesture" + ("" if len(value) == 1 else "s")
    return f"gestures={value}"


def _axes_suffix(result: Result) -> str:
    """`` (ind)`` for index label texts, then any other axis as ``, key=value``."""
    text = " (ind)" if result.axes.get("label_text") == "index" else ""
    for key in sorted(result.axes):
        if key in ("gestures", "label_text", "source_task"):
            continue
        text += f", {key}={_axis_value(result.axes[key])}"
    return text


def _axis_value(value: Any) -> str:
    if isinstance(value, (list, tuple)):
        return "-".join(str(v) for v in value) if len(value) <= 3 else \
            f"{value[0]}..{value[-1]} ({len(value)})"
    return str(value)


def encoder_row_label(result: Result) -> str:
    """Tables 1 and 2, generic tables: the encoder, then what the axes change."""
    label = encoder_label(result)
    gestures = gestures_text(result) if "gestures" in result.axes else None
    if result.protocol == "cross-task":
        label += ", cross-task"
    if gestures:
        label += f", {gestures[0].lower()}{gestures[1:]}"
    return label + _axes_suffix(result)


def condition_row_label(result: Result) -> str:
    """Tables 3, 4, 5, 7: the tuning condition (``5 gestures (ind)``, ``Cross-task``)."""
    if result.protocol == "cross-task":
        label = "Cross-task"
        gestures = gestures_text(result)
        if gestures and gestures != "All gestures" and "gestures" in result.axes:
            label += f", {gestures[0].lower()}{gestures[1:]}"
    else:
        label = gestures_text(result) or encoder_label(result)
    return label + _axes_suffix(result)


# ---- ordering ----------------------------------------------------------------------------

def _encoder_rank(encoder: str) -> int:
    return ENCODER_ORDER.index(encoder) if encoder in ENCODER_ORDER else len(ENCODER_ORDER)


def _gestures_rank(result: Result) -> float:
    value = result.axes.get("gestures", "all" if result.all_seen else None)
    if "gestures" not in result.axes and not result.all_seen:
        return math.inf if result.protocol == "within-task" else 0
    if value is None:
        return -1
    if value == "all" or result.all_seen:
        return math.inf
    return len(value) if isinstance(value, (list, tuple)) else 0


def _index_rank(result: Result) -> int:
    return 1 if result.axes.get("label_text") == "index" else 0


def order_tasks(tasks: Iterable[str]) -> list[str]:
    known = [t for t in TASK_ORDER if t in set(tasks)]
    rest = sorted(set(tasks) - set(TASK_ORDER), key=natural_key)
    return known + rest


# ---- grouping ----------------------------------------------------------------------------

def row_key(result: Result) -> str:
    """The row a result belongs to: its condition without the cross-task source task (the
    source is the other task, so the paper shows one "Cross-task" row across both tasks)."""
    parts = [p for p in result.condition.split("/") if not p.startswith("source_task=")]
    return "/".join(parts)


def _split_by_source(results: Sequence[Result]) -> Callable[[Result], str]:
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
class _RowDraft:
    key: str
    results: list[Result]

    @property
    def first(self) -> Result:
        return self.results[0]


def _drafts(results: Sequence[Result]) -> list[_RowDraft]:
    key = _split_by_source(results)
    unique = check_unique(results, key)
    drafts: dict[str, _RowDraft] = {}
    for r in unique:
        drafts.setdefault(key(r), _RowDraft(key(r), [])).results.append(r)
    return list(drafts.values())


def _unique_labels(drafts: Sequence[_RowDraft], label: Callable[[Result], str],
                   prefix_encoder: bool) -> list[str]:
    """Row labels; where rows share one, add what tells them apart and differs among them: the
    encoder (condition tables), the head, the dataset; at last the condition itself."""
    labels = [label(d.first) for d in drafts]
    attempts: list[tuple[Callable[[_RowDraft], str], Callable[[str, str], str]]] = [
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
            values = [value(drafts[i]) for i in members]
            if len(members) > 1 and len(set(values)) > 1:
                for i, v in zip(members, values, strict=True):
                    labels[i] = extend(labels[i], v)
    return labels


def _meta(draft: _RowDraft) -> dict[str, str]:
    r = draft.first
    experiments = sorted({x.experiment for x in draft.results})
    return {"experiment": ",".join(experiments), "condition": draft.key, "protocol": r.protocol,
            "encoder": r.encoder, "encoder_label": encoder_label(r), "head": r.head,
            "dataset": r.dataset}


def _metric_cell(results: Iterable[Result], task: str, metric: str, pooling: str) -> Cell | None:
    return fold_cell((r.fold, r.seed, r.metrics(pooling).get(metric), r.synthetic)
                     for r in results if r.task == task)


def _metric_columns(results: Sequence[Result], pooling: str, extra: bool) -> tuple[Column, ...]:
    metrics = list(METRIC_ORDER)
    if extra:  # a plugin's own metrics, after the paper's
        found = {m for r in results for m in r.metrics(pooling)}
        metrics += sorted(found - set(metrics))
    return tuple(Column(t, m) for t in order_tasks({r.task for r in results}) for m in metrics)


def _notes(results: Sequence[Result]) -> tuple[str, ...]:
    datasets = ", ".join(sorted({r.dataset for r in results}))
    heads = ", ".join(sorted({r.head for r in results}))
    notes = [f"Dataset: {datasets}; head: {heads}."]
    failed = sum(not r.ok for r in results)
    if failed:
        notes.append(f"Failed cells, left out: {failed} of {len(results)}.")
    return tuple(notes)


# ---- layouts -----------------------------------------------------------------------------

def _metric_rows(drafts: Sequence[_RowDraft], columns: Sequence[Column], pooling: str,
                 labels: Sequence[str], group: Callable[[Result], int],
                 block: Callable[[Result], int]) -> list[Row]:
    rows = []
    for draft, label in zip(drafts, labels, strict=True):
        cells = {}
        for col in columns:
            cell = _metric_cell(draft.results, col.task, col.metric, pooling)
            if cell is not None:
                cells[col.key] = cell
        rows.append(Row(label=label, key=draft.key, cells=cells, group=group(draft.first),
                        block=block(draft.first), meta=_meta(draft)))
    return rows


def encoders_table(spec: PaperTable | None, results: Sequence[Result], pooling: str,
                   decimals: int, *, table_id: str, title: str, extra_metrics: bool) -> Table:
    """Rows = encoders (or conditions), columns = task × metric."""
    drafts = _drafts(results)
    drafts.sort(key=lambda d: (_encoder_rank(d.first.encoder), encoder_label(d.first),
                               _gestures_rank(d.first), _index_rank(d.first), d.key))
    labels = _unique_labels(drafts, encoder_row_label, prefix_encoder=False)
    family_rules = spec.family_rules if spec else False
    columns = _metric_columns(results, pooling, extra_metrics)
    rows = _metric_rows(
        drafts, columns, pooling, labels,
        group=lambda r: ENCODER_FAMILY.get(r.encoder, 3) if family_rules else 0,
        block=lambda r: 0)
    return Table(id=table_id, title=title, columns=columns, rows=tuple(rows),
                 number=spec.number if spec else None, pooling=pooling, decimals=decimals,
                 notes=_notes(results))


def _condition_sort(d: _RowDraft) -> tuple:
    r = d.first
    return (_gestures_rank(r), _index_rank(r), _encoder_rank(r.encoder), encoder_label(r), d.key)


def zero_shot_table(spec: PaperTable, results: Sequence[Result], pooling: str,
                    decimals: int) -> Table:
    """Rows = tuning conditions (No / n / All gestures, "(ind)"); cross-task below a double rule."""
    drafts = _drafts(results)
    drafts.sort(key=lambda d: (d.first.protocol == "cross-task", *_condition_sort(d)))
    labels = _unique_labels(drafts, condition_row_label, prefix_encoder=True)
    columns = _metric_columns(results, pooling, extra=False)
    rows = _metric_rows(drafts, columns, pooling, labels, group=lambda r: 0,
                        block=lambda r: int(r.protocol == "cross-task"))
    return Table(id=f"table{spec.number}", title=spec.title, columns=columns, rows=tuple(rows),
                 number=spec.number, pooling=pooling, decimals=decimals,
                 notes=_notes(results))


def _is_reference(r: Result) -> bool:
    """A row tuned on every gesture: shown for reference, nothing is unseen."""
    return r.all_seen or r.axes.get("gestures") == "all"


def _is_subset_tuned(r: Result) -> bool:
    """Prompt-tuned on a strict subset: the rows whose unseen gestures make the columns."""
    return (not _is_reference(r) and bool(r.unseen) and bool(r.seen)
            and r.axes.get("gestures", "") is not None)


def unseen_columns(results: Sequence[Result]) -> tuple[Column, ...]:
    """Per task, the gestures unseen by at least one subset-tuned row (the paper's columns)."""
    pool = [r for r in results if _is_subset_tuned(r)] or list(results)
    columns = []
    for task in order_tasks({r.task for r in results}):
        gestures = {g for r in pool if r.task == task for g in r.unseen}
        if not gestures:  # nothing stated: every gesture with a score
            gestures = {g for r in results if r.task == task for g in r.per_gesture}
        columns += [Column(task, "f1@10", g) for g in sorted(gestures, key=natural_key)]
    return tuple(columns)


def per_gesture_table(spec: PaperTable, results: Sequence[Result], decimals: int) -> Table:
    """Rows = tuning conditions, columns = unseen gestures by task; "–" where a row saw one."""
    drafts = _drafts(results)
    drafts.sort(key=lambda d: (d.first.protocol == "cross-task",
                               spec.index_block and _index_rank(d.first), *_condition_sort(d)))
    labels = _unique_labels(drafts, condition_row_label, prefix_encoder=True)
    columns = unseen_columns(results)

    def block(r: Result) -> int:
        if r.protocol == "cross-task":
            return 2
        return _index_rank(r) if spec.index_block else 0

    rows: list[Row] = []
    for draft, label in zip(drafts, labels, strict=True):
        cells: dict[str, Cell] = {}
        for col in columns:
            task_results = [r for r in draft.results if r.task == col.task]
            if any(col.gesture in (r.seen or ()) and not _is_reference(r) for r in task_results):
                cells[col.key] = Cell(seen=True)
                continue
            cell = fold_cell((r.fold, r.seed, r.per_gesture.get(col.gesture), r.synthetic)
                             for r in task_results)
            if cell is not None:
                cells[col.key] = cell
        rows.append(Row(label=label, key=draft.key, cells=cells, block=block(draft.first),
                        meta=_meta(draft)))
    # a gesture no test video holds has no score anywhere: no column
    columns = tuple(c for c in columns
                    if any(c.key in r.cells and not r.cells[c.key].seen for r in rows))
    return Table(id=f"table{spec.number}", title=spec.title, columns=columns, rows=tuple(rows),
                 number=spec.number, kind="per_gesture", pooling="pooled", decimals=decimals,
                 notes=_notes(results))


def slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "-", text).strip("-") or "table"


def build_tables(results: Sequence[Result], pooling: str = "pooled",
                 decimals: int = 2) -> list[Table]:
    """Every table of a run: the paper layouts first (in paper order), then one generic table
    per other experiment (by name)."""
    if pooling not in ("pooled", "per_video"):
        raise GestureBenchError(f"unknown pooling {pooling!r} (use pooled or per_video)")
    by_table: dict[str | None, list[Result]] = {}
    for r in results:
        by_table.setdefault(r.table if r.table in PAPER_TABLES else None, []).append(r)
    tables: list[Table] = []
    for number, spec in PAPER_TABLES.items():
        rows = by_table.get(number, [])
        if spec.layout == "encoders" and rows:
            tables.append(encoders_table(spec, rows, pooling, decimals, table_id=f"table{number}",
                                         title=spec.title, extra_metrics=False))
        elif spec.layout == "zero_shot" and rows:
            tables.append(zero_shot_table(spec, rows, pooling, decimals))
        elif spec.layout == "per_gesture":
            if not rows:
                rows = [r for r in by_table.get(spec.source, []) if r.protocol != "cross-task"]
            table = per_gesture_table(spec, rows, decimals) if rows else None
            if table is not None and table.columns:
                tables.append(table)
    generic: dict[str, list[Result]] = {}
    for r in by_table.get(None, []):
        generic.setdefault(r.experiment, []).append(r)
    for name in sorted(generic, key=natural_key):
        rows = generic[name]
        tag = {r.table for r in rows} - {None}
        title = f"Experiment {name}" + (f" (table {', '.join(sorted(tag))})" if tag else "")
        tables.append(encoders_table(None, rows, pooling, decimals, table_id=f"exp-{slug(name)}",
                                     title=title, extra_metrics=True))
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
        raise GestureBenchError(f"no table {unknown[0]!r} in this run (tables: "
                                f"{', '.join(t.id for t in tables)})")
    picked = {id(keys[w]) for w in wanted}
    return [t for t in tables if id(t) in picked]
