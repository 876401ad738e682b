"""The paper's tables (Rao et al.): Tables 1–5 and 7 as printed, and its published numbers.

Tables are numbered as in the compiled paper: 1 JIGSAWS encoders (with the quoted MA-TCN[C]
row), 2 RARP-45 encoders, 3 JIGSAWS zero-shot + cross-task, 4 RARP-45 zero-shot (its four
subset rows), 5 per unseen gesture on JIGSAWS (Knot Tying G11–G15, Suturing G6, G8, G11),
7 per gesture on RARP-45 (G3, G4, G7). Tables 5 and 7 are built from the results tagged
``5``/``7`` or, when there are none, from those of Tables 3/4. Their default per-gesture
score is the frame-wise F1, which is what the paper's numbers are (its code's
``label_accuracy``), although its captions say F1@10. ``report --full`` shows every unseen
gesture and every row, not only the published layout.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from importlib import resources
from typing import Any, Literal

from gesturebench.report.layouts import (
    LayoutOptions,
    ReferenceValue,
    RowDraft,
    TableLayout,
    drafts,
    metric_columns,
    metric_rows,
    order_tasks,
    per_gesture_values,
    row_meta,
    table_notes,
    unique_labels,
)
from gesturebench.report.load import Result
from gesturebench.report.table import METRICS, Cell, Column, Row, Table, fold_cell, natural_key

#: Display names of the built-in encoders, as the paper writes them (a recorded label wins).
PAPER_LABELS: dict[str, str] = {
    "resnet3d": "3DResNet", "i3d-r50": "I3D", "clip-vit-b16": "CLIP-ViT",
    "clip-rn50": "CLIP-ResNet50", "bridge-prompt-rn50": "BP-ResNet50",
    "bridge-prompt-vit-b16": "BP-ViT",
}
#: Row order of Tables 1 and 2, and the family each encoder belongs to (a rule between them).
ENCODER_ORDER: tuple[str, ...] = tuple(PAPER_LABELS)
ENCODER_FAMILY: dict[str, int] = {"resnet3d": 0, "i3d-r50": 0, "clip-vit-b16": 1, "clip-rn50": 1,
                                  "bridge-prompt-rn50": 2, "bridge-prompt-vit-b16": 2}
#: The paper's task order (Knot Tying before Suturing); other tasks follow in natural order.
TASK_ORDER: tuple[str, ...] = ("Knot_Tying", "Suturing", "Needle_Passing")
#: Axes that the row labels already say (or that the table's columns say).
_NAMED_AXES = ("gestures", "keep_labels", "label_text", "source_task")

Layout = Literal["encoders", "zero_shot", "per_gesture"]


@dataclass(frozen=True)
class PaperTable:
    number: str
    title: str
    layout: Layout
    family_rules: bool = False  #: a rule between encoder families (Table 1)
    index_block: bool = False  #: "(ind)" rows below a double rule (Table 7)
    source: str | None = None  #: per-gesture tables: the table whose results feed it
    #: per-gesture tables: the published columns, per task (``"*"``: any task)
    gestures: dict[str, tuple[str, ...]] = field(default_factory=dict)
    #: RARP-45 tables name a ``keep_labels: K`` row "K gestures", as the paper and its code do
    #: (the "Other" label counts); JIGSAWS tables count the gestures (K=6 is "5 gestures")
    count_cut_off: bool = False
    #: a label for the untuned row other than "No gestures" (Table 7: "No gestures (CLIP)")
    untuned_label: str = "No gestures"


PAPER_TABLES: dict[str, PaperTable] = {t.number: t for t in (
    PaperTable("1", "Gesture recognition by video encoder, within-task (paper Table 1, JIGSAWS)",
               "encoders", family_rules=True),
    PaperTable("2", "Gesture recognition by video encoder, within-task (paper Table 2, RARP-45)",
               "encoders"),
    PaperTable("3", "Zero-shot gesture recognition with prompt-tuning on gesture subsets; "
               "cross-task below the double rule (paper Table 3, JIGSAWS)", "zero_shot"),
    PaperTable("4", "Zero-shot gesture recognition with prompt-tuning on gesture subsets "
               "(paper Table 4, RARP-45)", "zero_shot", count_cut_off=True),
    PaperTable("5", "Zero-shot score per gesture unseen in prompt-tuning (paper Table 5, "
               "JIGSAWS)", "per_gesture", source="3",
               gestures={"Knot_Tying": ("G11", "G12", "G13", "G14", "G15"),
                         "Suturing": ("G6", "G8", "G11")}),
    PaperTable("7", "Zero-shot score per gesture (paper Table 7, RARP-45)", "per_gesture",
               index_block=True, source="4", gestures={"*": ("G3", "G4", "G7")},
               count_cut_off=True, untuned_label="No gestures (CLIP)"),
)}
#: Rows quoted from the paper's sources, shown in its tables (not computed by any run).
QUOTED_ROWS: dict[str, dict[str, str]] = {
    "1": {"MA-TCN[C]": "MA-TCN[C]: quoted from the paper, which quotes van Amsterdam et al. "
                       "(2022); video and kinematics, another head; only Suturing Acc, Edit "
                       "and F1@10 given; not computed by this run."},
}
PUBLISHED_FILE = "published.csv"
#: Where the paper contradicts itself, per (table, row, column) of ``published.csv``.
PUBLISHED_NOTES: dict[tuple[str, str, str], str] = {
    ("7", "6 gestures", "RARP/G3"): (
        "Table 7 prints G3 = 88.85 in its \"6 gestures\" row, although G3 is among the "
        "gestures tuned on under either reading of that subset (the code's keep_labels 6: "
        "Other and G1-G5; or G1-G6): the run shows it as seen (–), and no run can have an "
        "unseen score for it."),
}
#: The paper's JIGSAWS figures are over the release's trials; a data-free plan is not.
JIGSAWS_TRIALS_NOTE = (
    "The paper's JIGSAWS numbers are over the release's 103 trials (39 Suturing, 36 Knot "
    "Tying, 28 Needle Passing: its dataset table); gesturebench's data-free catalogue (for "
    "--dry-run and --estimate) assumes 5 trials per user, 40 per task, so its fold sizes and "
    "frame counts are not the data's.")
JIGSAWS_TASKS = ("Suturing", "Knot_Tying", "Needle_Passing")


# ---- published values --------------------------------------------------------------------

def published_values() -> list[ReferenceValue]:
    """The paper's numbers (``published.csv``: table, row, column, value), as reference
    values; ``column`` is ``task/metric`` or, in per-gesture tables, ``task/gesture``."""
    text = resources.files(__package__).joinpath(PUBLISHED_FILE).read_text(encoding="utf-8")
    out = []
    for rec in csv.DictReader(io.StringIO(text)):
        task, _, part = rec["column"].partition("/")
        is_metric = part in METRICS
        note = PUBLISHED_NOTES.get((rec["table"], rec["row"], rec["column"]), "")
        if not note and task in JIGSAWS_TASKS:
            note = JIGSAWS_TRIALS_NOTE
        out.append(ReferenceValue(f"table{rec['table']}", rec["row"], task,
                                  part if is_metric else None, None if is_metric else part,
                                  float(rec["value"]), note))
    return out


def published_rows(number: str) -> list[str]:
    """The row labels of a paper table, in the paper's order."""
    return list(dict.fromkeys(v.row for v in published_values() if v.table == f"table{number}"))


# ---- labels ------------------------------------------------------------------------------

def label_of(result: Result) -> str:
    return result.encoder_label or PAPER_LABELS.get(result.encoder, result.encoder)


def gestures_text(result: Result, spec: PaperTable | None = None) -> str | None:
    """``No gestures`` / ``All gestures`` / ``n gestures`` from the ``gestures`` axis."""
    if "gestures" not in result.axes:
        return "All gestures" if result.all_seen else None
    value = result.axes["gestures"]
    if value is None:
        return spec.untuned_label if spec else "No gestures"
    if value == "all":
        return "All gestures"
    cut = result.axes.get("keep_labels")
    if spec is not None and spec.count_cut_off and cut is not None:
        n = int(cut)
    elif isinstance(value, (list, tuple)):
        n = len(value)
    else:
        return f"gestures={value}"
    return f"{n} gesture" + ("" if n == 1 else "s")


def _axis_value(value: Any) -> str:
    if isinstance(value, (list, tuple)):
        return "-".join(str(v) for v in value) if len(value) <= 3 else \
            f"{value[0]}..{value[-1]} ({len(value)})"
    return str(value)


def axes_suffix(result: Result, varying: set[str] | None = None) -> str:
    """`` (ind)`` for index label texts, then each other axis as ``, key=value`` (only the
    axes in ``varying``, when given: an axis every row shares is said once, in the caption)."""
    text = " (ind)" if result.axes.get("label_text") == "index" else ""
    for key in sorted(result.axes):
        if key in _NAMED_AXES or (varying is not None and key not in varying):
            continue
        text += f", {key}={_axis_value(result.axes[key])}"
    return text


def encoder_row_label(result: Result, varying: set[str] | None = None) -> str:
    """Tables 1 and 2: the encoder, then what the axes change."""
    label = label_of(result)
    gestures = gestures_text(result) if "gestures" in result.axes else None
    if result.protocol == "cross-task":
        label += ", cross-task"
    if gestures:
        label += f", {gestures[0].lower()}{gestures[1:]}"
    return label + axes_suffix(result, varying)


def condition_row_label(result: Result, spec: PaperTable | None = None,
                        varying: set[str] | None = None) -> str:
    """Tables 3, 4, 5, 7: the tuning condition (``5 gestures (ind)``, ``Cross-task``)."""
    if result.protocol == "cross-task":
        label = "Cross-task"
        gestures = gestures_text(result, spec)
        if gestures and gestures != "All gestures" and "gestures" in result.axes:
            label += f", {gestures[0].lower()}{gestures[1:]}"
    else:
        label = gestures_text(result, spec) or label_of(result)
    return label + axes_suffix(result, varying)


def varying_axes(results: Sequence[Result]) -> set[str]:
    """Axes with two different values among ``results`` (absent counts as no value)."""
    values: dict[str, set[str]] = {}
    for r in results:
        for key, value in r.axes.items():
            values.setdefault(key, set()).add(repr(value))
    return {k for k, v in values.items() if len(v) > 1}


def shared_axes_note(results: Sequence[Result], varying: set[str]) -> tuple[str, ...]:
    shared: dict[str, str] = {}
    for r in results:
        for key, value in r.axes.items():
            if key not in _NAMED_AXES and key not in varying:
                shared[key] = _axis_value(value)
    if not shared:
        return ()
    text = ", ".join(f"{k}={v}" for k, v in sorted(shared.items()))
    return (f"Where set, these rows share: {text}.",)


# ---- ordering ----------------------------------------------------------------------------

def _encoder_rank(encoder: str) -> int:
    return ENCODER_ORDER.index(encoder) if encoder in ENCODER_ORDER else len(ENCODER_ORDER)


def _gestures_rank(result: Result) -> float:
    value = result.axes.get("gestures", "all" if result.all_seen else None)
    if "gestures" not in result.axes and not result.all_seen:
        return math.inf if result.protocol == "within-task" else 0
    if value is None:
        return -1
    if value == "all":
        return math.inf
    return len(value) if isinstance(value, (list, tuple)) else 0


def _index_rank(result: Result) -> int:
    return 1 if result.axes.get("label_text") == "index" else 0


def _condition_sort(d: RowDraft) -> tuple:
    r = d.first
    return (_gestures_rank(r), _index_rank(r), _encoder_rank(r.encoder), label_of(r),
            natural_key(d.key))


# ---- the layouts -------------------------------------------------------------------------

def _keep_published(spec: PaperTable, rows: list[RowDraft], labels: list[str],
                    options: LayoutOptions) -> tuple[list[RowDraft], list[str], tuple[str, ...]]:
    """The published layout's rows only (unless ``--full``), and a note on the others."""
    if options.full:
        return rows, labels, ()
    published = set(published_rows(spec.number))
    if not published:
        return rows, labels, ()
    keep = [i for i, lab in enumerate(labels) if lab in published]
    dropped = len(rows) - len(keep)
    note = (f"{dropped} condition(s) that the paper's table does not have are left out "
            "(report --full shows them).",) if dropped else ()
    return [rows[i] for i in keep], [labels[i] for i in keep], note


def encoders_table(spec: PaperTable, results: Sequence[Result],
                   options: LayoutOptions) -> Table:
    """Rows = encoders, columns = task × metric (Tables 1 and 2)."""
    rows = drafts(results)
    rows.sort(key=lambda d: (_encoder_rank(d.first.encoder), label_of(d.first),
                             _gestures_rank(d.first), _index_rank(d.first), d.key))
    varying = varying_axes(results)
    labels = unique_labels(rows, lambda r: encoder_row_label(r, varying), prefix_encoder=False)
    columns = metric_columns(results, options.pooling, extra=False, task_order=TASK_ORDER)
    built = metric_rows(
        rows, columns, options.pooling, labels,
        group=lambda r: ENCODER_FAMILY.get(r.encoder, 3) if spec.family_rules else 0,
        block=lambda r: 0)
    notes = table_notes(results) + shared_axes_note(results, varying)
    quoted, quote_notes = _quoted_rows(spec, columns)
    return Table(id=f"table{spec.number}", title=spec.title, columns=columns,
                 rows=tuple(built + quoted), number=spec.number, pooling=options.pooling,
                 decimals=options.decimals, notes=notes + quote_notes)


def _quoted_rows(spec: PaperTable, columns: Sequence[Column]
                 ) -> tuple[list[Row], tuple[str, ...]]:
    """The literature rows the paper quotes in this table, below a double rule."""
    quoted = QUOTED_ROWS.get(spec.number, {})
    rows, notes = [], []
    for label, note in quoted.items():
        values = [v for v in published_values()
                  if v.table == f"table{spec.number}" and v.row == label]
        cells = {c.key: Cell(values=(v.value,)) for c in columns for v in values if v.matches(c)}
        if cells:
            rows.append(Row(label=f"{label} (quoted)", key=f"quoted/{label}", cells=cells,
                            group=99, block=99, meta={"experiment": "", "condition": "quoted"},
                            role="quoted"))
            notes.append(note)
    return rows, tuple(notes)


def zero_shot_table(spec: PaperTable, results: Sequence[Result],
                    options: LayoutOptions) -> Table:
    """Rows = tuning conditions (No / n / All gestures, "(ind)"); cross-task below a double
    rule (Tables 3 and 4)."""
    rows = drafts(results)
    rows.sort(key=lambda d: (d.first.protocol == "cross-task", *_condition_sort(d)))
    varying = varying_axes(results)
    labels = unique_labels(rows, lambda r: condition_row_label(r, spec, varying),
                           prefix_encoder=True)
    rows, labels, dropped = _keep_published(spec, rows, labels, options)
    columns = metric_columns(results, options.pooling, extra=False, task_order=TASK_ORDER)
    built = metric_rows(rows, columns, options.pooling, labels, group=lambda r: 0,
                        block=lambda r: int(r.protocol == "cross-task"))
    return Table(id=f"table{spec.number}", title=spec.title, columns=columns, rows=tuple(built),
                 number=spec.number, pooling=options.pooling, decimals=options.decimals,
                 notes=table_notes(results) + shared_axes_note(results, varying) + dropped)


def _is_reference(r: Result) -> bool:
    """A row tuned on every gesture: shown for reference, nothing is unseen."""
    return r.axes.get("gestures") == "all" or (r.all_seen and "gestures" not in r.axes)


def _is_subset_tuned(r: Result) -> bool:
    """Prompt-tuned on a strict subset: the rows whose unseen gestures make the columns."""
    return (not _is_reference(r) and bool(r.unseen) and bool(r.seen)
            and r.axes.get("gestures", "") is not None)


def gesture_columns(spec: PaperTable, results: Sequence[Result], kind: str,
                    full: bool) -> tuple[Column, ...]:
    """Per task: the paper's gesture columns, or (``full``, or a task the paper has no
    columns for) every gesture unseen by at least one subset-tuned row."""
    pool = [r for r in results if _is_subset_tuned(r)] or list(results)
    columns = []
    for task in order_tasks({r.task for r in results}, TASK_ORDER):
        published = spec.gestures.get(task, spec.gestures.get("*"))
        if published is not None and not full:
            gestures = list(published)
        else:
            found = {g for r in pool if r.task == task for g in r.unseen}
            if not found:  # nothing stated: every gesture with a score
                found = {g for r in results if r.task == task
                         for g in per_gesture_values(r, kind)}
            gestures = sorted(found, key=natural_key)
        columns += [Column(task, kind, g) for g in gestures]
    return tuple(columns)


def per_gesture_table(spec: PaperTable, results: Sequence[Result],
                      options: LayoutOptions) -> Table:
    """Rows = tuning conditions, columns = (unseen) gestures by task; "–" where a row saw
    one. The score is the frame-wise F1 unless ``--per-gesture f1@10``."""
    kind = options.per_gesture or "frame"
    rows = drafts(results)
    rows.sort(key=lambda d: (d.first.protocol == "cross-task",
                             spec.index_block and _index_rank(d.first), *_condition_sort(d)))
    varying = varying_axes(results)
    labels = unique_labels(rows, lambda r: condition_row_label(r, spec, varying),
                           prefix_encoder=True)
    rows, labels, dropped = _keep_published(spec, rows, labels, options)
    columns = gesture_columns(spec, results, kind, options.full)

    def block(r: Result) -> int:
        if r.protocol == "cross-task":
            return 2
        return _index_rank(r) if spec.index_block else 0

    built: list[Row] = []
    for draft, label in zip(rows, labels, strict=True):
        cells: dict[str, Cell] = {}
        for col in columns:
            task_results = [r for r in draft.results if r.task == col.task]
            if any(col.gesture in (r.seen or ()) and not _is_reference(r) for r in task_results):
                cells[col.key] = Cell(seen=True)
                continue
            cell = fold_cell((r.fold, r.seed, per_gesture_values(r, kind).get(col.gesture),
                              r.synthetic) for r in task_results)
            if cell is not None:
                cells[col.key] = cell
        built.append(Row(label=label, key=draft.key, cells=cells, block=block(draft.first),
                         meta=row_meta(draft)))
    if options.full:  # a gesture no test video holds has no score anywhere: no column
        columns = tuple(c for c in columns
                        if any(c.key in r.cells and not r.cells[c.key].seen for r in built))
    score = ("Scores: frame-wise F1 per gesture, as the paper's numbers were computed (its "
             "caption says F1@10; --per-gesture f1@10 shows the segmental F1@10)."
             if kind == "frame" else "Scores: segmental F1@10 per gesture (the paper printed "
             "frame-wise F1; --per-gesture frame shows it).")
    return Table(id=f"table{spec.number}", title=spec.title, columns=columns, rows=tuple(built),
                 number=spec.number, kind="per_gesture", pooling="pooled",
                 decimals=options.decimals, per_gesture=kind,
                 notes=(score, *table_notes(results), *shared_axes_note(results, varying),
                        *dropped))


class PaperTables(TableLayout):
    """Every paper table, for the results whose ``table:`` is one of its numbers."""

    title = "the tables of Rao et al., Zero-shot Prompt-based Video Encoder for Surgical " \
            "Gesture Recognition"

    def claims(self, result: Result) -> bool:
        return result.table in PAPER_TABLES

    def build(self, results: Sequence[Result], options: LayoutOptions) -> list[Table]:
        by_table: dict[str, list[Result]] = {}
        for r in results:
            if r.table in PAPER_TABLES:
                by_table.setdefault(r.table, []).append(r)
        builders: dict[str, Callable[[PaperTable, Sequence[Result], LayoutOptions], Table]] = {
            "encoders": encoders_table, "zero_shot": zero_shot_table,
            "per_gesture": per_gesture_table}
        tables: list[Table] = []
        for number, spec in PAPER_TABLES.items():
            rows = by_table.get(number, [])
            if spec.layout == "per_gesture" and not rows:
                rows = [r for r in by_table.get(spec.source or "", [])
                        if r.protocol != "cross-task"]
            if not rows:
                continue
            table = builders[spec.layout](spec, rows, options)
            if table.columns and table.rows:
                tables.append(table)
        return tables

    def reference_values(self) -> Sequence[ReferenceValue]:
        return published_values()
