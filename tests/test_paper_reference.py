"""The paper's published numbers: the package data is checked against the paper's LaTeX source,
and ``report --reference paper`` puts every one of them beside a run's."""

from __future__ import annotations

import csv
import re
from pathlib import Path

import pytest

from gesturebench.cli import main
from gesturebench.report import build_tables, load_report_results, render
from gesturebench.report.reference import with_reference
from gesturebench_protocols.tables import PUBLISHED_FILE, published_values

ROOT = Path(__file__).resolve().parents[1]
PAPER_TEX = ROOT.parent / "shared" / "notes" / "paper.tex"
PUBLISHED = ROOT / "plugins" / "gesturebench_protocols" / PUBLISHED_FILE
RUN_A = Path(__file__).parent / "fixtures" / "results" / "run_a"
METRICS = ("acc", "edit", "f1@10", "f1@25", "f1@50")

#: LaTeX label → (table number, column layout). A layout lists, per cell after the row
#: label, the columns it holds: one for a plain cell, three for "F1@{10, 25, 50}".
KT, SU, RARP = "Knot_Tying", "Suturing", "RARP"


def _task_cells(task: str) -> list[list[str]]:
    return [[f"{task}/acc"], [f"{task}/edit"], [f"{task}/f1@{k}" for k in (10, 25, 50)]]


LAYOUTS: dict[str, tuple[str, list[list[str]]]] = {
    "tab1_1:encoders": ("1", _task_cells(KT) + _task_cells(SU)),
    "tab1_2:RARP-45": ("2", [[f"{RARP}/{m}"] for m in METRICS]),
    "tab2_1:zero_shot": ("3", _task_cells(KT) + _task_cells(SU)),
    "tab2_2:RARP-45": ("4", [[f"{RARP}/{m}"] for m in METRICS]),
    "tab3": ("5", [[f"{KT}/G{g}"] for g in (11, 12, 13, 14, 15)]
             + [[f"{SU}/G{g}"] for g in (6, 8, 11)]),
    "tab:per_gesture_results": ("7", [[f"{RARP}/G{g}"] for g in (3, 4, 7)]),
}


def _strip_comments(text: str) -> str:
    return "\n".join(re.sub(r"(?<!\\)%.*$", "", line) for line in text.splitlines())


def _clean(cell: str) -> str:
    """Drop formatting: ``{\\color{red} X}``, ``\\textbf{X}``, ``{\\tiny ...}`` notes, braces."""
    cell = re.sub(r"\{\\tiny[^{}]*(\{[^{}]*\}[^{}]*)*\}", "", cell)
    cell = re.sub(r"\\color\{[^}]*\}", "", cell)
    cell = re.sub(r"\\textbf\{([^}]*)\}", r"\1", cell)
    return cell.replace("{", "").replace("}", "").strip()


def _cells(row: str) -> list[str | None]:
    """A row's cells; a ``\\multicolumn{n}`` stands for n empty cells."""
    out: list[str | None] = []
    for cell in re.split(r"(?<!\\)&", row):
        m = re.match(r"\s*\\multicolumn\{(\d+)\}", cell)
        if m:
            out.extend([None] * int(m.group(1)))
        else:
            out.append(cell)
    return out


def parse_paper_tables(text: str) -> set[tuple[str, str, str, float]]:
    """Every number of the paper's result tables as (table, row, column, value)."""
    found: set[tuple[str, str, str, float]] = set()
    text = _strip_comments(text)
    for env in re.findall(r"\\begin\{table\}.*?\\end\{table\}", text, re.S):
        label = re.search(r"\\label\{([^}]*)\}", env)
        if label is None or label.group(1) not in LAYOUTS:
            continue
        number, layout = LAYOUTS[label.group(1)]
        body = env.split(r"\midrule", 1)[1].split(r"\botrule")[0]
        for line in body.split(r"\\"):
            line = re.sub(r"\\(midrule|hline)", "", line).strip()
            if not line:
                continue
            cells = _cells(line)
            name, values = _clean(cells[0] or ""), cells[1:]
            assert len(values) == len(layout), (number, name, values)
            for columns, cell in zip(layout, values, strict=True):
                numbers = re.findall(r"\d+(?:\.\d+)?", _clean(cell)) if cell else []
                for column, value in zip(columns, numbers, strict=False):
                    found.add((number, name, column, float(value)))
    return found


@pytest.mark.skipif(not PAPER_TEX.is_file(), reason="the paper's LaTeX source is not here")
def test_transcription_matches_the_papers_tables() -> None:
    parsed = parse_paper_tables(PAPER_TEX.read_text())
    with PUBLISHED.open() as f:
        data = {(r["table"], r["row"], r["column"], float(r["value"]))
                for r in csv.DictReader(f)}
    assert {t for t, *_ in parsed} == {"1", "2", "3", "4", "5", "7"}
    assert data - parsed == set(), "in published.csv, not in the paper"
    assert parsed - data == set(), "in the paper, not in published.csv"


def test_parser_reads_merged_and_spanning_cells() -> None:
    """The parser itself: a merged F1@{10,25,50} cell, a multicolumn note, a "-" cell."""
    tex = r"""\begin{table}\label{tab1_1:encoders}
\begin{tabular*}{l}\toprule & Acc \\ \midrule
{\color{red} All gestures} & 81.00 & \textbf{74.19} & 81.19, 78.58, 68.31 & 1 & 2 & 3, 4, 5\\ %
\midrule
MA-TCN[C] & \multicolumn{3}{@{}c@{}}{ \tiny \color{red} note \ref{x}. } & 83.4 & 81.6 & 87.7 {\tiny \color{red}~~only F1@10 given} \\
\botrule \end{tabular*} \end{table}
\begin{table}\label{tab:per_gesture_results}
\begin{tabular*}{l} \toprule & G3 \\ \midrule
6 gestures & 88.85 & - & 76.27 \\ % 0.8885 0.8137
\botrule \end{tabular*} \end{table}"""
    parsed = parse_paper_tables(tex)
    assert ("1", "All gestures", "Knot_Tying/f1@50", 68.31) in parsed
    assert ("1", "MA-TCN[C]", "Suturing/f1@10", 87.7) in parsed
    assert not any(r == "MA-TCN[C]" and c.startswith(KT) for _, r, c, _ in parsed)
    assert not any(c == "Suturing/f1@25" and r == "MA-TCN[C]" for _, r, c, _ in parsed)
    assert {(r, c) for t, r, c, _ in parsed if t == "7"} == {("6 gestures", "RARP/G3"),
                                                             ("6 gestures", "RARP/G7")}
    assert len(parsed) == 10 + 3 + 2


def test_published_values_are_typed_by_column() -> None:
    values = published_values()
    assert len(values) == len(PUBLISHED.read_text().splitlines()) - 1
    t5 = [v for v in values if v.table == "table5"]
    assert t5 and all(v.gesture and v.metric is None for v in t5)
    t1 = [v for v in values if v.table == "table1"]
    assert t1 and all(v.metric in METRICS and v.gesture is None for v in t1)


def test_reference_puts_every_published_value_beside_the_run() -> None:
    results = load_report_results(RUN_A)
    tables = with_reference(build_tables(results), published_values(), "paper")
    ids = [t.id for t in tables]
    assert ids[:6] == ["table1", "table2", "table3", "table4", "table5", "table7"]
    shown = 0
    for value in published_values():
        table = next(t for t in tables if t.id == value.table)
        row = next(r for r in table.rows if r.label == f"{value.row} [paper]")
        (col,) = [c for c in table.columns if value.matches(c)]
        assert row.cells[col.key].values == (value.value,)
        shown += 1
    assert shown == len(published_values())
    t1 = tables[0]
    ours = next(r for r in t1.rows if r.label == "3DResNet")
    delta = next(r for r in t1.rows if r.label == "3DResNet Δ").cells["Knot_Tying/acc"]
    assert delta.delta == pytest.approx(66.13 - 66.30)  # run − paper, displayed values
    assert delta.flag  # |Δ| = 0.17 > the run's std over folds (0.13)
    assert not next(r for r in t1.rows if r.label == "BP-ViT Δ").cells["Knot_Tying/acc"].flag
    assert ours.cells["Knot_Tying/acc"].synthetic  # the run's side stays marked synthetic
    assert "‡: |Δ| exceeds this run's std over folds." in t1.caption()
    assert not any(r.role == "quoted" for r in t1.rows)  # the published row replaces it
    assert tables[1].title.startswith("Table 2 as published")
    assert "| 3DResNet \\[paper\\] | 66.97 |" in render([tables[1]], "markdown")


def test_reference_cli(capsys) -> None:
    assert main(["report", str(RUN_A), "--reference", "paper", "--format", "markdown",
                 "--table", "7"]) == 0
    out = capsys.readouterr().out
    (line,) = [x for x in out.splitlines() if x.startswith("| No gestures (CLIP) \\[paper\\]")]
    assert line.endswith("| 79.78 | 72.37 | 69.47 |")  # the fixture's RARP task is named
    assert "RARP45 G3" in out and "RARP G3" in out     # differently: its own columns stay
    assert main(["report", str(RUN_A), "--reference", "papr"]) == 2
    assert "did you mean 'paper'" in capsys.readouterr().err


def test_reference_notes_the_papers_own_inconsistencies(capsys) -> None:
    values = published_values()
    (g3,) = [v for v in values if (v.table, v.row, v.gesture) == ("table7", "6 gestures", "G3")]
    assert g3.value == 88.85 and "G3 = 88.85" in g3.note and "seen" in g3.note
    assert all("39 Suturing, 36 Knot Tying, 28 Needle Passing" in v.note
               for v in values if v.task in ("Suturing", "Knot_Tying"))
    assert not any(v.note for v in values if v.table == "table2")
    assert main(["report", str(RUN_A), "--reference", "paper", "--format", "markdown",
                 "--table", "7"]) == 0
    out = capsys.readouterr().out
    assert "Table 7 prints G3 = 88.85" in out and "40 per task" not in out
    assert main(["report", str(RUN_A), "--reference", "paper", "--format", "markdown",
                 "--table", "1"]) == 0
    out = capsys.readouterr().out
    assert "103 trials (39 Suturing, 36 Knot Tying, 28 Needle Passing" in out
    assert out.count("5 trials per user, 40 per task") == 1
