"""``gesturebench report``: table model, paper layouts, renderers (golden files), CSV, plots, CLI.

The inputs are the fixture runs in ``tests/fixtures/results/`` (written by its ``_generate.py``).
Regenerate the golden files after an intended change with::

    GESTUREBENCH_UPDATE_GOLDEN=1 .venv/bin/pytest tests/test_report.py
"""

from __future__ import annotations

import csv
import io
import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from gesturebench.cli import main
from gesturebench.errors import GestureBenchError
from gesturebench.report import build_tables, compare, load_report_results, render
from gesturebench.report import csv as report_csv
from gesturebench.report.latex import escape as latex_escape
from gesturebench.report.load import parse_result
from gesturebench.report.table import Cell, Column, Row, Table
from gesturebench_protocols.tables import PAPER_TABLES, condition_row_label, gestures_text

FIXTURES = Path(__file__).parent / "fixtures" / "results"
RUN_A, RUN_B = FIXTURES / "run_a", FIXTURES / "run_b"
GOLDEN = Path(__file__).parent / "golden"
UPDATE = os.environ.get("GESTUREBENCH_UPDATE_GOLDEN") == "1"
G1_5 = [f"G{i}" for i in range(1, 6)]


def check_golden(name: str, text: str) -> None:
    path = GOLDEN / name
    if UPDATE:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
        return
    assert path.is_file(), f"{path} missing: run with GESTUREBENCH_UPDATE_GOLDEN=1"
    expected = path.read_text()
    assert text == expected, (f"{name} differs from the golden file; if the change is "
                              "intended, regenerate with GESTUREBENCH_UPDATE_GOLDEN=1")


@pytest.fixture(scope="module")
def results_a():
    return load_report_results(RUN_A)


@pytest.fixture(scope="module")
def tables_a(results_a):
    return build_tables(results_a)


@pytest.fixture(scope="module")
def tables_b():
    return build_tables(load_report_results(RUN_B))


def by_id(tables, table_id):
    return next(t for t in tables if t.id == table_id)


def row(table, label):
    return next(r for r in table.rows if r.label == label)


def shown(table, label, task, metric, gesture=None):
    i = next(i for i, r in enumerate(table.rows) if r.label == label)
    j = table.columns.index(Column(task, metric, gesture))
    return table.shown()[i][j]


def doc(**cell_changes):
    """A minimal valid result document."""
    cell = {"experiment": "e", "table": None, "protocol": "within-task", "encoder": "x",
            "encoder_label": None, "head": "mstcn++", "dataset": "synthetic", "task": "T",
            "fold": "B", "seed": 0, "axes": {}, "condition": "within-task/x"}
    cell.update(cell_changes)
    return {"schema_version": 1, "cell": cell, "cell_key": "k",
            "metrics": {"pooled": {"acc": 50.0}, "per_video": {"acc": 49.0}}, "synthetic": False}


# ---- golden files ------------------------------------------------------------------------

def test_golden_latex_fragment(tables_a):
    check_golden("run_a.tex", render(tables_a, "latex"))


def test_golden_latex_standalone(tables_a):
    check_golden("run_a_standalone.tex", render(tables_a, "latex", standalone=True))


def test_golden_markdown(tables_a):
    check_golden("run_a.md", render(tables_a, "markdown"))


def test_golden_compare(tables_a, tables_b):
    tables = compare(tables_a, tables_b, "run_a", "run_b")
    check_golden("compare.md", render(tables, "markdown"))
    check_golden("compare.tex", render(tables, "latex"))


# ---- the table model ---------------------------------------------------------------------

def test_paper_tables_are_recognised_and_numbered(tables_a):
    assert [t.id for t in tables_a] == ["table1", "table3", "table4", "table5", "table7",
                                        "exp-head_ablation"]
    assert [t.number for t in tables_a[:5]] == ["1", "3", "4", "5", "7"]


def test_table1_rows_and_columns(tables_a):
    t = by_id(tables_a, "table1")
    assert [r.label for r in t.rows] == ["3DResNet", "I3D", "CLIP-ViT", "BP-ViT",
                                         "MA-TCN[C] (quoted)"]
    assert [r.group for r in t.rows[:4]] == [0, 0, 1, 2]  # a rule between encoder families
    quoted = t.rows[-1]  # the paper's literature row: its numbers, never "best", own block
    assert quoted.role == "quoted" and quoted.block != t.rows[0].block
    assert quoted.cells["Suturing/acc"].values == (83.4,) and "Knot_Tying/acc" not in \
        quoted.cells
    assert "quoted from the paper" in t.caption()
    assert not any(i == len(t.rows) - 1 for i, _ in t.best())
    assert [(c.task, c.metric) for c in t.columns[:5]] == [
        ("Knot_Tying", m) for m in ("acc", "edit", "f1@10", "f1@25", "f1@50")]
    assert t.columns[5].task == "Suturing"


def test_rounding_is_half_up_on_the_displayed_value(tables_a):
    t = by_id(tables_a, "table1")
    cell = row(t, "3DResNet").cells["Knot_Tying/acc"]
    assert cell.values == (66.0, 66.25, 66.125) and cell.mean == pytest.approx(66.125)
    assert shown(t, "3DResNet", "Knot_Tying", "acc").mean == "66.13"


def test_bold_ties_on_displayed_values(tables_a):
    t = by_id(tables_a, "table1")
    clip, bp = shown(t, "CLIP-ViT", "Suturing", "acc"), shown(t, "BP-ViT", "Suturing", "acc")
    assert clip.mean == bp.mean == "81.00"
    assert row(t, "CLIP-ViT").cells["Suturing/acc"].mean != row(t, "BP-ViT").cells[
        "Suturing/acc"].mean  # 81.004 vs 80.996: different, but equal as displayed
    assert clip.bold and bp.bold
    assert not shown(t, "3DResNet", "Suturing", "acc").bold
    # exactly one bold value where there is no tie
    column = [shown(t, r.label, "Knot_Tying", "f1@10").bold for r in t.rows]
    assert sum(column) == 1


def test_best_respects_direction_and_blocks():
    cols = (Column("T", "acc"), Column("T", "loss"))
    rows = (Row("a", "a", {"T/acc": Cell((1.0,)), "T/loss": Cell((1.0,))}),
            Row("b", "b", {"T/acc": Cell((2.0,)), "T/loss": Cell((2.0,))}),
            Row("c", "c", {"T/acc": Cell((0.5,)), "T/loss": Cell((0.5,))}, block=1))
    t = Table("t", "t", cols, rows)
    best = t.best()
    assert (1, "T/acc") in best and (0, "T/acc") not in best
    assert (2, "T/acc") not in best  # alone in its block: not bold
    assert Column("T", "loss").higher_is_better  # unknown metrics default to higher-is-better


def test_missing_cell(tables_a):
    t = by_id(tables_a, "table1")
    assert "Knot_Tying/acc" not in row(t, "I3D").cells
    assert shown(t, "I3D", "Knot_Tying", "acc").status == "missing"
    assert "--: no result." in t.caption()


def test_mean_std_over_folds_with_seeds_averaged_within_a_fold(tables_a, results_a):
    t = by_id(tables_a, "table1")
    cell = row(t, "BP-ViT").cells["Knot_Tying/edit"]
    assert cell.folds == ("B", "C", "D") and cell.n_seeds == (2, 1, 1)
    per_fold = {}
    for r in results_a:
        if r.encoder == "bridge-prompt-vit-b16" and r.task == "Knot_Tying" and r.table == "1":
            per_fold.setdefault(r.fold, []).append(r.pooled["edit"])
    expected = [np.mean(per_fold[f]) for f in ("B", "C", "D")]
    assert cell.values == pytest.approx(expected)
    assert cell.std == pytest.approx(np.std(expected, ddof=1))
    assert "ddof=1" in t.caption() and "seeds averaged within each fold" in t.caption()


def test_null_metric_and_failed_cell_are_left_out(tables_a):
    t = by_id(tables_a, "table1")
    assert row(t, "CLIP-ViT").cells["Knot_Tying/edit"].folds == ("B", "C")  # D is null
    assert row(t, "I3D").cells["Suturing/acc"].folds == ("B", "C")  # D failed
    assert "Failed cells, left out: 1 of 23." in t.caption()


def test_single_fold_has_no_std(tables_a):
    t = by_id(tables_a, "table4")
    s = shown(t, "3 gestures", "RARP45", "acc")
    assert s.status == "value" and s.std == ""
    assert "n=1 fold;" in t.caption() and "(2 seeds)" in t.caption()
    assert "±" not in render([t], "markdown").split("\n\n*")[0].split("|:--|")[1]


def test_synthetic_mark(tables_a):
    t = by_id(tables_a, "table1")
    assert shown(t, "3DResNet", "Knot_Tying", "acc").synthetic
    assert not shown(t, "BP-ViT", "Knot_Tying", "acc").synthetic
    assert "†: synthetic data" in t.caption()
    md = render([t], "markdown")
    assert "66.13 ± 0.13†" in md and "| I3D | -- |" in md
    assert "synthetic data" not in by_id(tables_a, "exp-head_ablation").caption()


def test_zero_shot_rows_and_cross_task_below_double_rule(tables_a):
    t = by_id(tables_a, "table3")
    assert [r.label for r in t.rows] == ["No gestures", "5 gestures", "5 gestures (ind)",
                                         "10 gestures", "All gestures", "Cross-task"]
    assert [r.block for r in t.rows] == [0, 0, 0, 0, 0, 1]
    cross = row(t, "Cross-task")  # one row over both tasks, whatever its source task
    assert {"Knot_Tying/acc", "Suturing/acc"} <= set(cross.cells)
    assert "\\midrule\\midrule\nCross-task" in render([t], "latex")


def test_per_gesture_tables(tables_a, results_a):
    t = by_id(tables_a, "table5")
    # the paper's columns exactly: KT G11-G15, SU G6, G8, G11 (not G9, G10, though unseen)
    assert [(c.task, c.gesture) for c in t.columns] == [
        ("Knot_Tying", g) for g in ("G11", "G12", "G13", "G14", "G15")] + [
        ("Suturing", g) for g in ("G6", "G8", "G11")]
    assert {c.metric for c in t.columns} == {"frame"}  # the paper's numbers are frame-wise
    assert "frame-wise F1" in t.caption()
    assert shown(t, "10 gestures", "Suturing", "frame", "G6").status == "seen"
    assert shown(t, "5 gestures", "Suturing", "frame", "G6").status == "value"
    assert shown(t, "All gestures", "Suturing", "frame", "G6").status == "value"  # reference
    assert "Cross-task" not in [r.label for r in t.rows]
    five = [r.per_gesture_frame["G6"] for r in results_a if r.table == "3" and r.task ==
            "Suturing" and r.axes.get("gestures") == [f"G{i}" for i in range(1, 6)]
            and r.axes.get("label_text") == "description"]
    assert row(t, "5 gestures").cells["Suturing/frame/G6"].mean == pytest.approx(np.mean(five))
    rarp = by_id(tables_a, "table7")
    assert [c.gesture for c in rarp.columns] == ["G3", "G4", "G7"]
    assert [r.label for r in rarp.rows] == ["3 gestures", "6 gestures", "3 gestures (ind)"]
    assert [r.block for r in rarp.rows] == [0, 0, 1]  # "(ind)" rows below a double rule
    latex = render([rarp], "latex")
    assert "6 gestures & - & - & $" in latex  # seen: "-", as in the paper
    assert r"-: the gesture was seen" in latex


def test_per_gesture_score_and_full_layout_options(results_a):
    segmental = by_id(build_tables(results_a, per_gesture="f1@10"), "table5")
    assert {c.metric for c in segmental.columns} == {"f1@10"}
    assert "segmental F1@10" in segmental.caption()
    full = build_tables(results_a, full=True)
    t5 = by_id(full, "table5")
    # every gesture some subset-tuned row did not see, but G9 is in no test video: no column
    assert [c.gesture for c in t5.columns if c.task == "Suturing"] == ["G6", "G8", "G11"]
    assert [c.gesture for c in by_id(full, "table7").columns] == ["G4", "G5", "G6", "G7"]
    with pytest.raises(GestureBenchError, match="per-gesture"):
        build_tables(results_a, per_gesture="dice")


def test_table4_shows_only_the_papers_subset_rows(tmp_path):
    """The paper's Table 4 has no "No gestures" and no "All gestures" rows (they are
    commented out); the run's are left out, with a note, unless --full."""
    conditions = [("none", None), ("keep3", {"gestures": ["G1", "G2"], "keep_labels": 3}),
                  ("all", "all")]
    for name, gestures in conditions:
        axes = gestures if isinstance(gestures, dict) else {"gestures": gestures}
        d = doc(table="4", protocol="zero-shot", task="RARP", fold="official",
                dataset="rarp45", axes=axes, condition=f"zero-shot/x/{name}")
        path = tmp_path / "results" / name / "result.json"
        path.parent.mkdir(parents=True)
        path.write_text(json.dumps(d))
    results = load_report_results(tmp_path)
    t = by_id(build_tables(results), "table4")
    assert [r.label for r in t.rows] == ["3 gestures"]  # keep_labels 3 counts Other, G1, G2
    assert "2 condition(s) that the paper's table does not have" in t.caption()
    full = by_id(build_tables(results, full=True), "table4")
    assert [r.label for r in full.rows] == ["No gestures", "3 gestures", "All gestures"]


def test_row_labels_from_axes():
    def result(**changes):
        return parse_result(doc(**changes), Path("r.json"))

    assert gestures_text(result(axes={"gestures": None})) == "No gestures"
    assert gestures_text(result(axes={"gestures": ["G1", "G2"], "keep_labels": 3}),
                         PAPER_TABLES["4"]) == "3 gestures"  # RARP-45: Other counts
    assert gestures_text(result(axes={"gestures": G1_5, "keep_labels": 6}),
                         PAPER_TABLES["3"]) == "5 gestures"  # JIGSAWS: K=6 is G1-G5
    assert gestures_text(result(axes={"gestures": "all"})) == "All gestures"
    assert gestures_text(result(axes={"gestures": [f"G{i}" for i in range(1, 11)]})) == \
        "10 gestures"
    r = result(protocol="zero-shot", axes={"gestures": ["G1", "G2", "G3"], "label_text": "index",
                                           "tuning_users": "paper"})
    assert condition_row_label(r) == "3 gestures (ind), tuning_users=paper"


def test_generic_layout_escaping_and_label_clash(tables_a):
    t = by_id(tables_a, "exp-head_ablation")
    assert t.number is None
    assert [r.label for r in t.rows] == ["Tiny_ViT 50% & #1, head=mstcn++",
                                         "Tiny_ViT 50% & #1, head=linear"]
    assert t.columns[-1].metric == "mAP_x"  # a plugin's own metric, after the paper's
    latex = render([t], "latex")
    assert r"Tiny\_ViT 50\% \& \#1, head=mstcn++ &" in latex
    assert r"mAP\_x" in latex and r"head\_ablation" in latex
    assert r"Tiny\_ViT 50% & #1" in render([t], "markdown")


def test_markdown_escape_specials():
    from gesturebench.report.markdown import escape as md_escape

    assert md_escape("a_b|c*d`e<f>g[h]i\\j $x$") == (
        r"a\_b\|c\*d\`e\<f\>g\[h\]i\\j \$x\$")


def test_latex_escape_specials():
    assert latex_escape("a_b%c&d#e$f{g}h~i^j\\k") == (
        r"a\_b\%c\&d\#e\$f\{g\}h\textasciitilde{}i\textasciicircum{}j\textbackslash{}k")
    assert latex_escape("1 ± 2 †") == r"1 $\pm$ 2 $^\dagger$"


def test_pooling_per_video(results_a):
    pooled = by_id(build_tables(results_a, "pooled"), "table1")
    per_video = by_id(build_tables(results_a, "per_video"), "table1")
    a = row(pooled, "BP-ViT").cells["Suturing/edit"].mean
    b = row(per_video, "BP-ViT").cells["Suturing/edit"].mean
    assert b == pytest.approx(a - 1.5)  # the fixtures' per-video values
    assert "pooling: per_video" in per_video.caption()
    with pytest.raises(GestureBenchError):
        build_tables(results_a, "median")


def test_two_different_results_for_one_cell_are_refused(tmp_path):
    for i, acc in enumerate((50.0, 60.0)):
        d = doc(experiment=f"e{i}", table="1")  # two experiments of one table
        d["metrics"]["pooled"]["acc"] = acc
        path = tmp_path / "results" / f"e{i}" / "result.json"
        path.parent.mkdir(parents=True)
        path.write_text(json.dumps(d))
    with pytest.raises(GestureBenchError, match="second, different result"):
        build_tables(load_report_results(tmp_path))


def test_compare_rows_and_delta(tables_a, tables_b):
    t = by_id(compare(tables_a, tables_b, "A", "B"), "table1")
    labels = [r.label for r in t.rows]
    assert labels[:3] == ["3DResNet [A]", "3DResNet [B]", "3DResNet Δ"]
    assert "CLIP-ResNet50 [B]" in labels  # only in run B, placed where run B has it
    assert labels.index("CLIP-ResNet50 [B]") < labels.index("BP-ViT [A]")
    a = row(t, "BP-ViT [A]").cells["Suturing/edit"].mean
    b = row(t, "BP-ViT [B]").cells["Suturing/edit"].mean
    delta = row(t, "BP-ViT Δ").cells["Suturing/edit"].delta
    assert delta == pytest.approx(float(t.fmt(b)) - float(t.fmt(a)))
    assert "Suturing/acc" not in row(t, "3DResNet Δ").cells  # no run B value: no Δ
    assert not t.best()  # nothing bold in a comparison


# ---- CSV ---------------------------------------------------------------------------------

def test_csv_long_rows(tables_a):
    text = render(tables_a, "csv")
    rows = list(csv.DictReader(io.StringIO(text)))
    assert list(rows[0]) == list(report_csv.COLUMNS)
    expected = sum(len(c.values) for t in tables_a for r in t.rows for c in r.cells.values())
    assert len(rows) == expected
    t = by_id(tables_a, "table1")
    for label, task, metric in (("BP-ViT", "Suturing", "f1@10"), ("I3D", "Suturing", "acc")):
        values = [float(x["value"]) for x in rows if x["table"] == "table1" and
                  x["row"] == label and x["task"] == task and x["metric"] == metric]
        assert np.mean(values) == pytest.approx(row(t, label).cells[f"{task}/{metric}"].mean)
    gesture_rows = [x for x in rows if x["table"] == "table5"]
    assert gesture_rows and all(x["gesture"] and x["metric"] == "frame" for x in gesture_rows)
    assert {x["synthetic"] for x in rows} == {"0", "1"}


# ---- LaTeX compiles ----------------------------------------------------------------------

@pytest.mark.skipif(not shutil.which("pdflatex"), reason="no pdflatex on this machine")
def test_latex_compiles(tmp_path, tables_a, tables_b):
    fragment = render(tables_a + compare(tables_a, tables_b, "run_a", "run_b"), "latex")
    (tmp_path / "tables.tex").write_text(fragment)
    (tmp_path / "doc.tex").write_text("\\documentclass{article}\n\\usepackage{booktabs}\n"
                                      "\\begin{document}\n\\input{tables}\n\\end{document}\n")
    (tmp_path / "standalone.tex").write_text(render(tables_a, "latex", standalone=True))
    for name in ("doc.tex", "standalone.tex"):
        proc = subprocess.run(["pdflatex", "-interaction=nonstopmode", "-halt-on-error", name],
                              cwd=tmp_path, capture_output=True, text=True, timeout=60)
        assert proc.returncode == 0, proc.stdout[-2000:]
        assert (tmp_path / name.replace(".tex", ".pdf")).stat().st_size > 0
    log = (tmp_path / "standalone.log").read_text(errors="replace")
    assert "Overfull \\hbox" not in log
    # the paper's numbering in the standalone document
    assert "\\setcounter{table}{4}\n% gesturebench report: table5" in \
        (tmp_path / "standalone.tex").read_text()


# ---- plots -------------------------------------------------------------------------------

def test_plots_are_written(tmp_path, tables_a):
    from gesturebench.report.plots import write_plots

    picked = [by_id(tables_a, i) for i in ("table4", "table5", "exp-head_ablation")]
    written = write_plots(picked, tmp_path / "plots")  # table 1 with --compare: the CLI test
    assert sorted(p.name for p in written) == [
        "exp-head_ablation_boxplots.png", "table4_boxplots.png", "table5_per_gesture.png"]
    for p in written:
        data = p.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000


# ---- the command -------------------------------------------------------------------------

def test_cli_writes_formats(tmp_path, tables_a, capsys):
    out = tmp_path / "tables.md"
    assert main(["report", str(RUN_A), "--out", str(out)]) == 0  # format from the extension
    assert out.read_text() == render(tables_a, "markdown")
    assert main(["report", str(RUN_A), "--format", "latex", "--out", f"{tmp_path}/per/"]) == 0
    assert sorted(p.name for p in (tmp_path / "per").iterdir()) == [
        "exp-head_ablation.tex", "table1.tex", "table3.tex", "table4.tex", "table5.tex",
        "table7.tex"]
    assert main(["report", str(RUN_A), "--format", "csv", "--table", "3"]) == 0
    text = capsys.readouterr().out
    assert text.startswith("table,run,row") and {line.split(",")[0] for line in
                                                 text.splitlines()[1:]} == {"table3"}
    assert main(["report", str(RUN_A), "--table", "1"]) == 0
    text = capsys.readouterr().out
    assert "Table 1: Gesture recognition" in text and "66.13 ± 0.13†" in text


def test_cli_outputs_that_cannot_be_written_fail_first_and_pipes_are_written(tmp_path, capsys):
    """A bad ``--out`` or ``--plots`` fails in one line before any table is built, creating
    nothing; a pipe (as ``/dev/stdout`` is) gets the tables and stays a pipe."""
    import stat
    import threading

    blocker = tmp_path / "a-file"
    blocker.write_text("")
    for args, message in (
            (["--out", f"{blocker}/t.tex"], f"--out {blocker}/t.tex: its folder {blocker} is a "
                                            "file, not a folder"),
            (["--format", "latex", "--out", f"{blocker}/per/"], f"--out {blocker}/per is not "
                                                                "writable"),
            (["--format", "csv", "--out", str(tmp_path / "x.csv"), "--plots",
              f"{blocker}/png"], f"--plots {blocker}/png is not writable")):
        assert main(["report", str(RUN_A), *args]) == 2
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and message in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a-file"]

    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    got: list[bytes] = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_bytes()), daemon=True)
    reader.start()
    assert main(["report", str(RUN_A), "--format", "csv", "--out", str(fifo)]) == 0
    reader.join(timeout=30)
    assert got and got[0].startswith(b"table,run,row") and stat.S_ISFIFO(fifo.lstat().st_mode)


def test_a_full_disk_under_the_report_is_named_not_blamed_on_the_code(tmp_path, capsys,
                                                                      monkeypatch):
    import errno

    from gesturebench import cache

    def full(src, dst, *args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(cache.os, "replace", full)
    monkeypatch.setenv("GESTUREBENCH_CACHE", str(tmp_path / "cache"))
    assert main(["report", str(RUN_A), "--out", str(tmp_path / "t.tex")]) == 2
    (line,) = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("error")]
    # (the log cannot be written either: every rename fails here)
    assert line.startswith(f"error: no space left on device: {tmp_path / 't.tex'}; "), line
    assert "gesturebench itself" not in line and "raised at" not in line
    assert not [p for p in tmp_path.iterdir() if p.name != "cache"]  # no temporary file left


def test_cli_compare_and_plots(tmp_path, capsys):
    assert main(["report", str(RUN_A), "--compare", str(RUN_B), "--table", "1",
                 "--format", "markdown", "--plots", str(tmp_path / "png")]) == 0
    captured = capsys.readouterr()
    assert "BP-ViT Δ" in captured.out and "run\\_a vs run\\_b" in captured.out
    assert [p.name for p in (tmp_path / "png").iterdir()] == ["table1_boxplots.png"]
    assert (tmp_path / "png" / "table1_boxplots.png").stat().st_size > 10_000
    assert "1 failed cell(s)" in captured.err


@pytest.mark.parametrize("args, message", [
    (["--format", "csv", "--standalone"], "--standalone applies to --format latex"),
    (["--out", "x.docx"], "cannot tell the format"),
    (["--table", "9"], "no table '9'"),
])
def test_cli_usage_errors(args, message, capsys):
    assert main(["report", str(RUN_A), *args]) == 2
    assert message in capsys.readouterr().err


def test_cli_run_without_results(tmp_path, capsys):
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "no results" in err and len(err.strip().splitlines()) == 1
    assert main(["report", str(tmp_path / "absent")]) == 2
    assert "no such run directory" in capsys.readouterr().err


@pytest.mark.parametrize("content, message", [
    ('{"schema_version": 1,', "malformed result JSON"),
    (json.dumps({**doc(), "schema_version": 99}), "unsupported result schema_version 99"),
    (json.dumps({**doc(), "metrics": {"per_video": {}}}), "metrics.pooled"),
    (json.dumps({"schema_version": 1, "cell": {}}), "cell.experiment"),
    ("[1, 2]", "expected a JSON object"),
])
def test_cli_malformed_result_names_the_file(tmp_path, capsys, content, message):
    path = tmp_path / "results" / "x" / "result.json"
    path.parent.mkdir(parents=True)
    path.write_text(content)
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert str(path) in err and message in err and len(err.splitlines()) == 1


def test_all_failed_is_an_error(tmp_path):
    d = {**doc(), "status": "failed", "metrics": None, "error": "boom"}
    path = tmp_path / "results" / "result.json"
    path.parent.mkdir(parents=True)
    path.write_text(json.dumps(d))
    with pytest.raises(GestureBenchError, match="all 1 cells failed.*boom"):
        load_report_results(tmp_path)


def test_table2_single_task_layout_and_decimals(tmp_path):
    for encoder, acc in (("i3d-r50", 65.95), ("bridge-prompt-vit-b16", 77.36)):
        d = doc(table="2", encoder=encoder, task="RARP45", fold="test", dataset="rarp45",
                condition=f"within-task/{encoder}")
        d["metrics"]["pooled"]["acc"] = acc
        path = tmp_path / "results" / encoder / "result.json"
        path.parent.mkdir(parents=True)
        path.write_text(json.dumps(d))
    tables = build_tables(load_report_results(tmp_path), decimals=1)
    t = by_id(tables, "table2")
    assert [r.label for r in t.rows] == ["I3D", "BP-ViT"] and {r.group for r in t.rows} == {0}
    assert shown(t, "BP-ViT", "RARP45", "acc").mean == "77.4"
    latex = render([t], "latex")
    assert "\\cmidrule" not in latex and " & Acc. & Edit & F1@10" in latex
    assert "I3D & $66.0$ & -- &" in latex  # one fold: no std; no edit: missing


# ---- the table hook ----------------------------------------------------------------------

def test_hook_gesturebench_register_tables(results_a):
    """A third party's layout claims its results (they leave the generic tables) and builds
    its own tables from them, next to the built-in paper layout."""
    from typing import Any

    from gesturebench import plugins
    from gesturebench.hookspecs import hookimpl
    from gesturebench.report.layouts import TableLayout, generic_table

    class Ablation(TableLayout):
        def claims(self, result):
            return result.experiment == "head_ablation"

        def build(self, results, options):
            mine = [r for r in results if self.claims(r)]
            return [generic_table(mine, options, table_id="ablation", title="Heads")]

    class Plugin:
        @staticmethod
        @hookimpl
        def gesturebench_register_tables(register: Any) -> None:
            register("ablation", Ablation, summary="the head ablation, my way")

    host = plugins.PluginHost()
    host.register(Plugin(), name="mine")
    plugins.reset(host)
    try:
        tables = build_tables(results_a)
    finally:
        plugins.reset()
    ids = [t.id for t in tables]
    assert "ablation" in ids and "exp-head_ablation" not in ids and "table1" in ids
    assert by_id(tables, "ablation").title == "Heads"
