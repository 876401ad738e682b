"""Tables as long CSV rows, one per cell × fold (per metric), for pandas.

``pd.read_csv(f).pivot_table(index="row", columns=["task", "metric"], values="value")`` gives back
the fold means; a compare table adds a ``run`` column and ``delta`` rows (no fold).
"""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence

from gesturebench.report.table import Table

COLUMNS: tuple[str, ...] = (
    "table", "run", "row", "block", "experiment", "condition", "protocol", "encoder",
    "encoder_label", "head", "dataset", "task", "metric", "gesture", "pooling", "fold", "n_seeds",
    "value", "synthetic", "flag", "baseline", "p", "ci95_low", "ci95_high",
)


def rows(table: Table) -> list[dict[str, object]]:
    """The long rows of one table (seen and missing cells have no rows)."""
    out: list[dict[str, object]] = []
    for row in table.rows:
        base = {"table": table.id, "run": row.meta.get("run", ""), "row": row.label,
                "block": row.block, **{k: row.meta.get(k, "") for k in (
                    "experiment", "condition", "protocol", "encoder", "encoder_label", "head",
                    "dataset")}}
        for col in table.columns:
            cell = row.cells.get(col.key)
            if cell is None or cell.seen:
                continue
            test = cell.test
            common = {**base, "task": col.task, "metric": col.metric,
                      "gesture": col.gesture or "", "pooling": table.pooling,
                      "synthetic": int(cell.synthetic), "flag": int(cell.flag),
                      "baseline": test.baseline if test else "",
                      "p": repr(test.p) if test else "",
                      "ci95_low": repr(test.ci_low) if test else "",
                      "ci95_high": repr(test.ci_high) if test else ""}
            if cell.delta is not None:
                out.append({**common, "fold": "", "n_seeds": "",
                            "value": f"{cell.delta:.{table.decimals}f}"})
                continue
            if not cell.folds:  # a quoted or published value: no fold
                out.extend({**common, "fold": "", "n_seeds": "", "value": repr(v)}
                           for v in cell.values)
                continue
            for fold, seeds, value in zip(cell.folds, cell.n_seeds, cell.values, strict=True):
                out.append({**common, "fold": fold, "n_seeds": seeds, "value": repr(value)})
    return out


def render(tables: Sequence[Table]) -> str:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=COLUMNS, lineterminator="\n")
    writer.writeheader()
    for table in tables:
        writer.writerows(rows(table))
    return buffer.getvalue()
