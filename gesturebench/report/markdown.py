"""Tables as GitHub-flavoured Markdown: a heading, a pipe table, the caption in italics."""

from __future__ import annotations

import re
from collections.abc import Sequence

from gesturebench.report.table import Shown, Table

_MD_SPECIAL = re.compile(r"([\\|*_`<>\[\]$])")


def escape(text: str) -> str:
    """Backslash-escape what Markdown would read as markup (``\\ | * _ ` < > [ ]``, and ``$``,
    which GitHub reads as the start of maths)."""
    return _MD_SPECIAL.sub(r"\\\1", str(text))


def _cell(shown: Shown) -> str:
    if shown.status == "missing":
        return "--"
    if shown.status == "seen":
        return "–"
    mark = ("†" if shown.synthetic else "") + ("\\*" if shown.significant else "")
    if shown.status == "delta":
        return shown.mean + mark + ("‡" if shown.flag else "")
    mean = f"**{shown.mean}**" if shown.bold else shown.mean
    return f"{mean} ± {shown.std}{mark}" if shown.std else f"{mean}{mark}"


def _header(table: Table, col_index: int) -> str:
    col = table.columns[col_index]
    label = escape(col.label)
    return label if table.single_task else f"{escape(col.task.replace('_', ' '))} {label}"


def render_table(table: Table) -> str:
    heading = f"Table {table.number}: {table.title}" if table.number else table.title
    lines = [f"### {escape(heading)}", ""]
    lines.append("| | " + " | ".join(_header(table, i) for i in range(len(table.columns))) + " |")
    lines.append("|:--|" + "--:|" * len(table.columns))
    previous = None
    for row, cells in zip(table.rows, table.shown(), strict=True):
        if previous is not None and row.block != previous.block:  # the double rule
            lines.append("| | " + " | ".join("" for _ in table.columns) + " |")
        lines.append("| " + " | ".join([escape(row.label), *(_cell(s) for s in cells)]) + " |")
        previous = row
    lines += ["", f"*{escape(table.caption(missing='--', seen='–'))}*", ""]
    return "\n".join(lines)


def render(tables: Sequence[Table]) -> str:
    return "\n".join(render_table(t) for t in tables)
