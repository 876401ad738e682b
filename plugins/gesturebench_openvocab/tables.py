"""The open-vocabulary report: text matching beside the paper's supervised head.

Claims the results tagged ``table: open-vocabulary`` (and untagged ``open-vocabulary``
results). Per dataset it builds three tables: the summary metrics (led by generalised zero-shot's
S, U and H), and the score of each
unseen gesture as frame-wise F1 and as segmental F1@10 (``--per-gesture`` picks one). Rows are
encoder × gesture subset × head: ``text-match`` and ``gzsl`` (no label of an unseen gesture
reached any trained part) beside MS-TCN++ under ``zero-shot`` (the paper's head, trained on
every gesture's labels). The per-gesture columns are those of the paper's Tables 5 and 7,
and the frame-F1 table quotes the paper's rows of those tables below a double rule (read from
the installed ``paper`` table layout's published values).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Any

from gesturebench.report.layouts import (
    PER_GESTURE,
    LayoutOptions,
    ReferenceValue,
    TableLayout,
    encoder_label,
    metric_cell,
    metric_columns,
    order_tasks,
    per_gesture_values,
    table_id_part,
    table_notes,
)
from gesturebench.report.load import Result
from gesturebench.report.table import Cell, Column, Row, Table, fold_cell, natural_key

TAG = "open-vocabulary"
#: the paper's per-gesture tables (by the ids its published values carry)
PAPER_TABLES = ("table5", "table7")
TASK_ORDER = ("Knot_Tying", "Suturing", "Needle_Passing")


def paper_values() -> list[ReferenceValue]:
    """The paper's per-gesture values (Tables 5 and 7), if its table layout is installed."""
    from gesturebench.plugins import registry

    tables = registry("tables")
    if "paper" not in tables:
        return []
    try:
        values = tables.get("paper").create().reference_values()
    except Exception:  # a broken layout: its own tables say so; ours go without quotes
        return []
    return [v for v in values if v.table in PAPER_TABLES and v.gesture is not None]


def _head_options(r: Result) -> dict[str, Any]:
    head = dict((r.raw.get("config") or {}).get("head") or {})
    head.pop("name", None)
    return head


def row_key(r: Result) -> str:
    """A row: the condition (protocol, encoder, axes) and the head with its options."""
    return f"{r.condition}|{r.head}|{json.dumps(_head_options(r), sort_keys=True)}"


#: datasets whose label 0 is a class of its own ("Other"), so that the paper counts a
#: ``keep_labels: K`` subset as K gestures (its Table 7); elsewhere K - 1 gestures are kept
COUNT_CUT_OFF = ("rarp45",)


def subset_text(r: Result) -> str:
    """``5 gestures`` as the paper's rows say it (``no`` / ``all gestures`` too)."""
    value = r.axes.get("gestures")
    if "gestures" not in r.axes:
        return "all gestures"
    if value is None:
        return "no gestures"
    if value == "all":
        return "all gestures"
    n = len(value) if isinstance(value, (list, tuple)) else 0
    if r.dataset in COUNT_CUT_OFF and r.axes.get("keep_labels") is not None:
        n = int(r.axes["keep_labels"])
    return f"{n} gesture" + ("" if n == 1 else "s")


def head_text(r: Result) -> str:
    options = _head_options(r)
    if r.protocol != "open-vocabulary":
        return f"{r.head}, every label ({r.protocol})"
    if r.head == "text-match":
        return f"text-match ({options.get('decode', 'viterbi')})"
    if r.head == "gzsl":
        inner = (options.get("seen_head") or {}).get("name", "mstcn++")
        return f"GZSL ({inner} + text)"
    return f"{r.head}, seen labels"


def row_label(r: Result) -> str:
    ind = " (ind)" if r.axes.get("label_text") == "index" else ""
    return f"{encoder_label(r)}, {subset_text(r)}{ind}: {head_text(r)}"


def _subset_rank(r: Result) -> tuple:
    value = r.axes.get("gestures", "all")
    size = -1 if value is None else (10**6 if value == "all" else len(value))
    return (size, r.axes.get("label_text") == "index")


def _rows(results: Sequence[Result]) -> list[tuple[str, str, list[Result]]]:
    """``(key, label, results)`` per row, ordered by subset, encoder, then paper's head last."""
    found: dict[str, list[Result]] = {}
    for r in results:
        found.setdefault(row_key(r), []).append(r)
    order = sorted(found.values(), key=lambda rs: (
        _subset_rank(rs[0]), natural_key(encoder_label(rs[0])),
        rs[0].protocol != "open-vocabulary", natural_key(head_text(rs[0]))))
    labels: dict[str, int] = {}
    out = []
    for rs in order:
        label = row_label(rs[0])
        labels[label] = labels.get(label, 0) + 1
        if labels[label] > 1:  # two experiments with one label: tell them apart
            label = f"{label} [{rs[0].experiment}]"
        out.append((row_key(rs[0]), label, rs))
    return out


def _meta(rs: list[Result]) -> dict[str, str]:
    r = rs[0]
    return {"experiment": ",".join(sorted({x.experiment for x in rs})),
            "condition": r.condition, "protocol": r.protocol, "encoder": r.encoder,
            "encoder_label": encoder_label(r), "head": r.head, "dataset": r.dataset}


#: generalised zero-shot's standard numbers (``result.json``'s ``metrics.seen_unseen``): the
#: mean per-class recall on the seen gestures, on the unseen ones, and their harmonic mean
GZSL_METRICS = ("S", "U", "H")


def gzsl_value(r: Result, metric: str) -> float | None:
    """S, U or H of one result (``None``: the cell has no unseen gesture, or an older run)."""
    found = ((r.raw.get("metrics") or {}).get("seen_unseen") or {}).get(metric)
    return None if found is None else float(found)


def _cell(rs: Sequence[Result], col: Column, pooling: str) -> Cell | None:
    if col.metric in GZSL_METRICS:
        return fold_cell((r.fold, r.seed, gzsl_value(r, col.metric), r.synthetic)
                         for r in rs if r.task == col.task)
    return metric_cell(rs, col.task, col.metric, pooling)


def metrics_table(dataset: str, results: Sequence[Result], options: LayoutOptions) -> Table:
    """S, U and H lead (the frame recall of seen and unseen gestures, pooled over a fold's
    frames), then the paper's metrics under the report's pooling."""
    paper = metric_columns(results, options.pooling, extra=False, task_order=TASK_ORDER)
    columns = tuple(col for task in order_tasks({r.task for r in results}, TASK_ORDER)
                    for col in [Column(task, m) for m in GZSL_METRICS]
                    + [c for c in paper if c.task == task])
    rows = []
    groups: dict[str, int] = {}
    for key, label, rs in _rows(results):
        cells = {c.key: cell for c in columns
                 if (cell := _cell(rs, c, options.pooling)) is not None}
        group = groups.setdefault(subset_text(rs[0]), len(groups))
        rows.append(Row(label=label, key=key, cells=cells, group=group, meta=_meta(rs)))
    return Table(id=f"openvocab-{table_id_part(dataset)}",
                 title=f"Open-vocabulary gesture recognition on {dataset}: text matching "
                       "(no label of an unseen gesture reaches a trained part) beside the "
                       "paper's supervised head (every label)",
                 columns=columns, rows=tuple(rows), pooling=options.pooling,
                 decimals=options.decimals,
                 notes=(*table_notes(results),
                        "S, U: mean per-class frame recall on the seen and on the unseen "
                        "gestures (pooled over a fold's frames); H = 2SU / (S + U), "
                        "generalised zero-shot's standard figure. Seen: the gestures the "
                        "row's encoder was tuned on."))


def gesture_columns(results: Sequence[Result], kind: str, full: bool,
                    published: Sequence[ReferenceValue]) -> tuple[Column, ...]:
    """Per task: the paper's gesture columns (Tables 5 and 7), or every unseen gesture."""
    columns = []
    for task in order_tasks({r.task for r in results}, TASK_ORDER):
        paper = sorted({v.gesture for v in published if v.task == task and v.gesture},
                       key=natural_key)
        if paper and not full:
            gestures = paper
        else:
            gestures = sorted({g for r in results if r.task == task for g in r.unseen},
                              key=natural_key)
        columns += [Column(task, kind, g) for g in gestures]
    return tuple(columns)


def per_gesture_table(dataset: str, results: Sequence[Result], options: LayoutOptions,
                      kind: str, published: Sequence[ReferenceValue]) -> Table:
    columns = gesture_columns(results, kind, options.full, published)
    rows = []
    groups: dict[str, int] = {}
    for key, label, rs in _rows(results):
        cells: dict[str, Cell] = {}
        for col in columns:
            task_results = [r for r in rs if r.task == col.task]
            if any(col.gesture in (r.seen or ()) and r.unseen for r in task_results):
                cells[col.key] = Cell(seen=True)
                continue
            cell = fold_cell((r.fold, r.seed, per_gesture_values(r, kind).get(col.gesture),
                              r.synthetic) for r in task_results)
            if cell is not None:
                cells[col.key] = cell
        group = groups.setdefault(subset_text(rs[0]), len(groups))
        rows.append(Row(label=label, key=key, cells=cells, group=group, meta=_meta(rs)))
    notes = list(table_notes(results))
    quoted = []
    if kind == "frame":
        by_row: dict[str, dict[str, Cell]] = {}
        for v in published:
            col = Column(v.task, kind, v.gesture)
            if col in columns:
                by_row.setdefault(v.row, {})[col.key] = Cell(values=(v.value,))
        for label, cells in by_row.items():
            quoted.append(Row(label=f"paper: {label} (quoted)", key=f"quoted/{label}",
                              cells=cells, group=99, block=1, role="quoted",
                              meta={"experiment": "", "condition": "quoted"}))
        if quoted:
            notes.append("Quoted rows: the paper's Tables 5 and 7 (MS-TCN++ trained on every "
                         "gesture's labels, encoder tuned on the row's subset), frame-wise F1 "
                         "as its code computed them; not computed by this run.")
    else:
        notes.append("The paper printed frame-wise F1 (--per-gesture frame shows its rows "
                     "beside this run's).")
    what = "frame-wise F1" if kind == "frame" else "segmental F1@10"
    suffix = "frame" if kind == "frame" else "f1at10"
    return Table(id=f"openvocab-{table_id_part(dataset)}-{suffix}",
                 title=f"Open-vocabulary score per unseen gesture on {dataset} ({what}); "
                       "– where the row's encoder or head saw the gesture",
                 columns=columns, rows=tuple(rows + quoted), kind="per_gesture",
                 pooling="pooled", decimals=options.decimals, per_gesture=kind,
                 notes=tuple(notes))


class OpenVocabularyTables(TableLayout):
    """The open-vocabulary tables, per dataset."""

    title = "open-vocabulary gesture recognition: text matching beside the supervised head"

    def claims(self, result: Result) -> bool:
        return result.table == TAG or (result.table is None
                                       and result.protocol == "open-vocabulary")

    def build(self, results: Sequence[Result], options: LayoutOptions) -> list[Table]:
        mine = [r for r in results if self.claims(r)]
        published = paper_values()
        tables = []
        for dataset in sorted({r.dataset for r in mine}, key=natural_key):
            rs = [r for r in mine if r.dataset == dataset]
            tasks = {r.task for r in rs}
            values = [v for v in published if v.task in tasks]
            tables.append(metrics_table(dataset, rs, options))
            for kind in ([options.per_gesture] if options.per_gesture else PER_GESTURE):
                table = per_gesture_table(dataset, rs, options, kind, values)
                if table.columns:
                    tables.append(table)
        return tables
