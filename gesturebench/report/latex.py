"""Tables as booktabs LaTeX: a ``table`` float to ``\\input`` by default, a document with
``standalone=True``. Only ``booktabs`` is needed (plus ``geometry`` for the standalone page)."""

from __future__ import annotations

import re
from collections.abc import Sequence

from gesturebench.report.table import Shown, Table

# The caption's marks for a missing and a seen cell, as this renderer draws them in the cells:
# a missing cell is ``--`` (an en dash), a seen gesture ``-`` (a hyphen, as in the paper).
_MISSING, _SEEN = "\ue000", "\ue001"

_SPECIALS = {
    "\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_",
    "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}",
    "<": r"\textless{}", ">": r"\textgreater{}", "|": r"\textbar{}",
    # Unicode the table model uses in its text
    "±": r"$\pm$", "†": r"$^\dagger$", "‡": r"$^\ddagger$", "–": "--", "—": "---",
    "Δ": r"$\Delta$", "−": "$-$",
    "·": r"$\cdot$", "×": r"$\times$",
    _MISSING: "--", _SEEN: "-",
}
_SPECIAL_RE = re.compile("|".join(re.escape(k) for k in _SPECIALS))


def escape(text: str) -> str:
    """Escape LaTeX specials (``\\ & % $ # _ { } ~ ^ < > |``) and the Unicode marks used here."""
    return _SPECIAL_RE.sub(lambda m: _SPECIALS[m.group(0)], str(text))


def _cell(shown: Shown) -> str:
    if shown.status == "missing":
        return "--"
    if shown.status == "seen":
        return "-"
    marks = ([r"\dagger"] if shown.synthetic else []) + (["*"] if shown.significant else [])
    mark = "^{" + ",".join(marks) + "}" if marks else ""
    if shown.status == "delta":
        flag = r"^{\ddagger}" if shown.flag else ""
        return f"${shown.mean}{mark}{flag}$"
    mean = rf"\mathbf{{{shown.mean}}}" if shown.bold else shown.mean
    std = rf"\pm{shown.std}" if shown.std else ""
    return f"${mean}{std}{mark}$"


def _size(table: Table) -> list[str]:
    """Smaller type and tighter columns for wide tables (Table 1 has 10 mean ± std columns)."""
    if len(table.columns) > 6:
        return [r"\footnotesize", r"\setlength{\tabcolsep}{3pt}"]
    return [r"\small"]


def _label(table: Table) -> str:
    return "tab:gesturebench-" + re.sub(r"[^A-Za-z0-9-]+", "-", table.id)


def render_table(table: Table) -> str:
    """One table as a ``table`` float with caption and label."""
    n = len(table.columns)
    lines = [
        f"% gesturebench report: {table.id}",
        r"\begin{table}[t]",
        r"\centering",
        *_size(table),
        rf"\caption{{{escape(table.caption(missing=_MISSING, seen=_SEEN))}}}",
        rf"\label{{{_label(table)}}}",
        rf"\begin{{tabular}}{{l{'c' * n}}}",
        r"\toprule",
    ]
    if not table.single_task:
        heads, rules, start = [], [], 2
        for task, span in table.task_groups():
            heads.append(rf"\multicolumn{{{span}}}{{c}}{{{escape(task.replace('_', ' '))}}}")
            rules.append(rf"\cmidrule(lr){{{start}-{start + span - 1}}}")
            start += span
        lines.append(" & " + " & ".join(heads) + r" \\")
        lines.append("".join(rules))
    lines.append(" & " + " & ".join(escape(c.label) for c in table.columns) + r" \\")
    lines.append(r"\midrule")
    shown = table.shown()
    previous = None
    for row, cells in zip(table.rows, shown, strict=True):
        if previous is not None:
            if row.block != previous.block:
                lines.append(r"\midrule\midrule")
            elif row.group != previous.group:
                lines.append(r"\midrule")
        lines.append(" & ".join([escape(row.label), *(_cell(s) for s in cells)]) + r" \\")
        previous = row
    lines += [r"\bottomrule", r"\end{tabular}", r"\end{table}"]
    return "\n".join(lines) + "\n"


def render(tables: Sequence[Table], standalone: bool = False) -> str:
    """All tables; with ``standalone`` a complete document that ``pdflatex`` compiles, where the
    paper's tables carry the paper's numbers (other tables follow from 9)."""
    if not standalone:
        return "\n".join(render_table(t) for t in tables)
    body = []
    generic_started = False
    for table in tables:
        if table.number and table.number.isdigit():
            body.append(rf"\setcounter{{table}}{{{int(table.number) - 1}}}")
        elif not generic_started:
            body.append(r"\setcounter{table}{8}")  # after the paper's last table
            generic_started = True
        body.append(render_table(table).replace(r"\begin{table}[t]", r"\begin{table}[p]"))
    return "\n".join([
        r"\documentclass{article}",
        r"\usepackage[landscape,margin=1.5cm]{geometry}",
        r"\usepackage{booktabs}",
        r"\begin{document}",
        *body,
        r"\end{document}",
        "",
    ])
