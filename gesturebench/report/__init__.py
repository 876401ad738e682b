"""The report: result JSONs → table model → LaTeX / Markdown / CSV / terminal / HTML, and PNG
plots.

It only reads ``RUN_DIR/results/**/result.json``; it never runs a model. Typical use::

    from gesturebench.report import load_report_results, build_tables, render
    tables = build_tables(load_report_results("runs/demo"), pooling="pooled")
    print(render(tables, "markdown"))

Plots live in :mod:`gesturebench.report.plots` (imported on demand: matplotlib is slow to load).
"""

from __future__ import annotations

from collections.abc import Sequence

from gesturebench.report.compare import compare
from gesturebench.report.layouts import build_tables, select_tables
from gesturebench.report.load import Result, load_report_results, load_result
from gesturebench.report.table import Cell, Column, Row, Table

FORMATS: tuple[str, ...] = ("terminal", "latex", "markdown", "csv", "html")
EXTENSIONS: dict[str, str] = {"latex": ".tex", "markdown": ".md", "csv": ".csv",
                              "terminal": ".txt", "html": ".html"}

__all__ = ["EXTENSIONS", "FORMATS", "Cell", "Column", "Result", "Row", "Table", "build_tables",
           "compare", "load_result", "load_report_results", "render", "select_tables"]


def render(tables: Sequence[Table], fmt: str, standalone: bool = False) -> str:
    """All ``tables`` as one text in ``fmt`` (``standalone``: a full LaTeX document)."""
    if fmt == "latex":
        from gesturebench.report import latex

        return latex.render(tables, standalone=standalone)
    if fmt == "markdown":
        from gesturebench.report import markdown

        return markdown.render(tables)
    if fmt == "csv":
        from gesturebench.report import csv

        return csv.render(tables)
    if fmt == "terminal":
        from gesturebench.report import terminal

        return terminal.render(tables)
    if fmt == "html":
        from gesturebench.report import html

        return html.render(tables)
    raise ValueError(f"unknown format {fmt!r} (one of {', '.join(FORMATS)})")
