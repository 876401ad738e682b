"""The report as one self-contained HTML page: tables, figures, and each cell's provenance.

The page works from a ``file://`` URL with no server and no network: the figures are embedded
as ``data:`` URIs, the style is inline, there is no script and nothing is fetched. Each number
opens (a ``<details>`` element, no script) on what it was computed from: per fold and seed, the
result file, the stage keys, the weights' sha256 and the versions; with ``--significance``,
the test's p-value and the bootstrap interval too.
"""

from __future__ import annotations

import base64
import html
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from gesturebench.report.layouts import row_key
from gesturebench.report.load import Result
from gesturebench.report.table import Cell, Shown, Table

_STYLE = """
body { font-family: system-ui, sans-serif; margin: 1.5em; color: #222; max-width: 1500px; }
h1 { font-size: 1.4em; } h2 { font-size: 1.15em; margin-top: 2em; } h3 { font-size: 1em; }
table.results { border-collapse: collapse; font-size: 0.85em; margin: 0.5em 0; }
table.results th, table.results td { border-bottom: 1px solid #ddd; padding: 0.25em 0.6em;
  text-align: right; vertical-align: top; white-space: nowrap; }
table.results th.row, table.results td.row { text-align: left; }
table.results tr.block-start td { border-top: 3px double #888; }
table.results tr.reference td { color: #555; font-style: italic; }
table.results tr.delta td { color: #555; }
table.results tr.baseline td.row::after { content: " (baseline)"; color: #888; }
td details summary { cursor: pointer; list-style: none; }
td details summary::-webkit-details-marker { display: none; }
td details[open] { background: #f6f6f6; }
.prov { text-align: left; font-size: 0.85em; white-space: nowrap; }
.prov code { font-size: 0.9em; }
.mark { color: #b35900; } .sig { color: #b00020; font-weight: bold; }
p.caption { font-size: 0.85em; color: #444; max-width: 1200px; }
figure { display: inline-block; margin: 0.5em 1em 1em 0; vertical-align: top; }
figure img { max-width: 100%; border: 1px solid #eee; }
figcaption { font-size: 0.8em; color: #555; }
nav ul { columns: 2; font-size: 0.9em; }
"""


@dataclass(frozen=True)
class Figure:
    """One PNG to embed, under a section heading (e.g. ``Timelines``) and a caption."""

    section: str
    caption: str
    path: Path
    table: str | None = None  #: shown under this table (its box plots); else in ``section``


def _e(text: object) -> str:
    return html.escape(str(text), quote=True)


def data_uri(path: Path) -> str:
    return "data:image/png;base64," + base64.b64encode(Path(path).read_bytes()).decode("ascii")


# ---- provenance --------------------------------------------------------------------------

def provenance_index(results: Sequence[Result]) -> dict[tuple[str, str], list[Result]]:
    """(row key, task) → the results behind a table cell; a row's key is its condition,
    with or without the cross-task source (the layouts use both)."""
    index: dict[tuple[str, str], list[Result]] = {}
    for r in results:
        if not r.ok:
            continue
        for key in dict.fromkeys((r.condition, row_key(r))):
            index.setdefault((key, r.task), []).append(r)
    return index


def _sources(index: Mapping[tuple[str, str], list[Result]], meta: Mapping[str, str],
             task: str, cell: Cell) -> list[Result]:
    found = index.get((meta.get("condition", ""), task), [])
    experiments = set(meta.get("experiment", "").split(",")) - {""}
    folds = set(cell.folds)
    return sorted((r for r in found if (not experiments or r.experiment in experiments)
                   and (not folds or r.fold in folds)), key=lambda r: (r.fold, r.seed))


def _provenance(results: Sequence[Result], run_dir: Path | None, cell: Cell) -> str:
    parts = []
    test = cell.test
    if test is not None:
        parts.append(f"<div>vs {_e(test.baseline)}: Δ = {test.mean_difference:+.3f} over "
                     f"{test.n} folds, p = {test.p:.4g} ({'exact' if test.exact else 'random'}"
                     f" sign-flip), bootstrap 95% CI [{test.ci_low:.3f}, {test.ci_high:.3f}]"
                     "</div>")
    for r in results:
        raw = r.raw
        up = raw.get("upstream", {}) or {}
        versions = raw.get("versions", {}) or {}
        where = r.path
        if run_dir is not None and r.path.is_relative_to(run_dir):
            where = r.path.relative_to(run_dir)
        keys = ", ".join(f"{k} <code>{_e(v)}</code>" for k, v in up.items() if v)
        plugins = ", ".join(f"{k} {v}" for k, v in sorted((versions.get("plugins") or
                                                           {}).items()))
        parts.append(
            f"<div><b>fold {_e(r.fold)}, seed {r.seed}</b>: <code>{_e(where)}</code><br>"
            f"cell key <code>{_e(r.cell_key)}</code><br>stages: {keys}<br>"
            f"weights sha256 <code>{_e(raw.get('weights_sha256'))}</code>"
            f"{' (keyed by name)' if raw.get('keyed_by_name') else ''}<br>"
            f"gesturebench {_e(versions.get('gesturebench'))}, torch "
            f"{_e(versions.get('torch'))}, python {_e(versions.get('python'))}"
            f"{', GPU ' + _e(versions['gpu']) if versions.get('gpu') else ''}; plugins: "
            f"{_e(plugins)}</div>")
    return "".join(parts)


# ---- tables ------------------------------------------------------------------------------

def _value(shown: Shown) -> str:
    if shown.status == "missing":
        return "--"
    if shown.status == "seen":
        return "–"
    marks = ""
    if shown.synthetic:
        marks += '<span class="mark">†</span>'
    if shown.significant:
        marks += '<span class="sig" title="p &lt; 0.05 against the baseline row">*</span>'
    if shown.status == "delta":
        return _e(shown.mean) + marks + ('<span class="mark">‡</span>' if shown.flag else "")
    mean = f"<b>{_e(shown.mean)}</b>" if shown.bold else _e(shown.mean)
    return f"{mean} ± {_e(shown.std)}{marks}" if shown.std else f"{mean}{marks}"


def render_table(table: Table, index: Mapping[tuple[str, str], list[Result]] | None = None,
                 run_dir: Path | None = None) -> str:
    heading = f"Table {table.number}: {table.title}" if table.number else table.title
    out = [f'<section id="{_e(table.id)}"><h2>{_e(heading)}</h2>',
           f'<table class="results" data-table="{_e(table.id)}"><thead>']
    if not table.single_task:
        out.append('<tr><th class="row"></th>' + "".join(
            f'<th colspan="{span}" style="text-align:center">{_e(task.replace("_", " "))}</th>'
            for task, span in table.task_groups()) + "</tr>")
    out.append('<tr><th class="row"></th>' + "".join(f"<th>{_e(c.label)}</th>"
                                                    for c in table.columns) + "</tr>")
    out.append("</thead><tbody>")
    previous = None
    for row, cells in zip(table.rows, table.shown(), strict=True):
        classes = [row.role] if row.role else []
        if previous is not None and row.block != previous.block:
            classes.append("block-start")
        if table.baseline is not None and row.label == table.baseline and row.computed:
            classes.append("baseline")
        tds = [f'<td class="row">{_e(row.label)}</td>']
        for col, shown in zip(table.columns, cells, strict=True):
            cell = row.cells.get(col.key)
            text = _value(shown)
            sources = (_sources(index, row.meta, col.task, cell)
                       if index is not None and cell is not None and row.computed
                       and shown.status == "value" else [])
            if sources or (cell is not None and cell.test is not None):
                text = (f"<details><summary>{text}</summary><div class=\"prov\">"
                        f"{_provenance(sources, run_dir, cell)}</div></details>")
            tds.append(f"<td>{text}</td>")
        out.append(f'<tr class="{" ".join(classes)}">' + "".join(tds) + "</tr>")
        previous = row
    out.append("</tbody></table>")
    out.append(f'<p class="caption">{_e(table.caption(missing="--", seen="–"))}</p>')
    return "\n".join(out)


def _figure(fig: Figure) -> str:
    return (f'<figure><img src="{data_uri(fig.path)}" alt="{_e(fig.caption)}">'
            f"<figcaption>{_e(fig.caption)}</figcaption></figure>")


def render_page(tables: Sequence[Table], *, title: str, results: Sequence[Result] = (),
                figures: Sequence[Figure] = (), run_dir: Path | None = None,
                notes: Sequence[str] = ()) -> str:
    """The whole page: a contents list, each table (and its box plots), then the other
    figures by section."""
    index = provenance_index(results) if results else None
    under: dict[str, list[Figure]] = {}
    sections: dict[str, list[Figure]] = {}
    for fig in figures:
        if fig.table is not None:
            under.setdefault(fig.table, []).append(fig)
        else:
            sections.setdefault(fig.section, []).append(fig)
    body = [f"<h1>{_e(title)}</h1>"]
    body += [f"<p>{_e(n)}</p>" for n in notes]
    body.append("<nav><ul>" + "".join(
        f'<li><a href="#{_e(t.id)}">{_e(f"Table {t.number}" if t.number else t.title)}</a></li>'
        for t in tables) + "".join(f'<li><a href="#fig-{i}">{_e(s)}</a></li>'
                                   for i, s in enumerate(sections)) + "</ul></nav>")
    body.append("<p>Click a number for its provenance: the result files, stage keys, weights "
                "and versions it was computed from.</p>")
    for table in tables:
        body.append(render_table(table, index, run_dir))
        body += [_figure(f) for f in under.get(table.id, [])]
        body.append("</section>")
    for i, (section, figs) in enumerate(sections.items()):
        body.append(f'<section id="fig-{i}"><h2>{_e(section)}</h2>')
        body += [_figure(f) for f in figs]
        body.append("</section>")
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{_e(title)}</title><link rel=\"icon\" href=\"data:,\">"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
            f"<style>{_STYLE}</style></head><body>\n" + "\n".join(body) +
            "\n</body></html>\n")


def render(tables: Sequence[Table]) -> str:
    """Tables only (``render(tables, "html")``): the page without figures or provenance."""
    return render_page(tables, title="gesturebench report")
