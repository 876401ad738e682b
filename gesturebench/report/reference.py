"""A run beside published numbers (``report --reference NAME``): run, published, Δ per row.

Per row of a table with published values: the run's row (mean ± std over folds), the
published row (``label [NAME]``) and a Δ row, run − published of the displayed values. A Δ
whose magnitude exceeds the run's std over folds is flagged (‡); a cell from one fold has no
std, so it is never flagged. Every published value is shown: a published row or table that
the run lacks appears with the run's side empty. Rows are matched by label, so a layout that
publishes values labels its rows the way the publication does. A published value's ``note``
(the publication contradicting itself, ...) is printed among the table's notes.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

from gesturebench.report.compare import merge_order
from gesturebench.report.layouts import ReferenceValue
from gesturebench.report.table import Cell, Column, Row, Table


def _column_for(value: ReferenceValue, columns: Sequence[Column]) -> Column:
    for col in columns:
        if value.matches(col):
            return col
    return Column(value.task, value.metric or "frame", value.gesture)


def reference_table(table: Table | None, values: Sequence[ReferenceValue], name: str,
                    table_id: str) -> Table:
    """``table`` (``None``: the run has none) with ``values`` beside its rows."""
    columns = list(table.columns) if table else []
    for v in values:
        col = _column_for(v, columns)
        if col not in columns:
            columns.append(col)
    ours = {r.label: r for r in (table.rows if table else ()) if r.computed}
    published: dict[str, dict[str, float]] = {}
    for v in values:
        published.setdefault(v.row, {})[_column_for(v, columns).key] = v.value
    labels = merge_order(list(ours), list(published))
    base = table or Table(id=table_id, title="", columns=(), rows=())
    rows: list[Row] = []
    block = 0
    for group, label in enumerate(labels):
        mine, theirs = ours.get(label), published.get(label, {})
        block = mine.block if mine is not None else block
        meta = dict(mine.meta) if mine is not None else {"condition": label}
        rows.append(Row(label=label, key=label, cells=dict(mine.cells) if mine else {},
                        group=group, block=block, meta={**meta, "run": "run"}))
        rows.append(Row(label=f"{label} [{name}]", key=label,
                        cells={k: Cell(values=(x,)) for k, x in theirs.items()}, group=group,
                        block=block, meta={**meta, "run": name}, role="reference"))
        deltas = {}
        for key, x in theirs.items():
            cell = mine.cells.get(key) if mine is not None else None
            if cell is None or cell.mean is None or cell.seen:
                continue
            delta = base.displayed(cell.mean) - base.displayed(x)
            std = cell.std
            deltas[key] = Cell(delta=delta, synthetic=cell.synthetic,
                               flag=std is not None and abs(delta) > std)
        rows.append(Row(label=f"{label} Δ", key=label, cells=deltas, group=group, block=block,
                        meta={**meta, "run": "delta"}, role="delta"))
    note = (f"Per row: this run (mean ± std over folds), {name} (the published value) and "
            f"Δ = run − {name} of the displayed values.")
    caveats = tuple(dict.fromkeys(v.note for v in values if v.note))
    if table is None:
        number = table_id.removeprefix("table")
        return Table(id=table_id, title=f"Table {number} as published ({name}); this run has "
                     "no results for it", columns=tuple(columns), rows=tuple(rows),
                     number=number if number != table_id else None, bold_best=False,
                     notes=(note, *caveats))
    return replace(table, title=f"{table.title}: this run vs {name}", columns=tuple(columns),
                   rows=tuple(rows), bold_best=False, notes=(*table.notes, note, *caveats))


def with_reference(tables: Sequence[Table], values: Sequence[ReferenceValue],
                   name: str) -> list[Table]:
    """Every table, with the published ``values`` beside it where it has some; tables that
    only the publication has follow, in its order."""
    by_table: dict[str, list[ReferenceValue]] = {}
    for v in values:
        by_table.setdefault(v.table, []).append(v)
    mine = {t.id: t for t in tables}
    ids = merge_order([t.id for t in tables], list(by_table))
    out = []
    for table_id in ids:
        refs = by_table.get(table_id)
        if not refs:
            out.append(mine[table_id])
            continue
        out.append(reference_table(mine.get(table_id), refs, name, table_id))
    return out
