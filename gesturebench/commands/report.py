"""``gesturebench report RUN_DIR``: the run's tables (paper layouts or generic) and plots.

Output goes to stdout (a rich table by default) or, with ``--out``, to a file (every table in
one file; the format follows the extension) or to a directory (one file per table, e.g.
``table3.tex``). Files are written atomically.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from rich.console import Console

from gesturebench.cache import atomic_write_text
from gesturebench.console import make_console
from gesturebench.errors import GestureBenchError
from gesturebench.plugins import unknown_message
from gesturebench.report import (
    EXTENSIONS,
    FORMATS,
    Result,
    Table,
    build_tables,
    compare,
    load_report_results,
    render,
    select_tables,
)
from gesturebench.report.layouts import (
    PER_GESTURE,
    ReferenceValue,
    TableLayout,
    registered_layouts,
)
from gesturebench.report.reference import with_reference

if TYPE_CHECKING:  # matplotlib loads slowly: the figure modules are imported when used
    from gesturebench.report.html import Figure
    from gesturebench.report.timelines import VideoChoice

_BY_EXTENSION = {ext: fmt for fmt, ext in EXTENSIONS.items()} | {".latex": "latex",
                                                                  ".markdown": "markdown",
                                                                  ".htm": "html"}
HTML_PAGE = "index.html"  #: ``--format html --out DIR`` writes DIR/index.html


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("report", help="tables and plots from a run's result files",
                       description="The run's tables (the paper's layouts, or one generic table "
                                   "per experiment) as LaTeX, Markdown, CSV or a terminal table, "
                                   "and PNG plots. Reads only RUN_DIR/results/**/result.json.")
    p.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="a run directory (holds results/)")
    p.add_argument("--format", choices=FORMATS, default=None,
                   help="output format (default: from --out's extension; terminal on stdout)")
    p.add_argument("--out", metavar="FILE|DIR",  # a str: Path() would drop a trailing "/"
                   help="write to FILE (all tables) or to an existing DIR or one ending in / "
                        "(one file per table)")
    p.add_argument("--plots", type=Path, metavar="DIR",
                   help="write PNG plots into DIR: fold box plots, per-gesture bars, "
                        "segmentation timelines and confusion matrices")
    p.add_argument("--videos", metavar="N|all|ID,...",
                   help="timelines: the first N test videos of each fold (default 2), all, "
                        "or these video ids")
    p.add_argument("--standalone", action="store_true",
                   help="LaTeX: a complete document instead of a fragment to \\input")
    p.add_argument("--pooling", choices=("pooled", "per_video"), default="pooled",
                   help="metrics pooled over a fold's test videos or averaged per video")
    p.add_argument("--compare", type=Path, metavar="OTHER_RUN",
                   help="put OTHER_RUN beside RUN_DIR, with Δ = OTHER − RUN_DIR")
    p.add_argument("--reference", metavar="NAME",
                   help="put the published values of table layout NAME beside the run's "
                        "(e.g. the paper's), with Δ = run − published; ‡ where |Δ| exceeds "
                        "the run's std over folds")
    p.add_argument("--per-gesture", choices=PER_GESTURE, default=None,
                   help="per-gesture tables: frame-wise F1 (frame) or segmental F1@10 "
                        "(default: the layout's; the paper's tables show frame)")
    p.add_argument("--full", action="store_true",
                   help="every unseen gesture and every condition, not only the published "
                        "layout's columns and rows")
    p.add_argument("--table", action="append", metavar="ID",
                   help="only this table: a paper number (3), an id (table3) or an experiment "
                        "name; repeatable")
    p.add_argument("--decimals", type=int, default=2, help="decimals shown (default 2)")
    p.add_argument("--significance", nargs="?", const="", default=None, metavar="BASELINE",
                   help="test each row against the row labelled BASELINE (default: each "
                        "table's first row): paired exact sign-flip test over folds, seeds "
                        "averaged within a fold; * marks p < 0.05; p and the bootstrap 95%% CI "
                        "of the mean difference go to CSV and HTML")
    p.set_defaults(func=run)


def _is_dir_target(out: str) -> bool:
    return Path(out).is_dir() or out.endswith((os.sep, "/"))


def _check_outputs(args: argparse.Namespace) -> None:
    """``--out`` and ``--plots`` can be written, before any table is built (creates
    nothing)."""
    from gesturebench.faults import check_output_file, check_writable

    if args.out is not None:
        if _is_dir_target(args.out):
            check_writable(Path(args.out), "--out", create=False)
        else:
            check_output_file(Path(args.out), "--out")
    if args.plots is not None:
        check_writable(Path(args.plots), "--plots", create=False)


def _format(args: argparse.Namespace) -> str:
    if args.format:
        return args.format
    if args.out is not None and not _is_dir_target(args.out):
        fmt = _BY_EXTENSION.get(Path(args.out).suffix.lower())
        if fmt is None:
            raise GestureBenchError(f"--out {args.out}: cannot tell the format from the "
                                    f"extension; add --format ({', '.join(FORMATS)})")
        return fmt
    return "latex" if args.out is not None else "terminal"


def _run_labels(a: Path, b: Path) -> tuple[str, str]:
    la, lb = a.resolve().name, b.resolve().name
    return (la, lb) if la != lb else ("A", "B")


def _load(run_dir: Path, err: Console) -> list[Result]:
    results = load_report_results(run_dir)
    failed = [r for r in results if not r.ok]
    if failed:
        err.print(f"warning: {run_dir}: {len(failed)} failed cell(s) are left out (first: "
                  f"{failed[0].path}: {failed[0].error or failed[0].status})", markup=False)
    return results


def _reference_values(layouts: list[tuple[str, TableLayout]], name: str | None
                      ) -> list[ReferenceValue] | None:
    """The published values of the layout ``name`` (``None`` when none is asked for)."""
    if name is None:
        return None
    having = {n: layout for n, layout in layouts if layout.reference_values()}
    if name not in having:
        raise GestureBenchError("--reference: " + unknown_message(
            "table layout with published values", name, sorted(having)))
    return list(having[name].reference_values())


def check_predictions(results: list[Result]) -> None:
    """Read every predictions file that the figures will, so that a damaged one is one line
    naming it before a table or a figure is written, not a crash halfway through them."""
    from gesturebench.report.timelines import with_predictions
    from gesturebench.run.segmentations import read_segmentations

    for path in sorted({r.predictions for r in with_predictions(results)}):
        read_segmentations(path)


def segmentation_plots(results: list[Result], out: Path, videos: VideoChoice, err: Console
                       ) -> list[Path]:
    """Timelines and confusion matrices, from the run folder's predictions files."""
    from gesturebench.report.confusion import write_confusions
    from gesturebench.report.timelines import with_predictions, write_timelines

    if not with_predictions(results):
        err.print("note: no predictions files in this run (run by an older gesturebench?): "
                  "no timelines or confusion matrices", markup=False)
        return []
    return write_timelines(results, out, videos) + write_confusions(results, out)


def _figures(tables: list[Table], results: list[Result], out: Path, videos: VideoChoice,
             err: Console) -> list[Figure]:
    """Every figure of the HTML page, drawn into ``out``."""
    from gesturebench.report.html import Figure
    from gesturebench.report.plots import write_plots

    figures: list[Figure] = []
    for path in write_plots(tables, out):
        for suffix, what in (("_boxplots.png", "fold box plots"),
                             ("_per_gesture.png", "per-gesture scores")):
            if path.name.endswith(suffix):
                figures.append(Figure("Box plots", what, path, table=path.name[:-len(suffix)]))
    for path in segmentation_plots(results, out, videos, err):
        rel = path.relative_to(out)
        section = "Timelines" if rel.parts[0] == "timelines" else "Confusion matrices"
        figures.append(Figure(section, " · ".join((*rel.parts[1:-1], rel.stem)), path))
    return figures


def write_html(args: argparse.Namespace, shown: list[Table], plain: list[Table],
               results: list[Result], videos: VideoChoice, err: Console) -> int:
    """``--format html``: one self-contained page (figures embedded) at ``--out``."""
    import tempfile

    from gesturebench.report.html import render_page

    target = Path(args.out) / HTML_PAGE if _is_dir_target(args.out) else Path(args.out)
    picked = {t.id for t in shown}
    with tempfile.TemporaryDirectory() as scratch:
        figure_dir = args.plots if args.plots is not None else Path(scratch)
        figures = _figures([t for t in plain if t.id in picked], results, figure_dir, videos,
                           err)
        run_dir = Path(args.run_dir)
        suites = sorted({str(r.raw.get("suite", "")) for r in results} - {""})
        page = render_page(shown, title=f"gesturebench report: {run_dir.resolve().name}",
                           results=results, figures=figures, run_dir=run_dir,
                           notes=[f"Run folder {run_dir}; suite {', '.join(suites) or '?'}; "
                                  f"{sum(r.ok for r in results)} of {len(results)} cells ok."])
    atomic_write_text(target, page)
    err.print(f"wrote {len(shown)} table(s) and {len(figures)} figure(s) to {target}",
              markup=False)
    return 0


def run(args: argparse.Namespace) -> int:
    fmt = _format(args)
    if args.standalone and fmt != "latex":
        raise GestureBenchError("--standalone applies to --format latex only")
    if not 0 <= args.decimals <= 6:
        raise GestureBenchError(f"--decimals {args.decimals}: use 0 to 6")
    if args.compare is not None and args.reference is not None:
        raise GestureBenchError("--compare and --reference: choose one")
    if args.compare is not None and args.significance is not None:
        raise GestureBenchError("--compare and --significance: choose one (the test compares "
                                "rows of one run)")
    _check_outputs(args)
    err = make_console(stderr=True, highlight=False, soft_wrap=True)
    layouts = registered_layouts()
    references = _reference_values(layouts, args.reference)

    def tables_of(run_dir: Path, results: list[Result] | None = None) -> list[Table]:
        return build_tables(results if results is not None else _load(run_dir, err),
                            args.pooling, args.decimals, per_gesture=args.per_gesture,
                            full=args.full, layouts=layouts)

    draws = args.plots is not None or (fmt == "html" and args.out is not None)
    if args.videos is not None and not draws:
        raise GestureBenchError("--videos applies to --plots and --format html")
    videos = None
    if draws:  # matplotlib loads slowly: only when figures are drawn
        from gesturebench.report.timelines import VideoChoice

        videos = VideoChoice.parse(args.videos)
    results = _load(args.run_dir, err)
    if videos is not None:
        videos.check(results)
        check_predictions(results)  # a damaged one fails here, before any file is written
    plain = tables_of(args.run_dir, results)
    if args.significance is not None:
        from gesturebench.report.significance import apply_significance

        plain = apply_significance(plain, args.significance or None)
    built = plain if references is None else with_reference(plain, references, args.reference)
    tables = select_tables(built, args.table)
    other: list[Table] | None = None
    labels = ("A", "B")
    shown = tables
    if args.compare is not None:
        other = select_tables(tables_of(args.compare), None)
        if args.table:
            ids = {t.id for t in tables}
            other = [t for t in other if t.id in ids]
        labels = _run_labels(args.run_dir, args.compare)
        shown = compare(tables, other, *labels)
    if fmt == "html" and args.out is not None:
        return write_html(args, shown, plain, results, videos, err)
    if args.out is None:
        if fmt == "terminal":
            from gesturebench.report import terminal

            terminal.show(shown)
        else:
            sys.stdout.write(render(shown, fmt, standalone=args.standalone))
    elif _is_dir_target(args.out):
        for table in shown:
            path = Path(args.out) / f"{table.id}{EXTENSIONS[fmt]}"
            atomic_write_text(path, render([table], fmt, standalone=args.standalone))
        err.print(f"wrote {len(shown)} table(s) to {args.out}", markup=False)
    else:
        atomic_write_text(Path(args.out), render(shown, fmt, standalone=args.standalone))
        err.print(f"wrote {len(shown)} table(s) to {args.out}", markup=False)
    if args.plots is not None:
        from gesturebench.report.plots import write_plots

        picked = {t.id for t in tables}
        written = write_plots([t for t in plain if t.id in picked], args.plots, other=other,
                              run_labels=labels)
        written += segmentation_plots(results, args.plots, videos, err)
        err.print(f"wrote {len(written)} plot(s) to {args.plots}", markup=False)
    return 0
