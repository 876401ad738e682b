"""``gesturebench extract``: frame features of a dataset's videos, cached, optionally exported.

Export formats:

- ``npy``: ``<DIR>/<video_id>.npy`` of shape ``(T, D)`` float16 — every ``stride``-th frame.
- ``mstcn``: the layout MS-TCN / MS-TCN++ / ASFormer read: ``features/<vid>.npy`` ``(D, T)``
  float32, ``groundTruth/<vid>.txt`` (one class name per line: the gesture description with
  underscores, e.g. ``positioning_needle``), ``mapping.txt`` (``"<id> <name>"`` lines) and
  ``splits/{train,test}.split.<Task>.<SCHEME>.<fold>.bundle``. Unlabeled frames follow the
  dataset's policy: ``drop`` removes them from features and ground truth (the paper's
  preprocessing); ``class`` names them ``background`` (the class after the vocabulary).
"""

from __future__ import annotations

import argparse
import io
from pathlib import Path

import numpy as np

from gesturebench.cache import Cache, atomic_write_bytes, atomic_write_text
from gesturebench.commands.pairs import add_pairs_option
from gesturebench.errors import GestureBenchError
from gesturebench.interfaces import UNLABELED, Dataset, Video, Vocabulary

BACKGROUND = "background"


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("extract", help="extract (and cache) frame features of a dataset")
    p.add_argument("--encoder", required=True, help="encoder name (gesturebench plugins)")
    p.add_argument("--weights", default=None, help="random, a tag (e.g. openai) or a file path")
    add_pairs_option(p, "--option",
                     help="encoder option (YAML value), e.g. preset=tiny, feature=proj")
    p.add_argument("--dataset", required=True, help="dataset name (jigsaws, synthetic, ...)")
    p.add_argument("--root", required=True, help="dataset folder ('auto' for synthetic)")
    add_pairs_option(p, "--dataset-option", help="dataset option (YAML value), e.g. capture=1")
    p.add_argument("--task", action="append", default=[], help="only this task (repeatable)")
    p.add_argument("--stride", type=int, default=1, help="a feature every N frames (default 1)")
    p.add_argument("--batch-size", type=int, default=None, help="frames (clips) per batch")
    p.add_argument("--device", default="auto", help="auto, cpu or cuda[:N]")
    p.add_argument("--precision", default="auto", choices=("auto", "fp32", "bf16"))
    p.add_argument("--cache", type=Path, default=None,
                   help="cache folder (default $GESTUREBENCH_CACHE or ~/.cache/gesturebench)")
    p.add_argument("--export", type=Path, default=None, help="also write features to DIR")
    p.add_argument("--format", default=None, choices=("npy", "mstcn"),
                   help="export layout (default npy)")
    p.add_argument("--quiet", action="store_true", help="no progress display")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from gesturebench import create_dataset, create_encoder
    from gesturebench.console import make_console
    from gesturebench.device import resolve_device, resolve_precision
    from gesturebench.options import refuse_bad_options
    from gesturebench.stages.extract import FeatureStore, encoder_key, extraction_progress

    if args.stride < 1:
        raise GestureBenchError(f"--stride must be >= 1, got {args.stride}")
    if args.batch_size is not None and args.batch_size < 1:
        raise GestureBenchError(f"--batch-size must be >= 1, got {args.batch_size}")
    if args.format is not None and args.export is None:
        raise GestureBenchError("--format goes with --export DIR (the layout it writes there)")
    if args.export is not None:  # before the extraction, which may take hours
        from gesturebench.faults import check_writable

        check_writable(Path(args.export), "--export", create=False)
    options = dict(args.option)
    if args.weights is not None:
        options["weights"] = args.weights
    refuse_bad_options("encoders", args.encoder, options)
    refuse_bad_options("datasets", args.dataset, {"root": args.root, **args.dataset_option})
    dataset: Dataset = create_dataset(args.dataset, root=args.root, **args.dataset_option)
    tasks = _tasks(dataset, args.task)
    videos = [v for v in dataset.videos() if v.task in tasks]
    if not videos:
        raise GestureBenchError(f"{args.dataset} at {args.root}: no video for task(s) "
                                f"{', '.join(tasks)}")
    encoder = create_encoder(args.encoder, **options)
    device = resolve_device(args.device)
    precision = resolve_precision(device, args.precision)
    store = FeatureStore(Cache(args.cache))
    key = encoder_key(encoder)
    console = make_console(stderr=True, soft_wrap=True)
    features: dict[str, np.ndarray] = {}
    with extraction_progress(console=console, disable=args.quiet, transient=False) as progress:
        overall = progress.add_task(f"{args.encoder} on {len(videos)} videos",
                                    total=sum(-(-v.n_frames // args.stride) for v in videos))
        for video in videos:
            features[video.id] = store.get_or_extract(
                encoder, video, encoder_key=key, stride=args.stride,
                batch_size=args.batch_size, device=device, precision=precision,
                progress=progress, mmap=True, name=args.encoder)
            progress.advance(overall, len(features[video.id]))
    cached = len(videos) - store.encoder_calls
    console.print(f"{len(videos)} videos: {store.encoder_calls} extracted, {cached} from the "
                  f"cache ({store.cache.root}); encoder key {key[:12]}, {precision}, "
                  f"{encoder.spec.feature_dim}-D", highlight=False)
    if args.export is not None:
        if (args.format or "npy") == "npy":
            export_npy(args.export, features)
        else:
            export_mstcn(args.export, dataset, videos, features, stride=args.stride,
                         tasks=tasks)
        console.print(f"exported {len(features)} videos ({args.format or 'npy'}) to {args.export}",
                      highlight=False)
    return 0


def _tasks(dataset: Dataset, wanted: list[str]) -> list[str]:
    available = list(dataset.tasks)
    unknown = [t for t in wanted if t not in available]
    if unknown:
        from gesturebench.plugins import did_you_mean

        raise GestureBenchError(f"unknown task(s) {', '.join(unknown)}"
                                f"{did_you_mean(unknown[0], available)}; this dataset has "
                                f"{', '.join(available)}")
    return wanted or available


def _save_npy(path: Path, array: np.ndarray) -> None:
    buf = io.BytesIO()
    np.save(buf, np.ascontiguousarray(array), allow_pickle=False)
    atomic_write_bytes(path, buf.getvalue())


def export_npy(out: Path, features: dict[str, np.ndarray]) -> None:
    """``<out>/<video_id>.npy``: ``(T, D)`` float16."""
    for vid, array in features.items():
        _save_npy(Path(out) / f"{vid}.npy", np.asarray(array, dtype=np.float16))


def class_name(text: str) -> str:
    """``positioning needle`` → ``positioning_needle`` (MS-TCN class names have no spaces)."""
    return "_".join(text.split())


def mstcn_names(vocabulary: Vocabulary, unlabeled: str) -> list[str]:
    names = [class_name(g.description) for g in vocabulary.gestures]
    if unlabeled == "class":
        names.append(BACKGROUND)
    return names


def export_mstcn(out: Path, dataset: Dataset, videos: list[Video],
                 features: dict[str, np.ndarray], *, stride: int, tasks: list[str]) -> None:
    """Write the MS-TCN layout (see the module docstring)."""
    out = Path(out)
    unlabeled = dataset.unlabeled
    names_by_task = {t: mstcn_names(dataset.vocabulary(t), unlabeled) for t in tasks}
    distinct = {tuple(n) for n in names_by_task.values()}
    if len(distinct) > 1:
        raise GestureBenchError("the tasks have different vocabularies, and mapping.txt is "
                                "one; export one --task at a time")
    names = next(iter(distinct))
    atomic_write_text(out / "mapping.txt", "".join(f"{i} {n}\n" for i, n in enumerate(names)))
    exported: set[str] = set()
    for video in videos:
        array = np.asarray(features[video.id], dtype=np.float32)
        labels = np.asarray(dataset.labels(video), dtype=np.int64)[::stride]
        if len(labels) != len(array):
            raise GestureBenchError(f"{video.id}: {len(array)} features for {len(labels)} "
                                    f"labels")
        if unlabeled == "class":
            labels = np.where(labels == UNLABELED, len(names) - 1, labels)
        else:
            keep = labels != UNLABELED
            array, labels = array[keep], labels[keep]
        if len(labels) == 0:
            continue  # nothing labelled: MS-TCN cannot use it
        _save_npy(out / "features" / f"{video.id}.npy", array.T)
        atomic_write_text(out / "groundTruth" / f"{video.id}.txt",
                          "".join(f"{names[int(v)]}\n" for v in labels))
        exported.add(video.id)
    for task in tasks:
        for fold in dataset.folds(task):
            scheme = fold.scheme.upper()
            for side, ids in (("train", fold.train), ("test", fold.test)):
                lines = [f"{v}.txt\n" for v in ids if v in exported]
                atomic_write_text(out / "splits" / f"{side}.split.{task}.{scheme}.{fold.name}"
                                  f".bundle", "".join(lines))
