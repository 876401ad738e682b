"""Segmentation timelines: per test video, the ground truth and each condition's prediction as
colour bars on one time axis.

This is where over-segmentation, missed short gestures and shifted boundaries show, which no
table does. One figure per (table, task, fold, test video), written to
``DIR/timelines/<table>/<task>/fold=<fold>/<video>.png``: the experiments that a suite tags
with one ``table:`` (``3``: ``table3``) share their figures, as they share a table; an untagged
experiment has its own (its name). Each condition is drawn from its lowest seed (the bar's
label says which). They are read from the run folder's predictions files
(:mod:`gesturebench.run.segmentations`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from gesturebench.errors import GestureBenchError
from gesturebench.report.layouts import encoder_label, generic_row_label
from gesturebench.report.load import Result
from gesturebench.report.palette import gesture_colours
from gesturebench.report.plots import save_png
from gesturebench.report.table import natural_key
from gesturebench.results import slug
from gesturebench.run.segmentations import Segmentations, VideoSegmentation, read_segmentations

DEFAULT_VIDEOS = 2  #: per fold: enough to see the segmentations, few enough to keep DIR small


@dataclass(frozen=True)
class VideoChoice:
    """``--videos``: the first ``count`` test videos of each fold, or these ``ids``, or all."""

    count: int | None = DEFAULT_VIDEOS
    ids: tuple[str, ...] = ()

    @classmethod
    def parse(cls, text: str | None) -> VideoChoice:
        if text is None:
            return cls()
        if text == "all":
            return cls(count=None)
        if text.isdigit():
            if int(text) < 1:
                raise GestureBenchError("--videos 0: give a count of at least 1, 'all' or ids")
            return cls(count=int(text))
        ids = tuple(v.strip() for v in text.split(",") if v.strip())
        if not ids:
            raise GestureBenchError(f"--videos {text!r}: give a count, 'all' or video ids")
        return cls(count=None, ids=ids)

    def check(self, results: Sequence[Result]) -> None:
        """Every id given is a test video of a drawn cell: a misspelt one would draw
        nothing, silently."""
        from gesturebench.plugins import did_you_mean

        if not self.ids:
            return
        known = sorted({v.video for r in with_predictions(results)
                        for v in read_segmentations(r.predictions).videos}, key=natural_key)
        for v in self.ids:
            if v not in known:
                shown = ", ".join(known[:6]) + (", ..." if len(known) > 6 else "")
                raise GestureBenchError(f"--videos: {v!r} is not a test video of this run"
                                        f"{did_you_mean(v, known)} (its test videos: "
                                        f"{shown or 'none with predictions'})")

    def pick(self, videos: Sequence[str]) -> list[str]:
        ordered = sorted(videos, key=natural_key)
        if self.ids:
            return [v for v in ordered if v in self.ids]
        return ordered if self.count is None else ordered[:self.count]


@dataclass
class Condition:
    """One bar: a condition's label, the seed drawn, and its segmentations."""

    label: str
    seed: int
    segmentations: Segmentations


def with_predictions(results: Sequence[Result]) -> list[Result]:
    """The results that have a predictions file (older runs and failed cells have none)."""
    return [r for r in results if r.ok and r.predictions is not None and r.predictions.is_file()]


def figure_group(result: Result) -> str:
    """The figures a result is drawn in: its table tag's (``table3``), else its experiment's."""
    if result.table is None:
        return result.experiment
    return f"table{result.table}" if result.table.isdigit() else result.table


def conditions_by_fold(results: Sequence[Result]) -> dict[tuple[str, str, str], list[Condition]]:
    """(figure group, task, fold) → its conditions (in the generic table's row order), each at
    its lowest seed."""
    lowest: dict[tuple[str, str, str, str, str], Result] = {}
    for r in with_predictions(results):
        key = (figure_group(r), r.task, r.fold, r.experiment, r.condition)
        if key not in lowest or r.seed < lowest[key].seed:
            lowest[key] = r
    out: dict[tuple[str, str, str], list[Condition]] = {}
    order = sorted(lowest.values(), key=lambda r: (natural_key(encoder_label(r)),
                                                   natural_key(r.condition)))
    for r in order:
        out.setdefault((figure_group(r), r.task, r.fold), []).append(
            Condition(generic_row_label(r), r.seed, read_segmentations(r.predictions)))
    return out


def runs(video: VideoSegmentation, labels: np.ndarray) -> list[tuple[float, float, int]]:
    """``(start s, duration s, class)`` of each run of one class over consecutive scored
    frames (a frame left out, e.g. unlabeled under ``drop``, ends a run)."""
    frames = np.asarray(video.frames, dtype=np.int64)
    if len(frames) == 0:
        return []
    step = int(np.min(np.diff(frames))) if len(frames) > 1 else 1
    breaks = np.flatnonzero((np.diff(labels) != 0) | (np.diff(frames) != step)) + 1
    starts = np.concatenate(([0], breaks))
    ends = np.concatenate((breaks, [len(frames)]))
    fps = video.fps or 1.0
    return [(frames[s] / fps, (frames[e - 1] + step - frames[s]) / fps, int(labels[s]))
            for s, e in zip(starts, ends, strict=True)]


def timeline_figure(title: str, video: str, conditions: Sequence[Condition],
                    colours: dict[str, str]) -> Figure:
    """Ground truth on top, then one bar per condition; a legend of the label texts."""
    first = conditions[0].segmentations
    truth_video = first.video(video)
    bars = [("ground truth", truth_video, truth_video.truth, first)]
    for c in conditions:
        seg = c.segmentations.video(video)
        if seg is not None:
            bars.append((f"{c.label} (seed {c.seed})", seg, seg.prediction, c.segmentations))
    fig = Figure(figsize=(11.0, 1.6 + 0.42 * len(bars)))
    left = min(0.5, 0.03 + 0.0062 * max(len(b[0]) for b in bars))  # room for the bar labels
    ax = fig.add_axes((left, 0.42, 0.97 - left, 0.46))
    used: dict[str, str] = {}
    for k, (_label, seg, labels, segs) in enumerate(bars):
        y = len(bars) - 1 - k
        for start, width, cls in runs(seg, labels):
            gid = segs.classes[cls] if 0 <= cls < len(segs.classes) else str(cls)
            used.setdefault(gid, segs.texts[cls] if 0 <= cls < len(segs.texts) else gid)
            ax.broken_barh([(start, width)], (y - 0.4, 0.8), facecolors=colours.get(gid, "k"),
                           edgecolor="none")
    ax.set_yticks(range(len(bars)))
    ax.set_yticklabels([b[0] for b in reversed(bars)], fontsize=8)
    ax.set_ylim(-0.6, len(bars) - 0.4)
    end = max((s.frames[-1] + 1) / (s.fps or 1.0) for _, s, _, _ in bars if len(s.frames))
    ax.set_xlim(0, end)
    ax.set_xlabel("time (s)", fontsize=8)
    ax.tick_params(axis="x", labelsize=8)
    ax.set_title(title, fontsize=9)
    handles = [Patch(facecolor=colours.get(g, "k"), label=f"{g}: {used[g]}" if used[g] != g
                     else g) for g in sorted(used, key=natural_key)]
    fig.legend(handles=handles, loc="lower center", ncol=min(4, max(1, len(handles))),
               fontsize=7, frameon=False)
    return fig


def write_timelines(results: Sequence[Result], out_dir: Path | str,
                    choice: VideoChoice = VideoChoice()) -> list[Path]:
    """Every timeline figure; returns the paths written."""
    groups = conditions_by_fold(results)
    colours = gesture_colours(c for conds in groups.values() for cond in conds
                              for c in cond.segmentations.classes)
    written = []
    for (group, task, fold), conditions in sorted(
            groups.items(), key=lambda kv: tuple(natural_key(x) for x in kv[0])):
        videos = choice.pick([v.video for v in conditions[0].segmentations.videos])
        for video in videos:
            title = f"{group} · {task.replace('_', ' ')} · fold {fold} · {video}"
            fig = timeline_figure(title, video, conditions, colours)
            path = Path(out_dir, "timelines", slug(group), slug(task), slug(f"fold={fold}"),
                        f"{slug(video)}.png")
            written.append(save_png(fig, path))
    return written
