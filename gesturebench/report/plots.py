"""PNG figures: fold boxplots per table (the paper's appendix figures) and per-gesture bars.

Figures are drawn on matplotlib's Agg canvas directly (no pyplot, no global backend state), so this
works headless and inside other programs that use matplotlib.
"""

from __future__ import annotations

import io
import textwrap
from collections.abc import Sequence
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from gesturebench.cache import atomic_write_bytes
from gesturebench.report.compare import merge_order
from gesturebench.report.table import Column, Row, Table

_RUN_COLORS = ("#4C72B0", "#DD8452")
_DPI = 110


def _heading(table: Table) -> str:
    title = f"Table {table.number}: {table.title}" if table.number else table.title
    if table.synthetic:
        title += "  († synthetic data)"
    return "\n".join(textwrap.wrap(title, 110))


def _tasks(table: Table) -> list[tuple[str, list[Column]]]:
    groups: list[tuple[str, list[Column]]] = []
    for col in table.columns:
        if groups and groups[-1][0] == col.task:
            groups[-1][1].append(col)
        else:
            groups.append((col.task, [col]))
    return groups


def save_png(fig: Figure, path: Path) -> Path:
    """Draw ``fig`` on an Agg canvas and write it as a PNG atomically."""
    FigureCanvasAgg(fig)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=_DPI)
    atomic_write_bytes(path, buffer.getvalue())
    return path


def _label_axis(ax, labels: Sequence[str]) -> None:  # noqa: ANN001 (matplotlib Axes)
    ax.set_xticks(range(1, len(labels) + 1))
    rotate = max((len(s) for s in labels), default=0) > 6 or len(labels) > 4
    ax.set_xticklabels(labels, rotation=40 if rotate else 0, ha="right" if rotate else "center",
                       fontsize=8)
    ax.set_xlim(0.4, len(labels) + 0.6)


def boxplot_figure(tables: Sequence[Table], run_labels: Sequence[str] = ()) -> Figure:
    """Tasks down, metrics across; one box per row (and per run when comparing) over folds."""
    base = tables[0]
    groups = _tasks(base)
    n_cols = max(len(cols) for _, cols in groups)
    labels: dict[str, str] = {}  # row key → label, over every run
    for table in tables:
        for row in table.rows:
            labels.setdefault(row.key, row.label)
    keys = merge_order([r.key for r in base.rows],
                       [r.key for r in tables[-1].rows]) if len(tables) > 1 else list(labels)
    longest = max((len(s) for s in labels.values()), default=0)
    fig = Figure(figsize=(max(2.6 * n_cols, 6.0), 1.2 + 3.4 * len(groups) + 0.07 * longest))
    axes = fig.subplots(len(groups), n_cols, squeeze=False)
    offsets = [0.0] if len(tables) == 1 else [-0.18, 0.18]
    width = 0.6 if len(tables) == 1 else 0.32
    rng = np.random.default_rng(0)  # jitter of the fold points, fixed so files are stable
    by_run = [{r.key: r for r in table.rows} for table in tables]
    for i, (task, cols) in enumerate(groups):
        for j in range(n_cols):
            ax = axes[i][j]
            if j >= len(cols):
                ax.set_visible(False)
                continue
            col = cols[j]
            drawn: set[int] = set()
            for k, rows in enumerate(by_run):  # one boxplot call per run and panel
                data, positions = [], []
                for x, key in enumerate(keys, start=1):
                    row = rows.get(key)
                    cell = row.cells.get(col.key) if row else None
                    if cell is not None and cell.values:
                        data.append(cell.values)
                        positions.append(x + offsets[k])
                        drawn.add(x)
                if not data:
                    continue
                color = _RUN_COLORS[k % 2]
                ax.boxplot(data, positions=positions, widths=width, manage_ticks=False,
                           patch_artist=True, showfliers=False,
                           boxprops={"facecolor": color, "alpha": 0.35, "edgecolor": color},
                           medianprops={"color": color}, whiskerprops={"color": color},
                           capprops={"color": color})
                xs = np.concatenate([np.full(len(v), p) for v, p in zip(data, positions,
                                                                       strict=True)])
                ys = np.concatenate([np.asarray(v, dtype=float) for v in data])
                jitter = rng.uniform(-width / 4, width / 4, size=len(xs))
                ax.scatter(xs + jitter, ys, s=10, color=color, zorder=3)
            for x in set(range(1, len(keys) + 1)) - drawn:
                ax.text(x, 0.5, "no\nresult", transform=ax.get_xaxis_transform(),
                        ha="center", va="center", fontsize=7, color="grey")
            _label_axis(ax, [labels[k] for k in keys])
            ax.set_title(f"{task.replace('_', ' ')}: {col.label}", fontsize=9)
            ax.tick_params(axis="y", labelsize=8)
            ax.grid(axis="y", alpha=0.3)
            if j == 0:
                ax.set_ylabel("%  (one point per fold)", fontsize=8)
    if len(tables) > 1:
        fig.legend(handles=[Patch(color=_RUN_COLORS[k], alpha=0.6, label=lab)
                            for k, lab in enumerate(run_labels)], loc="upper right", fontsize=8)
    fig.suptitle(_heading(base), fontsize=10)
    fig.tight_layout()
    return fig


def bar_figure(tables: Sequence[Table], run_labels: Sequence[str] = ()) -> Figure:
    """Per-gesture F1@10: one panel per task, gestures across, one bar per row (± std)."""
    base = tables[0]
    groups = _tasks(base)
    rows: list[tuple[str, Row]] = []  # (legend label, row) over the runs
    for k, table in enumerate(tables):
        suffix = f" [{run_labels[k]}]" if len(tables) > 1 else ""
        rows += [(r.label + suffix, r) for r in table.rows]
    widths = [max(len(cols), 2) for _, cols in groups]
    fig = Figure(figsize=(max(1.6 * sum(widths) + 1.5, 7.0), 5.2))
    axes = fig.subplots(1, len(groups), squeeze=False, width_ratios=widths)[0]
    cmap = matplotlib.colormaps["tab10" if len(rows) <= 10 else "tab20"]
    bar = 0.8 / max(len(rows), 1)
    top = max((c.mean + (c.std or 0.0) for _l, r in rows for c in r.cells.values()
               if c.mean is not None), default=100.0)
    for ax, (task, cols) in zip(axes, groups, strict=True):
        x = np.arange(len(cols))
        for i, (_label, row) in enumerate(rows):
            pos = x - 0.4 + bar * (i + 0.5)
            for xi, col in zip(pos, cols, strict=True):
                cell = row.cells.get(col.key)
                if cell is None:
                    continue
                if cell.seen:
                    ax.text(xi, 1, "seen", rotation=90, ha="center", va="bottom", fontsize=6,
                            color="grey")
                    continue
                if cell.mean is None:
                    continue
                ax.bar(xi, cell.mean, width=bar * 0.95, color=cmap(i % cmap.N),
                       yerr=cell.std, capsize=2, error_kw={"elinewidth": 0.8})
        ax.set_xticks(x)
        ax.set_xticklabels([c.label for c in cols], fontsize=9)
        ax.set_title(task.replace("_", " "), fontsize=10)
        ax.set_ylim(0, max(105.0, top + 3.0))
        ax.grid(axis="y", alpha=0.3)
        ax.tick_params(axis="y", labelsize=8)
    axes[0].set_ylabel("F1@10 (%), mean ± std over folds", fontsize=8)
    handles = [Patch(color=cmap(i % cmap.N), label=label) for i, (label, _r) in enumerate(rows)]
    ncol = min(len(handles), 6)
    fig.legend(handles=handles, loc="lower center", ncol=ncol, fontsize=8, frameon=False)
    fig.suptitle(_heading(base), fontsize=10)
    legend_rows = -(-len(handles) // ncol)
    fig.tight_layout(rect=(0, 0.04 + 0.045 * legend_rows, 1, 1))
    return fig


def write_plots(tables: Sequence[Table], out_dir: Path | str,
                other: Sequence[Table] | None = None,
                run_labels: Sequence[str] = ("A", "B")) -> list[Path]:
    """Write one PNG per table into ``out_dir``; with ``other``, both runs in each figure.

    Returns the paths written.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    by_id = {t.id: t for t in other or ()}
    written = []
    for table in tables:
        if not table.rows or not table.columns:
            continue
        pair = [table] + ([by_id[table.id]] if table.id in by_id else [])
        labels = list(run_labels[:len(pair)])
        if table.kind == "per_gesture":
            fig, name = bar_figure(pair, labels), f"{table.id}_per_gesture.png"
        else:
            fig, name = boxplot_figure(pair, labels), f"{table.id}_boxplots.png"
        written.append(save_png(fig, out_dir / name))
    return written
