"""``gesturebench data synth|inspect``: generate a synthetic dataset, or look inside one."""

from __future__ import annotations

import argparse
import inspect
import json
from pathlib import Path
from typing import Any

import yaml

from gesturebench.errors import GestureBenchError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("data", help="generate or inspect datasets")
    data_sub = p.add_subparsers(dest="data_command", metavar="SUBCOMMAND",
                                parser_class=type(p))
    p.set_defaults(func=lambda args: _usage(p))

    s = data_sub.add_parser("synth", help="write a synthetic dataset in the JIGSAWS layout")
    s.add_argument("out", type=Path, help="folder to create (must not exist or be empty)")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--users", type=int, default=8, help="users B, C, ... (default 8: B-I)")
    s.add_argument("--tasks", default="Suturing,Knot_Tying",
                   help="comma-separated: Suturing, Knot_Tying, Needle_Passing")
    s.add_argument("--trials", type=int, default=3, help="trials per user and task")
    s.add_argument("--min-seconds", type=float, default=20.0)
    s.add_argument("--max-seconds", type=float, default=40.0)
    s.add_argument("--fps", type=float, default=10.0)
    s.add_argument("--width", type=int, default=160)
    s.add_argument("--height", type=int, default=120)
    s.add_argument("--codec", default="MJPG", help="MJPG or XVID")
    s.add_argument("--overwrite", action="store_true", help="replace a non-empty OUT")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.set_defaults(func=run_synth)

    i = data_sub.add_parser("inspect", help="list a dataset's videos, gestures and folds")
    i.add_argument("--dataset", required=True, help="dataset name (jigsaws, rarp45, synthetic)")
    i.add_argument("--root", required=True, help="dataset folder ('auto' for synthetic)")
    i.add_argument("--set", dest="options", action="append", default=[], metavar="KEY=VALUE",
                   help="dataset option, value in YAML (e.g. --set tasks=[Suturing])")
    i.add_argument("--scheme", default=None, help="fold scheme (default: the dataset's)")
    i.add_argument("--json", action="store_true", help="machine-readable output")
    i.set_defaults(func=run_inspect)


def _usage(parser: argparse.ArgumentParser) -> int:
    parser.print_help()
    return 2


def run_synth(args: argparse.Namespace) -> int:
    from gesturebench.data.synth import SynthParams, generate

    tasks = tuple(t.strip() for t in args.tasks.split(",") if t.strip())
    params = SynthParams(seed=args.seed, users=args.users, tasks=tasks, trials=args.trials,
                         min_seconds=args.min_seconds, max_seconds=args.max_seconds,
                         fps=args.fps, width=args.width, height=args.height, codec=args.codec)
    summary = generate(args.out, params, progress=not args.quiet, overwrite=args.overwrite)
    frames = sum(v["n_frames"] for v in summary["videos"])
    print(f"wrote {len(summary['videos'])} trials x 2 cameras "
          f"({frames / params.fps / 60:.1f} min per camera) to {args.out}")
    return 0


def _parse_options(pairs: list[str]) -> dict[str, Any]:
    options: dict[str, Any] = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key.strip():
            raise GestureBenchError(f"--set expects KEY=VALUE, got {pair!r}")
        try:
            options[key.strip()] = yaml.safe_load(value)
        except yaml.YAMLError as exc:
            raise GestureBenchError(f"--set {key}: not valid YAML ({exc.__class__.__name__})") \
                from None
    return options


def inspect_document(dataset: Any, scheme: str | None = None) -> dict[str, Any]:
    """The ``data inspect --json`` document (frames 0-based, segment ends exclusive)."""
    videos = []
    for v in dataset.videos():
        videos.append({"id": v.id, "task": v.task, "user": v.user, "trial": v.trial,
                       "fps": v.fps, "n_frames": v.n_frames,
                       "segments": [[s.start, s.end, s.label] for s in dataset.segments(v)]})
    folds = [f.to_json() for task in dataset.tasks for f in dataset.folds(task, scheme)]
    vocabulary: dict[str, dict[str, Any]] = {}
    per_task = {}
    for task in dataset.tasks:
        vocab = dataset.vocabulary(task)
        per_task[task] = list(vocab.ids)
        for g in vocab.gestures:
            vocabulary.setdefault(g.id, {"id": g.id, "description": g.description,
                                         "index_text": g.index_text})
    order = sorted(vocabulary, key=lambda g: int(g[1:]) if g[1:].isdigit() else 10**6)
    return {"dataset": dataset.name, "synthetic": bool(getattr(dataset, "synthetic", False)),
            "tasks": list(dataset.tasks), "videos": videos, "folds": folds,
            "vocabulary": [vocabulary[g] for g in order], "task_vocabulary": per_task,
            "warnings": list(dataset.warnings)}


def run_inspect(args: argparse.Namespace) -> int:
    from gesturebench import create_dataset

    options = _parse_options(args.options)
    dataset = create_dataset(args.dataset, root=args.root, **options)
    load = getattr(dataset, "load", None)
    if callable(load) and "progress" in inspect.signature(load).parameters:
        load(progress=not args.json)  # frame counting can take a while on a real dataset
    doc = inspect_document(dataset, args.scheme)
    if args.json:
        print(json.dumps(doc, indent=2))
        return 0
    _print_summary(doc)
    return 0


def _print_summary(doc: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table
    from rich.text import Text

    console = Console()
    title = doc["dataset"] + (" - generated data, not real surgery" if doc["synthetic"] else "")
    table = Table(title=title)
    for col in ("task", "videos", "users", "minutes", "gestures", "folds"):
        table.add_column(col, justify="right" if col in ("videos", "minutes") else "left")
    for task in doc["tasks"]:
        vids = [v for v in doc["videos"] if v["task"] == task]
        minutes = sum(v["n_frames"] / v["fps"] for v in vids if v["fps"]) / 60
        users = sorted({v["user"] for v in vids})
        folds = [f["name"] for f in doc["folds"] if f["task"] == task]
        compact = all(len(u) == 1 for u in users)
        table.add_row(task, str(len(vids)), "".join(users) if compact
                      else f"{len(users)} users", f"{minutes:.1f}",
                      " ".join(doc["task_vocabulary"][task]),
                      f"{len(folds)} ({', '.join(folds)})" if len(folds) <= 10
                      else str(len(folds)))
    console.print(table)
    vocab = Table(title="gestures")
    for col in ("id", "description", "index text"):
        vocab.add_column(col)
    for g in doc["vocabulary"]:
        vocab.add_row(g["id"], g["description"], g["index_text"])
    console.print(vocab)
    for w in doc["warnings"]:
        console.print(Text("warning: ", style="yellow") + Text(w), highlight=False)
