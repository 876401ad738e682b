"""``gesturebench data synth|inspect``: generate a dataset (through its plugin), or look inside one."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from gesturebench.capabilities import DEFAULT, GENERATE
from gesturebench.commands.pairs import add_pairs_option
from gesturebench.errors import GestureBenchError
from gesturebench.report.table import natural_key


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("data", help="generate or inspect datasets")
    data_sub = p.add_subparsers(dest="data_command", metavar="SUBCOMMAND",
                                parser_class=type(p))
    p.set_defaults(func=lambda args: _usage(p))

    s = data_sub.add_parser(
        "synth", help="write a generated dataset (the JIGSAWS-layout synthetic one)",
        description="Write a generated dataset into OUT through the dataset plugin that "
                    "can generate one (registered with the capability 'generate'). Generator "
                    "options go in --set KEY=VALUE (values in YAML), e.g. --set users=4 "
                    "--set tasks=[Suturing].")
    s.add_argument("out", type=Path, help="folder to create (must not exist or be empty)")
    s.add_argument("--dataset", "--layout", dest="dataset", default=None,
                   help="which generating dataset, i.e. which layout (default: the only one "
                        "installed, or the one declared 'default')")
    add_pairs_option(s, "--set", dest="options",
                     help="generator option, value in YAML; repeatable")
    s.add_argument("--overwrite", action="store_true", help="replace a non-empty OUT")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.set_defaults(func=run_synth)

    i = data_sub.add_parser("inspect", help="list a dataset's videos, gestures and folds")
    i.add_argument("--dataset", required=True, help="dataset name (jigsaws, rarp45, synthetic)")
    i.add_argument("--root", required=True, help="dataset folder ('auto' for synthetic)")
    add_pairs_option(i, "--set", dest="options",
                     help="dataset option, value in YAML (e.g. --set tasks=[Suturing])")
    i.add_argument("--scheme", default=None, help="fold scheme (default: the dataset's)")
    i.add_argument("--json", action="store_true", help="machine-readable output")
    i.set_defaults(func=run_inspect)


def _usage(parser: argparse.ArgumentParser) -> int:
    parser.print_help()
    return 2


def generating_dataset(name: str | None = None) -> Any:
    """The registry entry of the dataset that ``data synth`` generates with: ``name``, or the
    only installed dataset with the capability ``generate`` (of several, the one that also
    declares ``default``)."""
    from gesturebench.plugins import registry, unknown_message

    reg = registry("datasets")
    able = [e.name for e in reg if GENERATE in e.capabilities]
    if name is not None:
        if name not in able:
            raise GestureBenchError(unknown_message("generating dataset", name, able))
        return reg.get(name)
    if len(able) > 1:  # several layouts: the one its plugin declares the default
        able = [n for n in able if DEFAULT in reg.get(n).capabilities] or able
    if len(able) != 1:
        raise GestureBenchError("data synth: " + (
            f"choose one with --dataset ({', '.join(able)})" if able
            else "no installed dataset plugin can generate data"))
    return reg.get(able[0])


def generate_dataset(out: Path, options: dict[str, Any], *, dataset: str | None = None,
                     progress: bool = False, overwrite: bool = False) -> str:
    """Write a generated dataset into ``out`` through its plugin; returns its summary line."""
    entry = generating_dataset(dataset)
    return entry.resolve().generate(Path(out), options, progress=progress, overwrite=overwrite)


def run_synth(args: argparse.Namespace) -> int:
    print(generate_dataset(args.out, args.options, dataset=args.dataset,
                           progress=not args.quiet, overwrite=args.overwrite))
    return 0


def inspect_document(dataset: Any, scheme: str | None = None) -> dict[str, Any]:
    """The ``data inspect --json`` document (frames 0-based, segment ends exclusive). Videos
    of tasks that are on disk but not served (``pool_tasks``) are listed with
    ``"served": false``: they have no folds, but ``tuning_tasks: all`` tunes on them."""
    from gesturebench.stages.plan import check_labelled

    served = set(dataset.tasks)
    videos = []
    for v in dataset.videos():  # a served video without labels is a data error (exit 2)
        check_labelled(v, dataset.labels(v))
    for v in dataset.pool_videos():
        videos.append({"id": v.id, "task": v.task, "user": v.user, "trial": v.trial,
                       "fps": v.fps, "n_frames": v.n_frames, "served": v.task in served,
                       "segments": [[s.start, s.end, s.label] for s in dataset.segments(v)]})
    pool_tasks = list(dict.fromkeys(v["task"] for v in videos if not v["served"]))
    folds = [f.to_json() for task in dataset.tasks for f in dataset.folds(task, scheme)]
    vocabulary: dict[str, dict[str, Any]] = {}
    per_task = {}
    for task in [*dataset.tasks, *pool_tasks]:
        vocab = dataset.vocabulary(task)
        per_task[task] = list(vocab.ids)
        for g in vocab.gestures:
            vocabulary.setdefault(g.id, {"id": g.id, "description": g.description,
                                         "index_text": g.index_text})
    order = sorted(vocabulary, key=natural_key)
    return {"dataset": dataset.name, "synthetic": bool(dataset.synthetic),
            "tasks": list(dataset.tasks), "pool_tasks": pool_tasks, "videos": videos,
            "folds": folds, "vocabulary": [vocabulary[g] for g in order],
            "task_vocabulary": per_task, "warnings": list(dataset.warnings)}


def run_inspect(args: argparse.Namespace) -> int:
    from gesturebench import create_dataset
    from gesturebench.options import refuse_bad_options
    from gesturebench.plugins import plugin_stdout

    options = args.options
    refuse_bad_options("datasets", args.dataset, {"root": args.root, **options})
    with plugin_stdout():  # a dataset plugin's prints never mix with the JSON on stdout
        dataset = create_dataset(args.dataset, root=args.root, **options)
        dataset.load(progress=not args.json)  # frame counting can take a while
        doc = inspect_document(dataset, args.scheme)
    if args.json:
        print(json.dumps(doc, indent=2))
        return 0
    _print_summary(doc)
    return 0


def _print_summary(doc: dict[str, Any]) -> None:
    from rich.table import Table
    from rich.text import Text

    from gesturebench.console import make_console

    console = make_console()
    title = doc["dataset"] + (" - generated data, not real surgery" if doc["synthetic"] else "")
    table = Table(title=title)
    for col in ("task", "videos", "users", "minutes", "gestures", "folds"):
        table.add_column(col, justify="right" if col in ("videos", "minutes") else "left")
    for task in [*doc["tasks"], *doc["pool_tasks"]]:
        vids = [v for v in doc["videos"] if v["task"] == task]
        minutes = sum(v["n_frames"] / v["fps"] for v in vids if v["fps"]) / 60
        users = sorted({v["user"] for v in vids})
        folds = [f["name"] for f in doc["folds"] if f["task"] == task]
        compact = all(len(u) == 1 for u in users)
        table.add_row(task, str(len(vids)), "".join(users) if compact
                      else f"{len(users)} users", f"{minutes:.1f}",
                      " ".join(doc["task_vocabulary"][task]),
                      "pool only" if task in doc["pool_tasks"]
                      else f"{len(folds)} ({', '.join(folds)})" if len(folds) <= 10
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
