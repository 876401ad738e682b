"""Tables as rich tables, for the terminal (the default when nothing is written to a file)."""

from __future__ import annotations

from collections.abc import Sequence

from rich.console import Console, Group
from rich.measure import Measurement
from rich.table import Table as RichTable
from rich.text import Text

from gesturebench.report.table import Shown, Table


def _cell(shown: Shown) -> Text:
    if shown.status == "missing":
        return Text("--", style="dim")
    if shown.status == "seen":
        return Text("–", style="dim")
    mark = ("†" if shown.synthetic else "") + ("*" if shown.significant else "")
    if shown.status == "delta":
        style = "green" if shown.mean.startswith("+") else "red" if shown.mean.startswith("-") \
            else ""
        return Text(shown.mean + mark + ("‡" if shown.flag else ""), style=style)
    text = Text(shown.mean, style="bold" if shown.bold else "")
    if shown.std:
        text.append(f" ± {shown.std}")
    text.append(mark, style="yellow")
    return text


def rich_table(table: Table) -> RichTable:
    heading = f"Table {table.number}: {table.title}" if table.number else table.title
    out = RichTable(title=heading, caption=table.caption(),
                    caption_justify="left", title_justify="left")
    out.add_column("", no_wrap=True,
                   min_width=min(max((len(r.label) for r in table.rows), default=0), 28))
    previous_task = None
    for col in table.columns:
        if table.single_task:
            header = col.label
        else:  # the task over the first column of its group only, like a spanning header
            task = col.task.replace("_", " ") if col.task != previous_task else ""
            header = f"{task}\n{col.label}"
            previous_task = col.task
        out.add_column(header, justify="right", no_wrap=True)
    previous = None
    for row, cells in zip(table.rows, table.shown(), strict=True):
        if previous is not None and (row.block != previous.block or row.group != previous.group):
            out.add_section()
        out.add_row(Text(row.label), *(_cell(s) for s in cells))
        previous = row
    return out


def render(tables: Sequence[Table], width: int = 240) -> str:
    """Plain text of all tables (for ``--out FILE --format terminal``)."""
    console = Console(width=width, record=True, file=_Null(), color_system=None)
    console.print(Group(*(rich_table(t) for t in tables)))
    return console.export_text()


def show(tables: Sequence[Table], console: Console | None = None) -> None:
    """Print the tables; piped output gets each table's natural width instead of 80 columns."""
    console = console or Console()
    for table in tables:
        rendered = rich_table(table)
        target = console
        if not console.is_terminal:
            width = Measurement.get(console, console.options.update_width(10_000),
                                    rendered).maximum
            target = Console(file=console.file, width=max(width, 60), color_system=None,
                             highlight=False)
        target.print(rendered)
        target.print()


class _Null:
    def write(self, _text: str) -> int:
        return 0

    def flush(self) -> None:
        pass
