"""Two runs side by side: per condition a row for run A, one for run B and one for Δ = B − A.

Δ is taken between the *displayed* (rounded) means, so it always matches the two numbers above it.
Tables and rows are matched by their identity (table id, row key), not by position.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

from gesturebench.report.table import Cell, Column, Row, Table


def merge_order(first: Sequence[str], second: Sequence[str]) -> list[str]:
    """``first``'s order, with each item only in ``second`` placed after its predecessor there
    (so a row only run B has lands where run B's table has it)."""
    merged = list(first)
    for i, key in enumerate(second):
        if key in merged:
            continue
        before = next((k for k in reversed(second[:i]) if k in merged), None)
        merged.insert(merged.index(before) + 1 if before is not None else 0, key)
    return merged


def _delta(table: Table, a: Cell | None, b: Cell | None) -> Cell | None:
    if a is not None and b is not None and a.seen and b.seen:
        return Cell(seen=True)
    if a is None or b is None or a.mean is None or b.mean is None:
        return None
    return Cell(delta=table.displayed(b.mean) - table.displayed(a.mean),
                synthetic=a.synthetic or b.synthetic)


def compare_table(a: Table | None, b: Table | None, label_a: str, label_b: str) -> Table:
    base = a or b
    assert base is not None
    by_key = {c.key: c for c in (*(a.columns if a else ()), *(b.columns if b else ()))}
    columns: list[Column] = [by_key[k] for k in merge_order(
        [c.key for c in (a.columns if a else ())], [c.key for c in (b.columns if b else ())])]
    rows_a = {r.key: r for r in (a.rows if a else ()) if r.role != "quoted"}
    rows_b = {r.key: r for r in (b.rows if b else ()) if r.role != "quoted"}
    # quoted rows (a publication's numbers, the same in both runs) are shown once, at the end
    quoted = {r.key: r for r in (*(a.rows if a else ()), *(b.rows if b else ()))
              if r.role == "quoted"}
    keys = merge_order(list(rows_a), list(rows_b))
    rows: list[Row] = []
    for group, key in enumerate(keys):
        ra, rb = rows_a.get(key), rows_b.get(key)
        first = ra or rb
        assert first is not None
        for role, run, source in (("a", label_a, ra), ("b", label_b, rb)):
            rows.append(Row(label=f"{first.label} [{run}]", key=key,
                            cells=dict(source.cells) if source else {}, group=group,
                            block=first.block, meta={**first.meta, "run": run}, role=role))
        deltas = {}
        for col in columns:
            cell = _delta(base, ra.cells.get(col.key) if ra else None,
                          rb.cells.get(col.key) if rb else None)
            if cell is not None:
                deltas[col.key] = cell
        rows.append(Row(label=f"{first.label} Δ", key=key, cells=deltas, group=group,
                        block=first.block, meta={**first.meta, "run": "delta"}, role="delta"))
    rows.extend(quoted.values())
    note = (f"Per condition: run A ({label_a}), run B ({label_b}), and Δ = B − A of the "
            "displayed means.")
    return replace(base, title=f"{base.title}: {label_a} vs {label_b}", columns=tuple(columns),
                   rows=tuple(rows), bold_best=False,
                   notes=(*base.notes, note))


def compare(tables_a: Sequence[Table], tables_b: Sequence[Table], label_a: str = "A",
            label_b: str = "B") -> list[Table]:
    """One compare table per table id found in either run (run A's order first)."""
    by_a = {t.id: t for t in tables_a}
    by_b = {t.id: t for t in tables_b}
    ids = merge_order(list(by_a), list(by_b))
    return [compare_table(by_a.get(i), by_b.get(i), label_a, label_b) for i in ids]
